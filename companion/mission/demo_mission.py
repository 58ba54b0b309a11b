"""The demo mission: docs/autopilots.md "The demo mission" as a ground station would upload it.

Home at SITL's CMAC; NAV_TAKEOFF to 100 m; a lead-in waypoint 600 m before w1 on the line from
w2 through w1; the paper's Table 4 waypoints with x, y ×2 and z +100 m (relative to home); RTL.
``missions/demo.plan`` is this mission written by ``missions/make_demo.py``.
"""

from __future__ import annotations

import math

from companion.mission.convert import Home
from companion.mission.model import Cmd, Frame, Mission, MissionItem

HOME = Home(-35.3632622, 149.1652374, 584.0)
WAYPOINTS = ((0, 0, 100), (400, 400, 200), (1000, -1000, 250), (1600, 1000, 250),
             (600, 940, 300), (800, 860, 315))
LEAD_IN_M = 600.0
#: the mission item of w1: flights are compared from here on, as the real ones were (w1 to w6)
FIRST_WAYPOINT_ITEM = 3


def demo_mission() -> Mission:
    (x1, y1, z1), (x2, y2, _) = WAYPOINTS[0], WAYPOINTS[1]
    d = math.hypot(x1 - x2, y1 - y2)
    lead_in = (x1 + (x1 - x2) / d * LEAD_IN_M, y1 + (y1 - y2) / d * LEAD_IN_M, z1)
    rel = Frame.GLOBAL_RELATIVE_ALT_INT
    items = [MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=round(HOME.lat_deg * 1e7),
                         y=round(HOME.lon_deg * 1e7), z=HOME.alt_amsl_m),
             MissionItem(1, rel, Cmd.NAV_TAKEOFF, param1=15.0, z=100.0)]
    for p in [lead_in, *WAYPOINTS]:  # x, y: metres east and north; z: above home, exactly
        lat, lon, _ = HOME.to_global(p, rel)
        items.append(MissionItem(len(items), rel, Cmd.NAV_WAYPOINT, x=lat, y=lon, z=float(p[2])))
    items.append(MissionItem(len(items), rel, Cmd.NAV_RETURN_TO_LAUNCH))
    return Mission(tuple(items))
