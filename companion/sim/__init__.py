"""The simulated ArduPlane: a vehicle process speaking MAVLink 2 on loopback, on simulated time.

It flies with the autopilot models of :mod:`companion.autopilot` (flight model, L1 guidance,
AUTO missions) and stores missions by :mod:`companion.autopilot.storage`. Nothing in the package
imports it but ``commands/sim.py``, ``commands/demo.py`` and the tests.
"""

import companion.link  # noqa: F401  (sets MAVLINK20 before any module here loads pymavlink)
