"""The thin asyncio MAVLink transport over pymavlink that drives the sans-IO mission protocol.

pymavlink chooses MAVLink 1 or 2 when ``pymavlink.mavutil`` is first imported, from the
``MAVLINK20`` environment variable; this package sets it first so every link speaks MAVLink 2.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
