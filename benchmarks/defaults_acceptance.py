"""Issue 14's acceptance in the simulator: missions planned as ``sync`` plans them
(``service.mission_sync.plan_upload``) for ArduPlane's default settings (the SITL ``plane``
model's parameters, NAVL1_PERIOD 15), flown by the ArduPlane models from a launch at home.

Missions: the Tracking mission (the demo's) at dsensor 40 and 80; a survey grid of 800 m lines
150 m apart (180° turns); three random 3D missions (8 waypoints, legs 300–900 m, climbs up to
10 %). Per row: the worst corner |flown − planned|, the cross-track RMS / max against the
planned path, the items uploaded, the arcs flown as loiters, and the time the encoding choice
took. ``--choice-bench`` times the choice alone for a 50-corner random mission;
``--choice-sharing`` counts, for it and the missions above, what of the choice's flights is
flown twice: the same inputs, or the same items from the same start up to a point (what a
memo of whole flights or of a shared prefix would save).

Run: PYTHONPATH=. python benchmarks/defaults_acceptance.py [--shape flyable|paper]
     [--encoding predictive|points] [--choice-bench] [--choice-sharing]
     (prints numbers; no assertions)
"""

from __future__ import annotations

import argparse
import math
import random
import time

from companion.autopilot.guidance_plan import GuidanceSettings
from companion.autopilot.parameters import GUIDANCE_PARAMETERS, SITL_PLANE, resolve
from companion.autopilot.storage import Dialect
from companion.mission.convert import mission_from_waypoints
from companion.mission.demo_mission import HOME, demo_mission
from companion.mission.model import Mission, MissionSet
from companion.service.mission_sync import PlannedUpload, SyncOptions, plan_upload


def survey(lines: int = 6, length_m: float = 800.0, spacing_m: float = 150.0,
           up_m: float = 120.0) -> list[tuple[float, float, float]]:
    """A lawnmower: a lead-in, then ``lines`` north–south lines ``spacing_m`` apart."""
    pts = [(0.0, -400.0, up_m)]
    for k in range(lines):
        e = k * spacing_m
        ends = [(e, 0.0, up_m), (e, length_m, up_m)]
        pts.extend(ends if k % 2 == 0 else ends[::-1])
    return pts


def random_3d(seed: int, n: int = 8) -> list[tuple[float, float, float]]:
    """``n`` waypoints, legs 300–900 m, turns of 30–150°, climbs up to 10 %."""
    rng = random.Random(seed)
    pts = [(0.0, 300.0, 100.0)]
    heading = rng.uniform(0.0, 2.0 * math.pi)
    for _ in range(n - 1):
        leg = rng.uniform(300.0, 900.0)
        x, y, z = pts[-1]
        z = min(400.0, max(60.0, z + leg * rng.uniform(-0.1, 0.1)))
        pts.append((x + leg * math.sin(heading), y + leg * math.cos(heading), z))
        heading += rng.choice((-1.0, 1.0)) * math.radians(rng.uniform(30.0, 150.0))
    return pts


def missions() -> list[tuple[str, Mission, float]]:
    out = [("Tracking, dsensor 40", demo_mission(), 40.0),
           ("Tracking, dsensor 80", demo_mission(), 80.0),
           ("survey grid, 180° turns at 150 m", mission_from_waypoints(survey(), HOME), 40.0)]
    for seed in (1, 2, 3):
        out.append((f"random 3D mission, seed {seed}",
                    mission_from_waypoints(random_3d(seed), HOME), 40.0))
    return out


def planned(mission: Mission, sensor_m: float, shape: str, encoding: str) -> PlannedUpload:
    read = {name: SITL_PLANE[name] for name in GUIDANCE_PARAMETERS["ardupilot"]}
    resolved = resolve("ardupilot", read)
    settings = GuidanceSettings.from_ardupilot(resolved.values)
    options = SyncOptions(sensor_range_m=sensor_m, transition_shape=shape, encoding=encoding)
    return plan_upload(MissionSet(mission), settings, read, resolved, options,
                       Dialect.ARDUPILOT, True)


def table(shape: str, encoding: str) -> None:
    print(f"shape {shape}, encoding {encoding}, ArduPlane SITL plane defaults (NAVL1_PERIOD 15)")
    print("| mission | corners \\|flown − planned\\| (m) | worst | RMS / max (m) | items | "
          "loiters / pre-compensated | choice s |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, mission, sensor in missions():
        t0 = time.perf_counter()
        up = planned(mission, sensor, shape, encoding)
        f = up.forecast
        assert f is not None
        errs = [abs(a - b) for a, b in zip(f.predicted_m, f.planned_m)]
        enc = up.document.get("encoding", {})
        loiters = sum(c["loitered_arcs"] for c in enc.get("corners", []))
        comp = sum(c["chosen"] == "points, pre-compensated" for c in enc.get("corners", []))
        print(f"| {name} | {', '.join(f'{e:.1f}' for e in errs)} | {max(errs):.1f} | "
              f"{f.crosstrack_rms_m:.1f} / {f.crosstrack_max_m:.0f} | "
              f"{up.document['smoothed_items']} | {loiters} / {comp} | "
              f"{enc.get('choice_s', 0.0):.2f} ({time.perf_counter() - t0:.1f} s in all) |")


def choice_bench() -> None:
    """The encoding choice for a 50-corner random mission (52 waypoints)."""
    mission = mission_from_waypoints(random_3d(7, n=52), HOME)
    t0 = time.perf_counter()
    up = planned(mission, 40.0, "flyable", "predictive")
    total = time.perf_counter() - t0
    enc = up.document["encoding"]
    flown = sum(1 for c in enc["corners"] if c["scores"])
    print(f"50-corner mission: {len(enc['corners'])} corners, {flown} with candidates flown, "
          f"choice {enc['choice_s']:.2f} s ({enc['choice_cpu_s']:.2f} s of CPU), "
          f"planning + choice + forecast {total:.2f} s")


def choice_sharing() -> None:
    """The choice's flights (``encoding_choice.fly_window``, recorded as ``_fly`` calls it):
    how many have the inputs of an earlier one; how many share their first items with an
    earlier flight of their window (same pieces, entry state, run-up, airframe and rate: a
    memoised prefix could start them there); the loiter candidates flown; and the share of
    the metres flown before the transition's first point (the run-up and the 100 m of leg
    before the transition) in the flights after a window's first: what a prefix memo would
    save if that point were the same in every candidate."""
    from companion.autopilot import encoding_choice
    from companion.autopilot.mission_runner import LoiterTurns

    plain = encoding_choice.fly_window
    flights: list[tuple] = []

    def recording(pieces, items, params, airframe, entry=None, handoff=None, runup_m=0.0,
                  leg_start=None, physics_hz=encoding_choice.PHYSICS_HZ):
        flights.append((tuple(pieces), tuple(items), params, airframe, entry, handoff,
                        runup_m if entry is None else 0.0, leg_start, physics_hz))
        return plain(pieces, items, params, airframe, entry, handoff, runup_m, leg_start,
                     physics_hz)

    bench = ("50-corner mission of --choice-bench",
             mission_from_waypoints(random_3d(7, n=52), HOME), 40.0)
    encoding_choice.fly_window = recording
    try:
        for name, mission, sensor in [bench, *missions()]:
            flights.clear()
            encoding_choice._choose_window.cache_clear()
            planned(mission, sensor, "flyable", "predictive")
            windows: dict[tuple, list[tuple]] = {}
            for f in flights:
                pieces, items, params, airframe, entry, handoff, runup, leg, hz = f
                windows.setdefault((pieces, params, airframe, entry, runup, leg, hz),
                                   []).append(items)
            prefixed = 0
            before_m = total_m = 0.0
            for (pieces, *_, runup, _leg, _hz), runs in windows.items():
                length = runup + sum(p.length for p in pieces)
                total_m += length * len(runs)
                before_m += (runup + pieces[0].length) * (len(runs) - 1)
                for k, items in enumerate(runs):
                    if any(a[:1] == items[:1] for a in runs[:k]):
                        prefixed += 1
            loiters = sum(any(isinstance(it, LoiterTurns) for it in f[1]) for f in flights)
            print(f"{name}: {len(flights)} flights in {len(windows)} windows, "
                  f"{len(flights) - len(set(flights))} with an earlier one's inputs, "
                  f"{prefixed} sharing their first item with an earlier one of their window, "
                  f"{loiters} loiter candidates; metres before the transition's first point "
                  f"in the flights after a window's first: {before_m / total_m:.0%} of all")
    finally:
        encoding_choice.fly_window = plain


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--shape", default="flyable", choices=("flyable", "paper"))
    p.add_argument("--encoding", default="predictive", choices=("predictive", "points"))
    p.add_argument("--choice-bench", action="store_true")
    p.add_argument("--choice-sharing", action="store_true")
    args = p.parse_args()
    if args.choice_sharing:
        choice_sharing()
    elif args.choice_bench:
        choice_bench()
    else:
        table(args.shape, args.encoding)


if __name__ == "__main__":
    main()
