"""``companion replay FILE.tlog``: what was on the vehicle, what was flown, and how closely.

Rebuilds the mission from the log's mission traffic and the track from GLOBAL_POSITION_INT
(:mod:`companion.link.flight_log`), then reports per waypoint the planned and flown closest approach
and the cross-track error (max, RMS) against the plan: by default the straight legs of the
mission on the vehicle; with ``--plan FILE.json`` (a ``companion plan --json`` or
``sync --json`` document) its planned pieces, the corners being that document's waypoints.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path as FilePath
from typing import Any

from companion.commands.options import check_output
from companion.commands.output import print_json
from companion.errors import InputError
from companion.geometry.pieces import Path, Piece
from companion.geometry.tracking import TrackComparison, as_pieces
from companion.geometry.vec import Vec3
from companion.link.flight_log import (
    RecordedFlight,
    WaypointResult,
    compare_flight,
    nav_points,
    nearest_item_seq,
    polyline,
    read_tlog,
)
from companion.mission.safe_load import load_json_text, read_text


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion replay`; sets ``func`` (args → exit status)."""
    p.description = ("Per waypoint: planned and flown closest approach; "
                     "cross-track error of the flown track against the plan.")
    p.add_argument("tlog", metavar="FILE.tlog", help="telemetry log (pymavlink reads it)")
    p.add_argument("--plan", metavar="FILE.json",
                   help="companion plan/sync --json document whose pieces are the plan "
                        "(default: the legs of the mission on the vehicle)")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.add_argument("--plot", metavar="FILE.png", help="plot the flown track over the plan")
    p.add_argument("--replanner", action="store_true",
                   help="run the traffic replanner over the log's ADSB_VEHICLE and positions "
                        "and print its decisions (as serve would have made them)")
    p.add_argument("--airspeed", type=float, default=22.0,
                   help="own airspeed for --replanner's plan, m/s (22)")
    p.add_argument("--sensor-range", type=float, default=40.0,
                   help="dsensor for --replanner's plan, m (40)")
    p.set_defaults(func=run)


def replanner_decisions(path: str, flight: RecordedFlight, airspeed_mps: float,
                        sensor_range_m: float) -> list[tuple[float, Any]]:
    """(log time, decision) of the traffic replanner fed the log's vehicle messages in order:
    the plan of the last mission's waypoints, home's frame, the log's clock. Deterministic."""
    from pymavlink import mavutil

    from companion.geometry.geodesy import LocalFrame
    from companion.planning.combined import plan
    from companion.planning.vehicle import Vehicle
    from companion.service.replanner import OnboardReplanner
    from companion.service.state import VehicleState, updated

    pts = [p for _, p in nav_points(flight, flight.mission)]
    if len(pts) < 3:
        raise InputError("the mission on the vehicle has fewer than 3 waypoints: nothing to "
                         "replan", source=path, field="mission")
    base = plan(pts, Vehicle(airspeed_mps, 1.0 / math.cos(math.radians(45.0))), sensor_range_m,
                source=path)
    onboard = OnboardReplanner(base, LocalFrame(*flight.home), airspeed_mps)
    state = VehicleState()
    out: list[tuple[float, Any]] = []
    log = mavutil.mavlink_connection(path, notimestamps=False, robust_parsing=True)
    t0: float | None = None
    try:
        while (m := log.recv_msg()) is not None:
            if m.get_type() not in ("GLOBAL_POSITION_INT", "ADSB_VEHICLE"):
                continue
            ts = float(getattr(m, "_timestamp", 0.0))
            t0 = ts if t0 is None else t0
            if (m.get_srcSystem(), m.get_srcComponent()) != flight.vehicle:
                continue
            after = updated(state, m, ts - t0)
            out += [(ts - t0, d) for d in onboard.observe(state, after, ts - t0)]
            state = after
    finally:
        log.close()
    return out


#: A vehicle whose position reports all stay this close to the first one never flew (m).
NEVER_FLEW_M = 30.0
#: How far a plan document's corners may be from where the log puts them (m).
PLAN_MATCH_M = 1.0


def check_flown(flight: RecordedFlight, source: str) -> None:
    """The log must hold a flight: an InputError if the vehicle never left its first
    position (there is nothing to compare, and "flown" distances would be from the ground)."""
    if len(flight.track) < 2:
        raise InputError(f"only {len(flight.track)} position reports: nothing was flown",
                         source=source, field="track")
    x0, y0, _ = flight.track[0]
    moved = max(math.hypot(x - x0, y - y0) for x, y, _ in flight.track)
    if moved < NEVER_FLEW_M:
        raise InputError(f"the vehicle never flew: its {len(flight.track)} position reports "
                         f"stay within {moved:.1f} m of the first and no comparison is "
                         "possible", source=source, field="track")


def _check_matches(path: str, flight: RecordedFlight, pieces: list[Piece],
                   corners: list[tuple[int, Vec3]], planned: dict[int, float]) -> None:
    """The plan must be of the mission in the log: each corner it names is one of the log's
    waypoints, and (for mission documents) lies at the planned distance from its path."""
    known = [p for rm in flight.missions for _, p in nav_points(flight, rm.mission)]
    whole = Path(pieces)
    for i, (index, pos) in enumerate(corners):
        off = min((math.dist(pos, k) for k in known), default=math.inf)
        if off > PLAN_MATCH_M:
            raise InputError(f"corner {index} at {[round(c, 1) for c in pos]} is no waypoint "
                             f"of the missions in the log (nearest {off:.1f} m away): this "
                             "plan is of another mission", source=path, field=f"corner {index}")
        if index in planned:
            d = whole.closest(pos).distance
            if abs(d - planned[index]) > PLAN_MATCH_M:
                raise InputError(f"the plan passes item {index} of the logged mission at "
                                 f"{d:.1f} m, not the {planned[index]:.1f} m it says: this "
                                 "plan is of another mission", source=path,
                                 field=f"waypoints[{i}]")


def _load_plan(path: str, flight: RecordedFlight) -> tuple[list[Piece], list[tuple[int, Vec3]]]:
    doc = load_json_text(read_text(path), path)
    if not isinstance(doc, dict) or not isinstance(doc.get("path"), list):
        raise InputError("no 'path' list of pieces", source=path, field="path")
    try:
        pieces = as_pieces(doc["path"])
    except InputError as e:
        raise InputError(str(e), source=path) from None
    corners: list[tuple[int, Vec3]] = []
    planned: dict[int, float] = {}
    if isinstance(doc.get("transitions"), list):  # companion plan --json
        corners = [(int(t["waypoint"]), tuple(map(float, t["w2"]))) for t in doc["transitions"]]
    elif isinstance(doc.get("waypoints"), list):  # sync --json: seqs of the original mission
        original = flight.missions[0].mission if flight.missions else None
        by_seq = dict(nav_points(flight, original)) if original is not None else {}
        for i, w in enumerate(doc["waypoints"]):
            pos = w.get("position") or by_seq.get(int(w["index"]))
            if pos is None:
                raise InputError(f"waypoint {w['index']} is in neither the document nor the "
                                 "first mission in the log", source=path,
                                 field=f"waypoints[{i}]")
            corners.append((int(w["index"]), tuple(map(float, pos))))
            if isinstance(w.get("planned_closest_m"), (int, float)):
                planned[int(w["index"])] = float(w["planned_closest_m"])
    _check_matches(path, flight, pieces, corners, planned)
    return pieces, corners


def analyse(flight: RecordedFlight, plan: str | None
            ) -> tuple[list[Piece], list[WaypointResult], TrackComparison]:
    window_seqs = None
    if plan is not None:
        pieces, corners = _load_plan(plan, flight)
        if flight.missions:  # the items standing for the first corner and the plan's end
            first = corners[0][1] if corners else pieces[0].start
            a = nearest_item_seq(flight, flight.mission, first)
            b = nearest_item_seq(flight, flight.mission, pieces[-1].end)
            window_seqs = None if a is None or b is None else (a, b)
    else:
        pts = nav_points(flight, flight.mission)
        if len(pts) < 2:
            raise InputError("the mission on the vehicle has fewer than 2 waypoints",
                             field="mission")
        pieces, corners = polyline([p for _, p in pts]), pts
        window_seqs = (pts[0][0], pts[-1][0])
    rows, comparison = compare_flight(flight, pieces, corners, window_seqs)
    return pieces, rows, comparison


def document(flight: RecordedFlight, rows: list[WaypointResult],
             comparison: TrackComparison) -> dict[str, Any]:
    last = flight.missions[-1] if flight.missions else None
    return {
        "vehicle": list(flight.vehicle),
        "home": list(flight.home),
        "mission_items": len(last.mission) if last else 0,
        "mission_source": last.source if last else None,
        "track_samples": len(flight.track),
        "reached": [seq for _, seq in flight.reached],
        "waypoints": [{"index": r.index, "planned_closest_m": round(r.planned_closest_m, 3),
                       "flown_closest_m": round(r.flown_closest_m, 3)} for r in rows],
        "cross_track_m": {"max": round(comparison.crosstrack_max_m, 3),
                          "rms": round(comparison.crosstrack_rms_m, 3)},
    }


def table(rows: list[WaypointResult], comparison: TrackComparison) -> str:
    lines = [f"{'waypoint':>8}  {'planned m':>9}  {'flown m':>8}  {'flown-planned':>13}"]
    lines += [f"{r.index:>8}  {r.planned_closest_m:>9.1f}  {r.flown_closest_m:>8.1f}  "
              f"{r.flown_closest_m - r.planned_closest_m:>+13.1f}" for r in rows]
    lines.append(f"cross-track: max {comparison.crosstrack_max_m:.1f} m, "
                 f"RMS {comparison.crosstrack_rms_m:.1f} m")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    check_output(args.plot, "--plot")
    flight = read_tlog(args.tlog)
    check_flown(flight, args.tlog)
    pieces, rows, comparison = analyse(flight, args.plan)
    if args.plot:
        from companion.commands.track_plot import save_track_plot

        save_track_plot(pieces, flight.track, [(r.index, r.position) for r in rows], args.plot,
                        title=FilePath(args.tlog).name)
    decisions = (replanner_decisions(args.tlog, flight, args.airspeed, args.sensor_range)
                 if args.replanner else None)
    if args.json:
        doc = document(flight, rows, comparison)
        if decisions is not None:
            doc["replanner"] = [{"t_s": round(t, 3), "kind": d.kind, "text": d.describe()}
                                for t, d in decisions]
        print_json(doc)
        return 0
    last = flight.missions[-1] if flight.missions else None
    if last is not None:
        print(f"mission on the vehicle: {len(last.mission)} items ({last.source} at "
              f"{last.t_s:.1f} s); {len(flight.track)} position reports")
    print(table(rows, comparison))
    if decisions is not None:
        print(f"replanner: {len(decisions)} decisions")
        for t, d in decisions:
            print(f"  {t:7.1f} s  {d.kind}: {d.describe()}")
    if args.plot:
        print(f"plot: {args.plot}")
    return 0
