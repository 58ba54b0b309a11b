"""Digest the real ArduPlane SITL flights into ``tests/data/arduplane_sitl_flights.json``.

Run: PYTHONPATH=. python tools/digest_sitl_flights.py DATA_DIR [OUT.json]

``DATA_DIR`` holds ``arduplane-sitl-tracking/`` (9 flights) and ``arduplane-sitl-tracking2/``
(6 flights), each flight a ``NAME.json`` and a ``NAME.csv.gz`` track. Per flight the digest
keeps what the simulator needs to fly it again and what the real aircraft did:

* ``params``: the parameters the autopilot reported (the second set records only its
  NAVL1_PERIOD; the rest are the same SITL ``plane`` defaults the first set reported);
* ``items``: the mission from the lead-in on as ``[command, p1, p2, p3, p4, east, north, up]``
  (ENU metres about home; lat/lon converted as the simulated vehicle does), seqs from
  ``first_seq``;
* ``start``: the logged state when the lead-in leg starts (heading from the velocity);
* ``waypoints`` and ``pieces``: the plan the flight is compared with;
* ``real``: the speed over the ground on straight, level legs as a fraction of the cruise
  airspeed's TAS (``speed_ratio``: the airframe's airspeed ratio, measured, not fitted);
  per-corner 3D closest approach to w2..w5 and horizontal cross-track RMS / max,
  measured on the logged track from its closest approach to w1 to that to w6
  (:func:`companion.autopilot.predict.between`) with
  :func:`companion.geometry.tracking.compare_track` — the same code the tests use on the
  simulated track.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import sys
from pathlib import Path

import numpy as np

from companion.autopilot.predict import between
from companion.geometry.tracking import compare_track
from companion.mission.convert import Home
from companion.planning.atmosphere import eas2tas

HOME = Home(-35.3632622, 149.1652374, 584.0)
SETS = ("arduplane-sitl-tracking", "arduplane-sitl-tracking2")
NAV_WAYPOINT, NAV_LOITER_TURNS = 16, 18


def _track(path: Path) -> list[dict]:
    with gzip.open(path, "rt") as fh:
        return list(csv.DictReader(fh))


def _start(rows: list[dict], seq: int) -> dict:
    k = next(i for i, r in enumerate(rows) if r["seq"] == str(seq))
    r = rows[k]
    if r.get("vx"):
        vn, ve = float(r["vx"]), float(r["vy"])
        vz = float(r.get("vz") or 0.0)
        roll = float(r["roll"])
    else:  # positions only: the velocity over the half second either side
        t = int(r["t_ms"])
        a = next(x for x in reversed(rows[:k + 1]) if t - int(x["t_ms"]) >= 500)
        b = next(x for x in rows[k:] if int(x["t_ms"]) - t >= 500)
        dt = (int(b["t_ms"]) - int(a["t_ms"])) / 1000.0
        ve = (float(b["e"]) - float(a["e"])) / dt
        vn = (float(b["n"]) - float(a["n"])) / dt
        vz = -(float(b["u"]) - float(a["u"])) / dt
        roll = 0.0
    return {"t_s": int(r["t_ms"]) / 1000.0, "e": float(r["e"]), "n": float(r["n"]),
            "u": float(r["u"]), "heading_deg": math.degrees(math.atan2(ve, vn)),
            "climb_mps": -vz, "roll_deg": roll}


def _rows_from_vehicle(mission: list[list], columns: list[str], first_seq: int) -> list[list]:
    out = []
    for seq, row in enumerate(mission):
        item = dict(zip(columns, row))
        seq = int(item.get("seq", seq))
        if seq < first_seq or item["command"] not in (NAV_WAYPOINT, NAV_LOITER_TURNS):
            continue
        e, n, _ = HOME.frame.to_local(item["x"] * 1e-7, item["y"] * 1e-7, HOME.alt_amsl_m)
        out.append([item["command"], item["param1"], item["param2"], item["param3"],
                    item["param4"], round(e, 3), round(n, 3), round(float(item["z"]), 3)])
    return out


def _speed_ratio(rows: list[dict], cruise_mps: float) -> float:
    """Median groundspeed over ``cruise·EAS2TAS`` on straight, level stretches above 90 m
    (over 10 samples: heading steady within 0.05°, climb below 0.2 m/s); no wind."""
    t = np.array([int(r["t_ms"]) / 1000.0 for r in rows])
    e, n, u = (np.array([float(r[k]) for r in rows]) for k in ("e", "n", "u"))
    k = 10
    dt = t[k:] - t[:-k]
    speed = np.hypot(e[k:] - e[:-k], n[k:] - n[:-k]) / dt
    heading = np.degrees(np.arctan2(e[k:] - e[:-k], n[k:] - n[:-k]))
    turn = np.abs((np.diff(heading, prepend=heading[0]) + 180.0) % 360.0 - 180.0)
    climb = np.abs(u[k:] - u[:-k]) / dt
    sel = (turn < 0.05) & (climb < 0.2) & (u[k:] > 90.0)
    tas = cruise_mps * np.array([eas2tas(HOME.alt_amsl_m + h) for h in u[k:][sel]])
    return float(np.median(speed[sel] / tas))


def _real(rows: list[dict], waypoints: list, pieces: list, cruise_mps: float) -> dict:
    track = [(float(r["e"]), float(r["n"]), float(r["u"])) for r in rows]
    cmp = compare_track(between(track, waypoints[1], waypoints[-1]), pieces, waypoints[1:5])
    return {"speed_ratio": round(_speed_ratio(rows, cruise_mps), 4),
            "corners_m": [round(c.flown_m, 2) for c in cmp.corners],
            "planned_m": [round(c.planned_m, 2) for c in cmp.corners],
            "crosstrack_rms_m": round(cmp.crosstrack_rms_m, 2),
            "crosstrack_max_m": round(cmp.crosstrack_max_m, 2)}


def digest(data: Path) -> dict:
    first = data / SETS[0]
    reported = json.loads((first / "B40_c2_wpr50.json").read_text())["params"]
    flights: dict[str, dict] = {}
    for path in sorted((data / SETS[0]).glob("*.json")):
        f = json.loads(path.read_text())
        plan = f["plan"]
        nav = plan.get("nav") or [[*p, 0, 0] for p in plan["nav_points"]]
        items = [[NAV_WAYPOINT, 0, 0, 0, 0, *plan["leadin"]]] + [
            [NAV_WAYPOINT, 0, p[3], p[4], 0, *p[:3]] for p in nav]
        rows = _track(path.with_suffix("").with_suffix(".csv.gz"))
        flights[f["name"]] = {
            "set": SETS[0], "params": f["params"], "first_seq": f["leadin_seq"],
            "items": items, "start": _start(rows, f["leadin_seq"]),
            "waypoints": plan["waypoints"], "pieces": plan["pieces"],
            "real": _real(rows, plan["waypoints"], plan["pieces"],
                          f["params"]["AIRSPEED_CRUISE"])}
    for path in sorted((data / SETS[1]).glob("*.json")):
        f = json.loads(path.read_text())
        mission = f.get("mission_on_vehicle") or f["mission_uploaded"]
        items = _rows_from_vehicle(mission, f["mission_columns"], 2)
        pieces = f["sync_json"]["path"] if "sync_json" in f else f["plan_pieces_enu"]
        waypoints = f.get("waypoints_enu") or json.loads(
            (first / "B40_c2_wpr50.json").read_text())["plan"]["waypoints"]
        rows = _track(path.with_suffix("").with_suffix(".csv.gz"))
        flights[f["name"]] = {
            "set": SETS[1], "params": {**reported, "NAVL1_PERIOD": f["NAVL1_PERIOD"]},
            "first_seq": 2, "items": items, "start": _start(rows, 2),
            "waypoints": waypoints, "pieces": pieces,
            "real": _real(rows, waypoints, pieces, reported["AIRSPEED_CRUISE"]),
            "recorded": {"corners_m": f.get("flown_closest_m_w2_w5") or [
                c["flown_closest_m"] for c in f["corners"]], **f["cross_track_m"]}}
    return {"source": "ArduPlane V4.7.0-dev SITL, plane model (digest of the team's "
                      "arduplane-sitl-tracking and arduplane-sitl-tracking2 flights; "
                      "tools/digest_sitl_flights.py)",
            "home": [HOME.lat_deg, HOME.lon_deg, HOME.alt_amsl_m], "flights": flights}


def main() -> None:
    data = Path(sys.argv[1])
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else \
        Path(__file__).resolve().parents[1] / "tests" / "data" / "arduplane_sitl_flights.json"
    doc = digest(data)
    out.write_text(json.dumps(doc, separators=(",", ":")) + "\n")
    for name, f in doc["flights"].items():
        r = f["real"]
        print(f"{name:22s} corners {r['corners_m']} planned {r['planned_m']} "
              f"RMS {r['crosstrack_rms_m']} max {r['crosstrack_max_m']}"
              + (f"   recorded {f['recorded']}" if "recorded" in f else ""))
    print(f"wrote {out} ({out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
