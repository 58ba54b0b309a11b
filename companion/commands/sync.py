"""``companion sync --connect URL``: pull the vehicle's mission, plan it for the autopilot that
will fly it, densify, push it verified (backup, write, read back, restore on failure).

The planning radius, the densified point spacing and every point's acceptance radius come from
the guidance parameters read over MAVLink (``companion/autopilot/guidance_plan.py``), at the
mission's own altitude; when the settings cannot fly the plan within tolerance, the report says
which parameter would fix it. What the report expects of the flight is computed, not written:
the items as the vehicle stores them are flown by the ArduPlane models with the parameters read
(``companion/autopilot/predict.py``), giving each waypoint's ``predicted_closest_m`` and the
overall ``predicted_cross_track_m``. A parameter that does not answer is named in a warning
with the firmware default assumed for it (``companion/autopilot/parameters.py``).

A mission that companion uploaded itself is recognised on the next sync (its read-back copy is
kept in the state directory) and is not smoothed twice; ``--force`` re-plans the original.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.guidance_plan import GuidancePlan, GuidanceSettings, derive
from companion.autopilot.parameters import (
    ARDUPLANE_DEFAULTS,
    GUIDANCE_PARAMETERS,
    ResolvedParameters,
    resolve,
)
from companion.autopilot.predict import Prediction, mean_altitude_amsl_m, predict
from companion.autopilot.storage import ardupilot_stored_form, mismatches
from companion.commands.options import add_densify_arguments, check_densify_arguments
from companion.errors import CompanionError, InputError, LinkError
from companion.geometry.tracking import as_pieces
from companion.link.connection import MavlinkLink, VehicleInfo
from companion.link.safe_write import default_state_dir, retrying, safe_push
from companion.link.session import add_link_arguments, dialect_of, open_vehicle
from companion.mission.convert import Home
from companion.mission.formats import read_items_json, write_items_json
from companion.mission.model import Mission, MissionSet, MissionType
from companion.mission.protocol import Download
from companion.pipeline import SmoothingSettings, smooth, smoothed_document
from companion.planning.atmosphere import G_MPS2
from companion.planning.vehicle import Vehicle


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sync", help="pull, smooth, densify and push the vehicle's mission",
                       description="Smooth the mission on the vehicle for its own guidance "
                                   "settings and upload it verified, with a backup.")
    add_link_arguments(p)
    p.add_argument("--sensor-range", type=float, default=40.0, metavar="M",
                   help="dγ target in metres (default 40)")
    add_densify_arguments(p)
    p.add_argument("--state-dir", type=Path, metavar="DIR",
                   help=f"backups and sync records (default {default_state_dir()})")
    p.add_argument("--force", action="store_true",
                   help="re-plan even if the vehicle has the mission companion last uploaded "
                        "(from the original it replaced)")
    p.add_argument("--dry-run", action="store_true",
                   help="plan and report, upload nothing")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.set_defaults(func=run)


@dataclass(frozen=True, slots=True)
class SyncReport:
    document: dict
    summary: list[str]


def planning_vehicle(guidance: GuidancePlan) -> Vehicle:
    """The planner's vehicle for the derived turn radius R at the groundspeed V (Eq. 1 solved
    for η: R = V²/(g√(η²−1)))."""
    v = guidance.groundspeed_mps
    k = v * v / (G_MPS2 * guidance.turn_radius_m)
    return Vehicle(v, math.sqrt(1.0 + k * k), g=G_MPS2)


def _records(state: Path, vehicle: VehicleInfo) -> tuple[Path, Path]:
    base = state / "synced"
    return base / f"sys{vehicle.system}-uploaded.json", base / f"sys{vehicle.system}-original.json"


async def _guidance(link: MavlinkLink, vehicle: VehicleInfo
                    ) -> tuple[GuidanceSettings, dict, ResolvedParameters]:
    """The guidance settings from the parameters read; what was read; every parameter with
    the firmware default for those that did not answer."""
    autopilot = "ardupilot" if vehicle.is_ardupilot else "px4"
    params = await link.read_params(list(GUIDANCE_PARAMETERS[autopilot]))
    resolved = resolve(autopilot, params)
    settings = (GuidanceSettings.from_ardupilot if vehicle.is_ardupilot
                else GuidanceSettings.from_px4)(resolved.values)
    return settings, params, resolved


def predicted(doc: dict, original: Mission, uploaded: Mission, resolved: ResolvedParameters,
              altitude_amsl_m: float) -> Prediction | None:
    """Fly ``uploaded`` as ArduPilot stores it with the ArduPlane models; add each waypoint's
    ``predicted_closest_m`` and the overall ``predicted_cross_track_m`` to ``doc``. None (and
    nothing added) when there is no smoothed path to compare with."""
    if not doc["path"] or not doc["waypoints"]:
        return None
    home = Home.of(original[0])
    stored = Mission([ardupilot_stored_form(it) for it in uploaded.items])
    params = ArduPlaneParams.from_autopilot(resolved.values, ARDUPLANE_DEFAULTS)
    corners = [home.to_local(original[w["index"]]) for w in doc["waypoints"]]
    p = predict(stored, home, params, as_pieces(doc["path"]), corners,
                altitude_amsl_m=altitude_amsl_m)
    for w, closest in zip(doc["waypoints"], p.predicted_m):
        w["predicted_closest_m"] = round(closest, 3)
    doc["predicted_cross_track_m"] = {"rms": round(p.crosstrack_rms_m, 3),
                                      "max": round(p.crosstrack_max_m, 3)}
    doc["prediction"] = {"verdict": p.verdict, "completed": p.completed,
                         "worst_corner_m": round(p.worst_corner_m, 3),
                         "navl1_period_s": p.period_s,
                         "altitude_amsl_m": round(p.altitude_amsl_m, 1)}
    return p


async def sync(args: argparse.Namespace) -> SyncReport:
    state = args.state_dir or default_state_dir()
    async with open_vehicle(args) as (link, vehicle):
        dialect = dialect_of(vehicle)
        run = retrying(link.run, args.attempts)
        settings, params, resolved = await _guidance(link, vehicle)
        out = await run(Download(MissionType.MISSION))
        if not out.ok or out.mission is None:
            raise LinkError(f"cannot read the vehicle's mission: {out}")
        pulled = out.mission
        uploaded_rec, original_rec = _records(state, vehicle)
        ours = uploaded_rec.exists() and not mismatches(  # the record is a read-back
            read_items_json(uploaded_rec).mission, pulled, dialect, stored=True)
        wanted = plan_settings(args, params)
        changed = _changed_settings(uploaded_rec, wanted) if ours else []
        if ours and not args.force and not changed:
            doc = {"original_items": len(pulled), "smoothed_items": len(pulled),
                   "uploaded_items": 0, "kinds": [], "verified": True, "backup": None,
                   "already_synced": True, "waypoints": [], "path": []}
            return SyncReport(doc, ["the vehicle already has the mission companion sync "
                                    "uploaded last, planned with these settings; nothing to do "
                                    "(--force re-plans it)"])
        notes = [f"settings changed since the last sync ({', '.join(changed)}): re-planning "
                 "the original mission"] if changed else []
        original = read_items_json(original_rec).mission if ours else pulled
        altitude_amsl_m = (mean_altitude_amsl_m(original, Home.of(original[0]))
                           if vehicle.is_ardupilot and len(original) else 0.0)
        guidance = derive(settings, altitude_amsl_m)
        vehicle_model = planning_vehicle(guidance)
        smoothing = SmoothingSettings(
            args.sensor_range, vehicle_model.airspeed_mps, vehicle_model.max_load_factor,
            chord_tolerance_m=args.chord, capacity=args.capacity,
            acceptance_radius_m=guidance.acceptance_m, max_chord_m=guidance.point_spacing_m,
            dialect=dialect)
        fence = await run(Download(MissionType.FENCE))  # stay inside the vehicle's own
        current = MissionSet(original, fence.mission if fence.ok and fence.mission else
                             MissionSet().fence)
        smoothed, result = smooth(current, smoothing)
        doc = smoothed_document(current, result)
        doc["fence_items"] = len(current.fence)
        doc["uploaded_items"] = 0
        doc["guidance"] = {"params": params, "assumed": {
            n: resolved.values[n] for n in resolved.assumed},
            "altitude_amsl_m": round(altitude_amsl_m, 1), **guidance.to_dict()}
        doc["warnings"] = [*resolved.warnings(), *doc.get("warnings", [])]
        fixes = guidance.fixes if result.runs else ()  # advice for a plan that exists
        summary = [*notes, f"guidance: {guidance.verdict}", *(f"to fix: {f}" for f in fixes),
                   f"planning radius {guidance.turn_radius_m:.1f} m ({guidance.limited_by}), "
                   f"point spacing ≤ {guidance.point_spacing_m:.1f} m, acceptance radius "
                   f"{guidance.acceptance_m} m", *(f"warning: {w}" for w in doc["warnings"])]
        if result.runs and vehicle.is_ardupilot:
            forecast = predicted(doc, original, smoothed.mission, resolved, altitude_amsl_m)
            if forecast is not None:
                summary.append(forecast.verdict)
        elif result.runs:
            summary.append("no flight forecast: the flight models are ArduPlane's")
        if not result.runs:
            summary.append("no corner can be smoothed")
        if args.dry_run or not result.runs:
            doc.update(verified=False, backup=None)
            return SyncReport(doc, summary + ["nothing uploaded"])
        report = await safe_push(link.run, MissionSet(smoothed.mission), dialect=dialect,
                                 state_dir=state, label=f"sys{vehicle.system}",
                                 attempts=args.attempts)
        write_items_json(MissionSet(report.stored["mission"]), uploaded_rec, private=True,
                         settings=wanted)
        write_items_json(MissionSet(original), original_rec, private=True)
        doc.update(verified=True, backup=str(report.backup),
                   uploaded_items=len(smoothed.mission))
        summary.append(f"{len(original)} items → {len(smoothed.mission)} items, uploaded and "
                       f"verified; previous mission backed up to {report.backup}")
        return SyncReport(doc, summary)


def plan_settings(args: argparse.Namespace, params: dict) -> dict:
    """What a sync's plan depends on besides the mission: recorded with each upload, and a
    reason to plan again when it changes."""
    return {"sensor_range_m": args.sensor_range, "chord_m": args.chord,
            "capacity": args.capacity, **{f"param {k}": v for k, v in params.items()}}


def _changed_settings(record: Path, wanted: dict) -> list[str]:
    """``"sensor_range_m 40 → 80"`` for each setting that differs from the record's."""
    try:
        before = json.loads(record.read_text()).get("settings", {})
    except (OSError, json.JSONDecodeError):
        before = {}
    return [f"{k} {before.get(k, '?')} → {v}" for k, v in wanted.items() if before.get(k) != v]


def error_document(e: CompanionError) -> dict:
    """What ``--json`` prints when a sync fails: the message and the exit status."""
    return {"error": str(e), "kind": type(e).__name__, "exit_code": e.exit_code,
            "verified": False}


def run(args: argparse.Namespace) -> int:
    try:
        if not (math.isfinite(args.sensor_range) and args.sensor_range >= 0.0):
            raise InputError(f"must be ≥ 0, got {args.sensor_range}", source="argument",
                             field="--sensor-range")
        check_densify_arguments(args)
        report = asyncio.run(sync(args))
    except CompanionError as e:
        if args.json:
            json.dump(error_document(e), sys.stdout)
            sys.stdout.write("\n")
        raise
    if args.json:
        json.dump(report.document, sys.stdout)
        sys.stdout.write("\n")
    else:
        for line in report.summary:
            print(line)
        for w in report.document["waypoints"]:
            expected = (f", expected {w['predicted_closest_m']:.1f} m"
                        if "predicted_closest_m" in w else "")
            print(f"  item {w['index']:>4}: {w['kind']:<7} planned closest "
                  f"{w['planned_closest_m']:.1f} m{expected}")
    return 0

