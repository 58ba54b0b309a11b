"""``companion demo``: the whole story on loopback, in well under a minute.

1. start the simulated ArduPlane (:mod:`companion.sim.vehicle`) on 127.0.0.1, its clock
   ``--speedup`` times faster than real time, recording a tlog;
2. upload the bundled mission (:mod:`companion.mission.demo_mission`, also ``missions/demo.plan``:
   docs/autopilots.md "The demo mission") as a ground station would: a plain MAVLink upload,
   retried while the vehicle is still booting;
3. ``companion sync``: read the vehicle's guidance parameters and mission, plan, densify,
   push verified (:func:`sync_vehicle`, one call);
4. hold the simulated clock, run it on to the next whole second, arm, AUTO, let it go, and fly
   until the mission ends in RTL: the flight starts from the same state at the same simulated
   time whatever the wall clock did before, so one ``--seed`` gives one flight and one table;
5. read the tlog back (:mod:`companion.link.flight_log`) and print, per corner, the planned and
   flown closest approach and the cross-track error against the planned pieces; the plot.

Each step is printed as it happens (to stderr with ``--json``), ``sync``'s computed
expectation of the flight among them. ``--json`` prints one document: the sync fields
(docs/file-formats.md; with the expectation per waypoint ``predicted_closest_m`` and overall
``predicted_cross_track_m``) plus per waypoint ``flown_closest_m``, ``cross_track_m``
``{max, rms}``, ``seed`` and ``flight_s``. Without ``--out`` the tlog and backups live in a
temporary directory removed at the end.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from companion.commands import sync as sync_command
from companion.commands.options import check_output
from companion.commands.output import print_json
from companion.commands.track_plot import save_track_plot
from companion.errors import InputError, LinkError
from companion.geometry.pieces import Line
from companion.geometry.tracking import as_pieces
from companion.link.connection import MavlinkLink
from companion.link.flight_log import compare_flight, nearest_item_seq, read_tlog
from companion.link.session import LinkOptions
from companion.mission.convert import Home
from companion.mission.demo_mission import FIRST_WAYPOINT_ITEM, demo_mission
from companion.mission.formats import read_plan
from companion.mission.messages import MissionResult
from companion.mission.model import Cmd, Mission
from companion.mission.protocol import Upload
from companion.service.launch_heading import heading_line
from companion.service.mission_sync import FORECAST_MODELS, RIGID_BODY
from companion.sim.process import add_vehicle_model
from companion.sim.scenario import Scenario
from companion.sim.vehicle import Mode, SimVehicle, VehicleServer


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion demo`; sets ``func`` (args → exit status)."""
    p.description = ("Start a simulated ArduPlane, upload the bundled mission as "
                     "a ground station would, sync it, fly it, and compare the "
                     "flown track with the plan.")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.add_argument("--plot", metavar="FILE.png",
                   help="where to write the plot (default: demo.png in the output directory)")
    p.add_argument("--mission", metavar="FILE.plan",
                   help="the mission a ground station uploads first (default: the bundled "
                        "missions/demo.plan, docs/autopilots.md \"The demo mission\")")
    p.add_argument("--sensor-range", type=float, default=40.0, metavar="M",
                   help="dγ target in metres (default 40)")
    p.add_argument("--speedup", type=float, default=40.0,
                   help="simulated seconds per wall second (default 40)")
    p.add_argument("--out", metavar="DIR", help="keep the tlog, backups and plot here "
                                                "(default: a temporary directory, removed)")
    p.add_argument("--seed", type=int, default=0,
                   help="the simulated link's random seed (default 0); one seed, one flight")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter of the simulated ArduPlane before the sync, e.g. "
                        "NAVL1_PERIOD=6 (repeatable)")
    p.add_argument("--no-sync", action="store_true",
                   help="fly the uploaded mission as it is (the baseline: plain waypoints)")
    p.add_argument("--forecast-model", choices=FORECAST_MODELS, default=RIGID_BODY,
                   help="the model sync's forecast (the expected column) flies: rigid-body "
                        "(default, as sync) or point-mass")
    add_vehicle_model(p, RIGID_BODY)
    p.set_defaults(func=run)


def parse_params(pairs: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` strings as a parameter mapping."""
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name or not math.isfinite(number):
            raise InputError(f"want NAME=VALUE with a finite number, got {pair!r}",
                             source="argument", field="--param")
        out[name.strip().upper()] = number
    return out


def plain_document(mission: Mission) -> dict[str, Any]:
    """The sync-shaped document of a mission flown as it is: the legs between its waypoints
    are the plan, and every interior waypoint is meant to be overflown (planned 0 m)."""
    home = Home.of(mission[0])
    nav = [it for it in mission.items[1:] if it.command == Cmd.NAV_WAYPOINT]
    pts = [home.to_local(it) for it in nav]
    return {"original_items": len(mission), "smoothed_items": len(mission),
            "uploaded_items": len(mission), "kinds": [],
            "verified": False, "backup": None,
            "waypoints": [{"index": it.seq, "planned_closest_m": 0.0, "kind": "plain"}
                          for it in nav[1:-1]],
            "path": [Line(a, b).to_dict() for a, b in zip(pts, pts[1:])]}


# --- sync, one call ------------------------------------------------------------------------------

async def sync_vehicle(url: str, sensor_range_m: float, state_dir: Path,
                       forecast_model: str = RIGID_BODY,
                       progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """``companion sync --connect URL --sensor-range M --state-dir DIR --forecast-model
    MODEL``, in this process (as system 253), its planning's steps told to ``progress``; its
    JSON document."""
    report = await sync_command.sync(
        LinkOptions(url, source_system=253),
        sync_command.SyncRequest(sensor_range_m=sensor_range_m, state_dir=state_dir,
                                 forecast_model=forecast_model), progress)
    if not report.document.get("verified"):
        raise LinkError("sync did not upload a verified mission: " + "; ".join(report.summary))
    return report.document


async def upload_as_gcs(link: MavlinkLink, mission: Mission, attempts: int = 20) -> None:
    """A plain upload, as a ground station does it; NO_SPACE (the vehicle still booting) is
    retried a little later."""
    for _ in range(attempts):
        out = await link.run(Upload(mission))
        if out.ok:
            return
        if out.ack != MissionResult.NO_SPACE:
            raise LinkError(f"the ground station's upload failed: {out}")
        await asyncio.sleep(0.1)
    raise LinkError("the vehicle kept answering NO_SPACE")


#: Progress lines while flying, every this many simulated seconds.
PROGRESS_S = 60.0


async def _fly(sim: SimVehicle, server: VehicleServer, pilot_url: str, limit_sim_s: float,
               say: Callable[[str], None]) -> tuple[float, float]:
    """Arm and AUTO (a ground station's second link, on ``pilot_url``) on a held clock at a
    whole simulated second, fly to the end of the mission; the flight's simulated start and
    end times."""
    async with MavlinkLink(pilot_url, source_system=254) as pilot:
        await pilot.wait_vehicle(10.0)  # (a held clock sends no heartbeat)
        start = float(math.ceil(sim.now_s) + 1)
        server.hold(start)
        try:
            for command, params, what in ((400, (1.0,), "arming"),
                                          (176, (1.0, Mode.AUTO), "AUTO")):
                result = await pilot.command(command, *params)
                if result != 0:
                    raise LinkError(f"the vehicle refused {what} (MAV_RESULT {result})")
        finally:
            server.release()
    total = len(sim.mission.stored()) - 1
    say(f"flying: armed and in AUTO, {total} mission items")
    end = start + limit_sim_s
    shown = start
    while sim.mode == Mode.AUTO and sim.now_s < end:
        await asyncio.sleep(0.05)
        if sim.now_s >= shown + PROGRESS_S:
            shown += PROGRESS_S
            say(f"flying: {shown - start:.0f} s simulated, item {sim.mission.current_seq} of "
                f"{total}")
    if sim.mode == Mode.AUTO:
        raise LinkError(f"the flight did not end within {limit_sim_s:g} simulated seconds")
    return start, sim.mode_since_s


async def demo(args: argparse.Namespace, out_dir: Path, mission: Mission, name: str,
               say: Callable[[str], None]) -> tuple[dict[str, Any], Path, float]:
    """The sync document, the tlog and the flight's simulated duration."""
    sim = SimVehicle(Scenario(seed=args.seed, params=parse_params(args.param),
                              model=args.vehicle_model))
    tlog = out_dir / "demo.tlog"
    stop = asyncio.Event()
    async with VehicleServer(sim, ["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"],
                             speedup=args.speedup, tlog=tlog) as server:
        runner = asyncio.create_task(server.run(stop))
        url, pilot_url = (f"udpout:127.0.0.1:{server.local_port(i)}" for i in (0, 1))
        say(f"simulated ArduPlane on 127.0.0.1:{server.local_port()}, seed {args.seed}, "
            f"{args.speedup:g}× real time, flying the {args.vehicle_model} model")
        try:
            async with MavlinkLink(url) as link:
                info = await link.wait_vehicle(10.0)
                say(f"connected: vehicle {info.system} heard")
                await upload_as_gcs(link, mission)
            say(f"uploaded: a ground station uploaded {name} ({len(mission)} items)")
            if args.no_sync:
                result = plain_document(mission)
                say("no sync: the plain mission is flown as uploaded (the baseline)")
            else:
                result = await sync_vehicle(url, args.sensor_range, out_dir / "state",
                                            args.forecast_model,
                                            lambda line: say(f"sync: {line} …"))
                say(f"synced: {result['uploaded_items']} items pushed and verified")
                if "guidance" in result:
                    say(f"guidance: {result['guidance']['verdict']}")
                    if "launch_heading" in result["guidance"]:
                        say(heading_line(result["guidance"]["launch_heading"]))
                if "prediction" in result:
                    say(result["prediction"]["verdict"])
            start, end = await _fly(sim, server, pilot_url, 3600.0, say)
            say(f"done: mission complete after {end - start:.1f} s simulated in AUTO; "
                "the vehicle returns home (RTL)")
        finally:
            stop.set()
            try:
                await asyncio.wait_for(runner, 5.0)
            except asyncio.TimeoutError:
                runner.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await runner
                print("companion demo: the vehicle did not stop in 5 s; cancelled",
                      file=sys.stderr)
    return result, tlog, end - start


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise InputError("must be a positive number", source="argument", field="--speedup")
    parse_params(args.param)  # bad pairs are input errors before anything starts
    check_output(args.plot, "--plot")
    mission = read_plan(args.mission).mission if args.mission else demo_mission()
    name = args.mission or "the bundled demo mission"
    if args.out:
        out_dir = Path(args.out)
        out_dir.mkdir(parents=True, exist_ok=True)
        return _report(args, out_dir, mission, name)
    with tempfile.TemporaryDirectory(prefix="companion-demo-") as tmp:
        return _report(args, Path(tmp), mission, name)


def _report(args: argparse.Namespace, out_dir: Path, mission: Mission, name: str) -> int:
    stream = sys.stderr if args.json else sys.stdout

    def say(line: str) -> None:
        print(line, file=stream, flush=True)

    t0 = time.monotonic()
    synced, tlog, flight_s = asyncio.run(demo(args, out_dir, mission, name, say))
    flight = read_tlog(tlog)
    pieces = as_pieces(synced["path"])
    home = Home(*flight.home)
    corners = [(w["index"], home.to_local(mission[w["index"]])) for w in synced["waypoints"]]
    flown = flight.mission
    # from w1 on (the bundled mission's lead-in turn is not part of the Tracking comparison)
    first = next((p for i, p in corners if i >= FIRST_WAYPOINT_ITEM or args.mission),
                 corners[0][1] if corners else None)
    window = (nearest_item_seq(flight, flown, first) if first is not None else None,
              nearest_item_seq(flight, flown, pieces[-1].end))
    rows, comparison = compare_flight(flight, pieces, corners,
                                      None if None in window else window)
    plot = Path(args.plot) if args.plot else out_dir / "demo.png" if args.out else None
    if plot is not None:
        save_track_plot(pieces, flight.track, [(r.index, r.position) for r in rows], plot,
                        title="companion demo: flown (simulated ArduPlane) over planned")
    planned = {w["index"]: w for w in synced["waypoints"]}
    if args.json:
        doc = dict(synced)
        doc["waypoints"] = [{**planned[r.index], "flown_closest_m": round(r.flown_closest_m, 3)}
                            for r in rows]
        doc["cross_track_m"] = {"max": round(comparison.crosstrack_max_m, 3),
                                "rms": round(comparison.crosstrack_rms_m, 3)}
        doc.update(seed=args.seed, vehicle_model=args.vehicle_model,
                   flight_s=round(flight_s, 3),
                   tlog=str(tlog) if args.out else None, plot=str(plot) if plot else None)
        print_json(doc)
        return 0
    print(f"flown in AUTO: {flight_s:.1f} s simulated ({time.monotonic() - t0:.1f} s wall for "
          "the whole demo)")
    print(f"{'waypoint':>8}  {'kind':<8}  {'planned m':>9}  {'expected m':>10}  "
          f"{'flown m':>8}")
    for r in rows:
        w = planned[r.index]
        expected = f"{w['predicted_closest_m']:>10.1f}" if "predicted_closest_m" in w \
            else f"{'-':>10}"
        print(f"{r.index:>8}  {w.get('kind', ''):<8}  {r.planned_closest_m:>9.1f}  "
              f"{expected}  {r.flown_closest_m:>8.1f}")
    print(f"cross-track against the planned path: max {comparison.crosstrack_max_m:.1f} m, "
          f"RMS {comparison.crosstrack_rms_m:.1f} m")
    if plot is not None:
        print(f"plot: {plot}")
    if args.out:
        print(f"tlog: {tlog}  (companion replay {tlog})")
    else:
        print("(the tlog and backups were temporary: keep them with --out DIR)")
    return 0
