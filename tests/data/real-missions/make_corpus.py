"""Write the real-missions corpus: mission files in the shapes users bring (issue 10), as
QGroundControl (``.plan``) and Mission Planner (``.waypoints``) write them. Run from the
repository root: ``python tests/data/real-missions/make_corpus.py``. The files are committed;
this script says how they were made.

Shapes: takeoff → survey grid → DO_LAND_START → approach → landing (with fence and rally);
DO_JUMP loops with a speed change inside, a loiter, a hold, RTL, AMSL and relative frames and
``#`` comments; a mission across the antimeridian with terrain-frame items, LOITER_TO_ALT and
CONDITION_DISTANCE; a mission 4.5° (500 km) from its home ending in LOITER_UNLIM. CRLF line ends
in some ``.waypoints``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pymap3d

HERE = Path(__file__).resolve().parent
NAN = None  # QGC writes yaw "unchanged" as null

WP, LOITER_UNLIM, LOITER_TURNS, LOITER_TIME, RTL, LAND, TAKEOFF = 16, 17, 18, 19, 20, 21, 22
LOITER_TO_ALT, COND_DIST, JUMP, SPEED, LAND_START, DIGICAM, TRIGG = 31, 114, 177, 178, 189, 203, 206
REL, AMSL, TERRAIN, MISSION = 3, 0, 10, 2


def geo(home, e, n):
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, home[0], home[1], home[2])
    return round(float(lat), 7), round((float(lon) + 180) % 360 - 180, 7)


def nav(home, cmd, e, n, alt, frame=REL, p=(0, 0, 0, NAN)):
    lat, lon = geo(home, e, n)
    return (frame, cmd, list(p), lat, lon, alt)


def do(cmd, *p, param5=0):
    q = list(p) + [0] * (4 - len(p))
    return (MISSION, cmd, q, param5, 0, 0)


def grid(home, e0, n0, lines, length, spacing, alt):
    out = []
    for k in range(lines):
        a, b = (0, length) if k % 2 == 0 else (length, 0)
        out += [nav(home, WP, e0 + k * spacing, n0 + a, alt),
                nav(home, WP, e0 + k * spacing, n0 + b, alt)]
    return out


def write_plan(name, home, items, fence=None, rally=(), firmware=3, cruise=18.0):
    qitems = []
    for i, (frame, cmd, p, lat, lon, alt) in enumerate(items, start=1):
        it = {"autoContinue": True, "command": cmd, "doJumpId": i, "frame": frame,
              "params": [*p, lat, lon, alt], "type": "SimpleItem"}
        if frame != MISSION:
            it = {"AMSLAltAboveTerrain": None, "Altitude": alt,
                  "AltitudeMode": {REL: 1, AMSL: 2, TERRAIN: 3}.get(frame, 1), **it}
        qitems.append(it)
    doc = {"fileType": "Plan", "geoFence": fence or {"circles": [], "polygons": [], "version": 2},
           "groundStation": "QGroundControl",
           "mission": {"cruiseSpeed": cruise, "firmwareType": firmware, "globalPlanAltitudeMode": 1,
                       "hoverSpeed": 5, "items": qitems, "plannedHomePosition": list(home),
                       "vehicleType": 1, "version": 2},
           "rallyPoints": {"points": [list(r) for r in rally], "version": 2}, "version": 1}
    (HERE / name).write_text(json.dumps(doc, indent=4) + "\n")


def write_waypoints(name, home, items, comments=(), crlf=False):
    def num(v):
        return f"{0.0 if v is None else v:.8f}"

    lines = ["QGC WPL 110", *[f"# {c}" for c in comments],
             f"0\t1\t0\t16\t0\t0\t0\t0\t{home[0]:.8f}\t{home[1]:.8f}\t{home[2]:.6f}\t1"]
    for i, (frame, cmd, p, lat, lon, alt) in enumerate(items, start=1):
        lines.append("\t".join([str(i), "0", str(frame), str(cmd), *map(num, p), f"{lat:.8f}",
                                f"{lon:.8f}", f"{alt:.6f}", "1"]))
    eol = "\r\n" if crlf else "\n"
    (HERE / name).write_bytes("".join(line + eol for line in lines).encode())


def survey_landing():
    home = (-35.3632622, 149.1652374, 584.0)
    items = [nav(home, TAKEOFF, 0, 150, 50, p=(15, 0, 0, NAN)), do(SPEED, 0, 20, -1),
             nav(home, WP, 200, 450, 100), do(TRIGG, 25, 0, 1)]
    items += grid(home, 300, 600, 4, 500, 90, 120)
    items += [do(TRIGG, 0, 0, 1), nav(home, WP, 700, 400, 100), do(LAND_START),
              nav(home, WP, 600, -900, 80), nav(home, WP, 200, -500, 40),
              nav(home, LAND, 0, -150, 0, p=(0, 0, 0, NAN))]
    fence = {"circles": [{"circle": {"center": list(geo(home, 950, 600)), "radius": 60},
                          "inclusion": False, "version": 1}],
             "polygons": [{"inclusion": True, "version": 1,
                           "polygon": [list(geo(home, e, n)) for e, n in
                                       ((-600, -1500), (1400, -1500), (1400, 1500),
                                        (-600, 1500))]}], "version": 2}
    rally = [(*geo(home, -200, 300), 80.0)]
    write_plan("cmac-survey-landing.plan", home, items, fence, rally)
    write_waypoints("cmac-survey-landing.waypoints", home, items, crlf=True)


def jump_loop():
    home = (46.5577, 7.9043, 1571.0)  # an Alpine strip: AMSL items are well above home
    items = [nav(home, TAKEOFF, 50, 100, 60, p=(12, 0, 0, NAN)),
             nav(home, WP, 300, 500, 1700, frame=AMSL),
             nav(home, WP, 800, 700, 150),                 # 3: loop start (jump target)
             do(SPEED, 0, 24, -1),
             nav(home, WP, 1400, 600, 150),
             nav(home, WP, 1500, 0, 150),
             do(DIGICAM, 0, 0, 0, 0, param5=1),
             nav(home, WP, 900, -200, 160),
             do(SPEED, 0, 18, -1),
             nav(home, WP, 500, 200, 150),
             do(JUMP, 3, 3),
             nav(home, WP, 0, 900, 150),
             nav(home, LOITER_TURNS, -400, 1300, 150, p=(2, 0, 80, 1)),
             nav(home, WP, -700, 700, 1700, frame=AMSL),
             nav(home, WP, -900, 200, 120, p=(5, 0, 0, NAN)),   # a hold time: kept
             nav(home, WP, -300, -300, 100),
             nav(home, WP, 200, -200, 90),
             do(SPEED, 0, -1, 60),
             (MISSION, RTL, [0, 0, 0, 0], 0, 0, 0)]
    comments = ["racetrack with a DO_JUMP loop, written by hand for the companion corpus",
                "frame 0 items are AMSL, frame 3 above home"]
    write_waypoints("alps-jump-loop.waypoints", home, items, comments=comments)
    write_plan("alps-jump-loop.plan", home, items, cruise=22.0)


def antimeridian_terrain():
    home = (-16.8419, 179.9931, 12.0)  # Taveuni, Fiji: the legs cross 180°
    items = [nav(home, TAKEOFF, 0, 100, 40, p=(15, 0, 0, NAN)),
             nav(home, WP, 600, 500, 100),
             nav(home, WP, 1300, 400, 100),
             nav(home, WP, 1800, 1000, 80, frame=TERRAIN),
             nav(home, WP, 2400, 1200, 100),
             nav(home, WP, 2900, 700, 110),
             do(DIGICAM, 0, 0, 0, 0, param5=1),
             nav(home, WP, 2600, -100, 110),
             do(COND_DIST, 150),
             do(DIGICAM, 0, 0, 0, 0, param5=1),
             nav(home, WP, 1900, -600, 110),
             nav(home, WP, 1400, -300, 100),
             nav(home, LOITER_TO_ALT, 900, -700, 60, p=(0, -70, 0, 1)),
             nav(home, WP, 300, -900, 50),
             do(LAND_START),
             nav(home, WP, 700, -300, 40),
             nav(home, LAND, 100, 100, 0, p=(0, 0, 0, NAN))]
    write_plan("fiji-antimeridian-terrain.plan", home, items, firmware=12, cruise=22.0)
    write_waypoints("fiji-antimeridian-terrain.waypoints", home, items, crlf=True)


def far_home():
    home = (78.2461, 15.4656, 28.0)   # Svalbard; the mission is 4.5° (500 km) south of it
    e0, n0 = 0.0, -math.radians(4.5) * 6.37e6
    items = [nav(home, WP, e0 + e, n0 + n, 150) for e, n in
             ((0, 0), (800, 300), (1500, -200), (1900, 600), (1200, 1300), (400, 1000))]
    items.insert(3, do(SPEED, 0, 25, -1))
    items.append(nav(home, LOITER_UNLIM, e0 - 300, n0 + 400, 150, p=(0, 0, 100, NAN)))
    write_plan("svalbard-far-home.plan", home, items)


if __name__ == "__main__":
    survey_landing()
    jump_loop()
    antimeridian_terrain()
    far_home()
