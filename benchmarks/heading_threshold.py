"""How far the launch may turn before an upload's plan is measurably wrong: the demo (Tracking)
mission planned as ``sync`` plans it (``service.mission_sync.plan_upload``) for a launch at
``--planned`` degrees, then flown by the ArduPlane models (the forecast) from launches turned
by δ; beside it, the same mission planned for the turned heading and flown from it (what
``serve`` uploads after its re-plan). Per δ: the worst corner |flown − planned| and the
cross-track RMS / max against the planned path, for the stale plan and the re-planned one.
This sets ``serve``'s ``heading_replan_deg`` default (docs/serve.md).

Run: PYTHONPATH=. python benchmarks/heading_threshold.py [--planned 225] [--deltas 0,5,10,...]
     (prints numbers; no assertions)
"""

from __future__ import annotations

import argparse
import math

from companion.autopilot.guidance_plan import GuidanceSettings
from companion.autopilot.parameters import GUIDANCE_PARAMETERS, SITL_PLANE, resolve
from companion.autopilot.storage import Dialect
from companion.mission.demo_mission import demo_mission
from companion.mission.model import MissionSet
from companion.service.launch_heading import LaunchHeading
from companion.service.mission_sync import (
    PlannedUpload,
    SyncOptions,
    plan_upload,
    predicted,
)


def plan(heading_deg: float) -> tuple[PlannedUpload, object]:
    read = {name: SITL_PLANE[name] for name in GUIDANCE_PARAMETERS["ardupilot"]}
    resolved = resolve("ardupilot", read)
    settings = GuidanceSettings.from_ardupilot(resolved.values)
    up = plan_upload(MissionSet(demo_mission()), settings, read, resolved,
                     SyncOptions(forecast=False), Dialect.ARDUPILOT, True, True,
                     LaunchHeading(math.radians(heading_deg), "benchmark"))
    return up, resolved


def flown(up: PlannedUpload, resolved: object, heading_deg: float) -> tuple[float, float, float]:
    doc = {**up.document, "waypoints": [dict(w) for w in up.document["waypoints"]]}
    original = demo_mission()
    f = predicted(doc, original, up.smoothed.mission, resolved,  # type: ignore[arg-type]
                  doc["guidance"]["altitude_amsl_m"], math.radians(heading_deg))
    assert f is not None
    worst = max(abs(a - b) for a, b in zip(f.predicted_m, f.planned_m))
    return worst, f.crosstrack_rms_m, f.crosstrack_max_m


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--planned", type=float, default=225.0)
    p.add_argument("--deltas", default="0,5,10,15,20,30,45,90")
    args = p.parse_args()
    stale, resolved = plan(args.planned)
    print(f"demo mission planned for a launch at {args.planned:g}° "
          f"({stale.document['smoothed_items']} items), ArduPlane SITL plane defaults")
    print("| δ (°) | stale plan: worst corner / RMS / max (m) | re-planned: worst / RMS / max "
          "(m) | items |")
    print("| --- | --- | --- | --- |")
    for d in (float(x) for x in args.deltas.split(",")):
        h = (args.planned + d) % 360.0
        s = flown(stale, resolved, h)
        fresh, _ = plan(h)
        r = flown(fresh, resolved, h)
        print(f"| {d:g} | {s[0]:.1f} / {s[1]:.1f} / {s[2]:.0f} | {r[0]:.1f} / {r[1]:.1f} / "
              f"{r[2]:.0f} | {fresh.document['smoothed_items']} |", flush=True)


if __name__ == "__main__":
    main()
