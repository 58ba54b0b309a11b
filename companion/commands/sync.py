"""``companion sync --connect URL``: pull the vehicle's mission, plan it for the autopilot that
will fly it, densify, push it verified (backup, write, read back, restore on failure).

The planning radius, the densified point spacing and every point's acceptance radius come from
the guidance parameters read over MAVLink (``companion/autopilot/guidance_plan.py``), at the
mission's own altitude; when the settings cannot fly the plan within tolerance, the report says
which parameter would fix it. What the report expects of the flight is computed, not written:
the items as the vehicle stores them are flown by the ArduPlane models with the parameters read
(``companion/autopilot/predict.py``), giving each waypoint's ``predicted_closest_m`` and the
overall ``predicted_cross_track_m`` (the models' RMS with their own error against the real plane
in quadrature, their maximum with it added: docs/flight-forecast.md). A parameter that does not
answer is named in a warning with the firmware default assumed for it
(``companion/autopilot/parameters.py``).

A mission that companion uploaded itself is recognised on the next sync (its read-back copy is
kept in the state directory) and is not smoothed twice; ``--force`` re-plans the original.
The work is :func:`companion.service.mission_sync.sync_mission`, which the daemon
(``companion serve``) runs too.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from companion.commands.options import (
    CAPACITY,
    CHORD_M,
    add_densify_arguments,
    check_densify_arguments,
)
from companion.commands.output import print_json
from companion.errors import CompanionError, InputError
from companion.link.safe_write import default_state_dir
from companion.link.session import LinkOptions, add_link_arguments, open_vehicle
from companion.link.signals import interruptible
from companion.service.mission_sync import (
    ENCODINGS,
    FORECAST_MODELS,
    RIGID_BODY,
    TRANSITION_SHAPES,
    Records,
    SyncOptions,
    SyncReport,
    recover_pending,
    sync_mission,
)
from companion.service.state_lock import hold_state_dir


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion sync`; sets ``func`` (args → exit status)."""
    p.description = ("Smooth the mission on the vehicle for its own guidance "
                     "settings and upload it verified, with a backup.")
    add_link_arguments(p)
    p.add_argument("--sensor-range", type=float, default=40.0, metavar="M",
                   help="dγ target in metres (default 40)")
    add_densify_arguments(p)
    p.add_argument("--transition-shape", choices=TRANSITION_SHAPES, default="flyable",
                   help="flyable (default): a straight between a γ's two arcs, as long as the "
                        "vehicle's roll controller (RLL2SRV_TCONST, RLL2SRV_RMAX) needs to "
                        "reverse the bank, same closest approach; paper: algorithm.md's γ")
    p.add_argument("--encoding", choices=ENCODINGS, default="predictive",
                   help="predictive (default): per corner, densified points or "
                        "NAV_LOITER_TURNS, whichever the ArduPlane models fly closest with the "
                        "vehicle's parameters; points: every arc densified")
    p.add_argument("--forecast-model", choices=FORECAST_MODELS, default=RIGID_BODY,
                   help="the model the forecast flies the upload with: rigid-body (default: "
                        "ArduPlane SITL's plane as a rigid body under ArduPlane's attitude "
                        "loops and TECS, nothing fitted, ~3 s of CPU) or point-mass (fitted, "
                        "~8× faster)")
    p.add_argument("--state-dir", type=Path, metavar="DIR",
                   help=f"backups and sync records (default {default_state_dir()})")
    p.add_argument("--force", action="store_true",
                   help="re-plan even if the vehicle has the mission companion last uploaded "
                        "(from the original it replaced)")
    p.add_argument("--dry-run", action="store_true",
                   help="plan and report; write nothing to the vehicle or the state directory "
                        "(no lock: runs beside companion serve)")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.set_defaults(func=run)


@dataclass(frozen=True, slots=True)
class SyncRequest:
    """What ``companion sync`` does besides reaching the vehicle."""

    sensor_range_m: float = 40.0
    chord_m: float = CHORD_M
    capacity: int = CAPACITY
    state_dir: Path | None = None  #: None: :func:`default_state_dir`
    force: bool = False  #: re-plan a mission companion uploaded itself
    dry_run: bool = False  #: plan and report, write nothing (:func:`dry_run`)
    transition_shape: str = "flyable"  #: see SyncOptions
    encoding: str = "predictive"  #: see SyncOptions
    forecast_model: str = RIGID_BODY  #: see SyncOptions

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> SyncRequest:
        return cls(args.sensor_range, args.chord, args.capacity, args.state_dir, args.force,
                   args.dry_run, args.transition_shape, args.encoding, args.forecast_model)


async def sync(link_options: LinkOptions, request: SyncRequest,
               progress: Callable[[str], None] | None = None) -> SyncReport:
    """Pull, plan for the vehicle's guidance settings, densify and push verified (the shared
    core, :func:`companion.service.mission_sync.sync_mission`); an upload an earlier run left
    half-done is recovered first. The state directory is this run's alone while it works
    (:func:`companion.service.state_lock.hold_state_dir`); a dry run's is not (:func:`dry_run`
    writes nothing). ``progress``: told of the planning's long steps as they start."""
    state = request.state_dir or default_state_dir()
    options = SyncOptions(request.sensor_range_m, request.chord_m, request.capacity,
                          link_options.attempts, transition_shape=request.transition_shape,
                          encoding=request.encoding, forecast_model=request.forecast_model)
    if request.dry_run:
        return await dry_run(link_options, state, options, request.force, progress)
    with hold_state_dir(state, "companion sync"):
        async with open_vehicle(link_options) as (link, vehicle):
            recovered = await recover_pending(link, vehicle, state, link_options.attempts)
            report = await sync_mission(link, vehicle, state, options, force=request.force,
                                        progress=progress)
    if recovered is not None:
        report.summary.insert(0, recovered)
    return report


async def dry_run(link_options: LinkOptions, state: Path, options: SyncOptions,
                  force: bool, progress: Callable[[str], None] | None = None) -> SyncReport:
    """``sync --dry-run``: read the vehicle, plan, forecast; write nothing, to the vehicle or
    to the state directory, so it takes no lock and runs beside ``serve`` or a sync. It
    reads the records (to know our own upload) and says so when they were not settled: an
    upload pending (another companion's in progress, or one interrupted, which a dry run
    does not recover) or records that changed while it ran."""
    async with open_vehicle(link_options) as (link, vehicle):
        records = Records.of(state, vehicle.system)
        before = records.snapshot()
        report = await sync_mission(link, vehicle, state, options, force=force, dry_run=True,
                                    progress=progress)
        after = records.snapshot()
    where = records.pending.parent
    warnings = []
    if before[2:] != (None, None) or after[2:] != (None, None):
        warnings.append(f"an upload is pending in {where} (another companion's, in progress, "
                        "or one interrupted, which the next sync or serve recovers); the dry "
                        "run left it and planned from what the vehicle holds now")
    if after != before:
        warnings.append(f"the records in {where} changed while the dry run read them "
                        "(another companion wrote them): this report may mix the two; run "
                        "it again")
    report.document["warnings"] = [*report.document.get("warnings", []), *warnings]
    report.summary[:0] = [f"warning: {w}" for w in warnings]
    return report


def error_document(e: CompanionError) -> dict:
    """What ``--json`` prints when a sync fails: the message and the exit status."""
    return {"error": str(e), "kind": type(e).__name__, "exit_code": e.exit_code,
            "verified": False}


def _progress(line: str) -> None:
    """The planning's long steps as they start, on stderr (stdout is the report, or the one
    JSON document of --json); none without a usable stderr: closed (``2>&-``: Python's
    ``sys.stderr`` is None, and ``print`` would write to stdout) or broken (its
    ``BrokenPipeError`` would end the sync, taken by ``cli.main`` for a closed stdout, exit 0
    with nothing done)."""
    if sys.stderr is None:
        return
    with contextlib.suppress(OSError):
        print(f"{line} …", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    try:
        if not (math.isfinite(args.sensor_range) and args.sensor_range >= 0.0):
            raise InputError(f"must be ≥ 0, got {args.sensor_range}", source="argument",
                             field="--sensor-range")
        check_densify_arguments(args)
        report = asyncio.run(interruptible(sync(LinkOptions.from_args(args),
                                                SyncRequest.from_args(args), _progress)))
    except CompanionError as e:
        if args.json:
            print_json(error_document(e))
        raise
    if args.json:
        print_json(report.document)
    else:
        for line in report.summary:
            print(line)
        for w in report.document["waypoints"]:
            expected = (f", expected {w['predicted_closest_m']:.1f} m"
                        if "predicted_closest_m" in w else "")
            print(f"  item {w['index']:>4}: {w['kind']:<7} planned closest "
                  f"{w['planned_closest_m']:.1f} m{expected}")
    return 0
