"""companion: smooth, sensor-aware MAVLink missions for fixed-wing MAVs (Hota & Ghose 2017).

pymavlink chooses MAVLink 1 or 2 when ``pymavlink.mavutil`` is first imported, from the
``MAVLINK20`` environment variable; the package sets it before any of its modules can import
pymavlink, so every link speaks MAVLink 2.
"""

import os

os.environ.setdefault("MAVLINK20", "1")

__version__ = "0.1.0"
