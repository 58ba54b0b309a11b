"""``companion plan``: a problem file in; a summary, JSON document, plot or smoothed file out.

Obstacles, geodesy, the mission file formats and the mission pipeline (numpy, pymap3d) are
imported only when the file needs them: a problem without obstacles is read and planned with the
pure-Python planner alone.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import replace

from companion.commands.options import (
    add_densify_arguments,
    check_densify_arguments,
    check_output,
    check_positive,
)
from companion.commands.output import print_json
from companion.commands.report import plan_document, plan_summary
from companion.errors import InputError
from companion.mission.problem import (
    MAX_AIRSPEED_MPS,
    MAX_DISTANCE_M,
    PROBLEM_SUFFIXES,
    Problem,
    load_problem,
)
from companion.planning.combined import forced, plan, select
from companion.planning.transitions import Kind
from companion.planning.vehicle import PAPER, Flyable, Vehicle

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing (plan's start-up)
if TYPE_CHECKING:
    from companion.pipeline import SmoothingSettings
    from companion.planning.avoidance import Environment

TRANSITIONS = ("auto", "simple", "gamma1", "gamma2", "loop")
MIN_BANK_DEG = 1.0  #: a smaller planning bank is a typing error (and rounds η to 1)
MAX_NU = 1000  #: tries per retry loop (Sec. 4.2); each costs a transition and its checks


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion plan`; sets ``func`` (args → exit status)."""
    p.description = ("Replace every corner by a flyable transition "
                     "(Hota & Ghose 2017, Sec. 3.4.1).")
    p.add_argument("mission", help="problem file (.yaml, see docs/file-formats.md) or mission file "
                                   "(.plan, .waypoints, .json items)")
    p.add_argument("--sensor-range", type=float, metavar="M",
                   help="dγ target in metres (default: the file's sensor_range)")
    p.add_argument("--transition", choices=TRANSITIONS, default="auto",
                   help="force one kind at every corner (default auto: the combined algorithm)")
    p.add_argument("--transition-shape", choices=("paper", "flyable"), default="paper",
                   help="paper (default): algorithm.md's γ; flyable: a straight between a γ's "
                        "arcs for the bank to reverse (ArduPlane's default RLL2SRV_TCONST "
                        "0.5 s) and arcs the calibrated airframe can sustain, as sync plans")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.add_argument("--plot", metavar="FILE.png", help="write a 3D plot of the plan")
    p.add_argument("-o", "--output", metavar="OUT",
                   help="write the smoothed mission in the format the suffix names (.plan, "
                        ".waypoints, .json items); from a problem file this needs its origin")
    m = p.add_argument_group("mission files (vehicle and densification)")
    m.add_argument("--airspeed", type=float, default=22.0, metavar="M/S",
                   help="planning airspeed for mission files (default 22, ArduPlane's cruise)")
    m.add_argument("--bank", type=float, default=35.0, metavar="DEG",
                   help="planning bank angle for mission files (default 35: ArduPlane's "
                        "45° roll limit less a 10° margin)")
    add_densify_arguments(m)
    m.add_argument("--acceptance-radius", type=int, default=0, metavar="M",
                   help="NAV_WAYPOINT param2 of every densified point, whole metres 0–255 "
                        "(default 0: the autopilot's WP_RADIUS)")
    g = p.add_argument_group("obstacles (Sec. 4)")
    g.add_argument("--obstacles", action="append", default=[], metavar="FILE",
                   help="obstacle-field file (buildings and fences) to add; repeatable")
    g.add_argument("--safety-margin", type=float, default=0.0, metavar="M",
                   help="metres added to every building radius (default 0)")
    g.add_argument("--nu", type=int, default=10, metavar="N",
                   help="ν: tries per retry loop of Sec. 4.2 (default 10)")
    g.add_argument("--epsilon", type=float, metavar="M",
                   help="ε: dγ step of the retries (default dγ/ν)")
    p.set_defaults(func=run)


def _environment(obstacles: tuple, args: argparse.Namespace) -> Environment | None:
    """The buildings and fences to avoid; None when there are none."""
    if not (math.isfinite(args.safety_margin) and args.safety_margin >= 0.0):
        raise InputError(f"must be a finite number ≥ 0, got {args.safety_margin}",
                         source="argument", field="--safety-margin")
    if not (obstacles or args.obstacles):
        return None
    from companion.mission.obstacle_field import cylinders_from_specs, environment_from_files

    env = environment_from_files(args.obstacles, cylinders=cylinders_from_specs(obstacles),
                                 margin_m=args.safety_margin)
    return env if env else None


def _sensor_range(args: argparse.Namespace, default: float) -> float:
    if args.sensor_range is None:
        return default
    if not (math.isfinite(args.sensor_range) and args.sensor_range >= 0.0):
        raise InputError(f"must be ≥ 0, got {args.sensor_range}", source="argument",
                         field="--sensor-range")
    return args.sensor_range


def _is_mission_file(path: str) -> bool:
    suffix = os.path.splitext(path)[1].lower()
    if suffix in PROBLEM_SUFFIXES:  # (the mission formats are not loaded to plan a problem)
        return False
    from companion.mission.formats import SUFFIXES

    return suffix in SUFFIXES


def _check_ranges(args: argparse.Namespace) -> None:
    """Each number option within what the planner's arithmetic holds (before any work)."""
    limits = (("sensor_range", 0.0, MAX_DISTANCE_M), ("airspeed", 0.0, MAX_AIRSPEED_MPS),
              ("chord", 0.0, MAX_DISTANCE_M), ("safety_margin", 0.0, MAX_DISTANCE_M),
              ("epsilon", 0.0, MAX_DISTANCE_M), ("nu", 1, MAX_NU))
    for name, lo, hi in limits:
        value = getattr(args, name)
        if value is not None and not (lo <= value <= hi):
            raise InputError(f"must be between {lo:g} and {hi:g}, got {value:g}",
                             source="argument", field=f"--{name.replace('_', '-')}")
    if args.epsilon is not None and args.epsilon <= 0.0:
        raise InputError(f"must be > 0, got {args.epsilon:g}", source="argument",
                         field="--epsilon")


def run(args: argparse.Namespace) -> int:
    _check_ranges(args)
    check_densify_arguments(args)
    check_output(args.output, "-o")
    check_output(args.plot, "--plot")
    if not 0 <= args.acceptance_radius <= 255:
        raise InputError(f"must be whole metres 0–255, got {args.acceptance_radius}",
                         source="argument", field="--acceptance-radius")
    if _is_mission_file(args.mission):
        return _run_mission(args)
    problem = load_problem(args.mission)
    problem = replace(problem, vehicle=_flyable(args).vehicle(
        problem.vehicle.airspeed_mps, problem.vehicle.max_load_factor))
    sensor = _sensor_range(args, problem.sensor_range_m)
    env = _environment(problem.obstacles, args)
    avoidance = None
    if env is not None:
        from companion.planning.avoidance import plan_avoiding

        kind = None if args.transition == "auto" else Kind(args.transition)
        avoidance = plan_avoiding(problem.waypoints, problem.vehicle, sensor, env, args.nu,
                                  args.epsilon, kind, source=problem.source)
        result = avoidance.plan
    else:
        selector = select if args.transition == "auto" else forced(Kind(args.transition))
        result = plan(problem.waypoints, problem.vehicle, sensor, selector, source=problem.source)
    doc = plan_document(result, avoidance)
    if args.output:
        _write_problem_output(problem, args, sensor, env)
    if args.plot:
        from companion.commands.plot import save_plan_plot

        save_plan_plot(result, args.plot, title=f"{problem.name}: {result.length_m:.1f} m",
                       environment=env)
    if args.json:
        print_json(doc)
    else:
        print(plan_summary(result, problem.name, avoidance))
        if args.plot:
            print(f"plot written to {args.plot}")
        if args.output:
            print(f"written to {args.output}")
    return 0


def _write_problem_output(problem: Problem, args: argparse.Namespace, sensor: float,
                          env: Environment | None) -> None:
    from pathlib import Path

    from companion.mission.convert import Home, mission_from_waypoints
    from companion.mission.formats import SUFFIXES, write_file
    from companion.mission.model import MissionSet
    from companion.pipeline import smooth

    out = Path(args.output)
    if not _is_mission_file(str(out)):
        raise InputError(f"unsupported output format {out.suffix!r} (use one of "
                         f"{', '.join(SUFFIXES)}; --json prints the plan document)",
                         source="argument", field="-o")
    if args.transition != "auto":
        raise InputError("a forced --transition cannot be written as a mission",
                         source="argument", field="-o")
    if problem.origin is None:
        raise InputError("writing a mission needs the problem's origin (home)",
                         source=problem.source, field="origin")
    o = problem.origin
    mission = mission_from_waypoints(problem.waypoints, Home(o.lat_deg, o.lon_deg, o.alt_m))
    settings = _settings(args, sensor, env, problem.vehicle.airspeed_mps,
                         problem.vehicle.max_load_factor)
    try:
        smoothed, _ = smooth(MissionSet(mission), settings)
    except InputError as e:
        raise e.located(problem.source) from None
    write_file(smoothed, out)


def _flyable(args: argparse.Namespace) -> Flyable:
    """``--transition-shape`` for a file planned without a vehicle: ArduPlane's firmware roll
    defaults (``parameters.ARDUPLANE_DEFAULTS``), as ``sync`` assumes when they do not answer."""
    if args.transition_shape == "paper":
        return PAPER
    from companion.autopilot.flight_model import flyable_for
    from companion.autopilot.parameters import ARDUPLANE_DEFAULTS

    return flyable_for(args.transition_shape, ARDUPLANE_DEFAULTS)


def _settings(args: argparse.Namespace, sensor: float, env: Environment | None,
              airspeed: float, eta: float) -> SmoothingSettings:
    from companion.pipeline import SmoothingSettings

    return SmoothingSettings(sensor, airspeed, eta, chord_tolerance_m=args.chord,
                             capacity=args.capacity, acceptance_radius_m=args.acceptance_radius,
                             environment=env, nu=args.nu,
                             epsilon_m=args.epsilon, flyable=_flyable(args))


def _run_mission(args: argparse.Namespace) -> int:
    if args.transition != "auto":
        raise InputError("--transition applies to problem files only", source="argument",
                         field="--transition")
    if not (math.isfinite(args.bank) and MIN_BANK_DEG <= args.bank < 89.0):
        raise InputError(f"must be between {MIN_BANK_DEG:g} and 89°, got {args.bank}",
                         source="argument", field="--bank")
    check_positive(args, "airspeed")
    from companion.mission.formats import read_mission_file, write_file
    from companion.pipeline import environment_for, smooth, smoothed_document

    loaded = read_mission_file(args.mission)
    original = loaded.missions
    env = _environment((), args)
    vehicle = Vehicle.from_bank(args.airspeed, math.radians(args.bank))
    settings = _settings(args, _sensor_range(args, 40.0), env, vehicle.airspeed_mps,
                         vehicle.max_load_factor)
    try:
        smoothed, result = smooth(original, settings)
    except InputError as e:
        raise e.located(args.mission) from None
    doc = smoothed_document(original, result)
    for warning in result.warnings:
        print(f"companion plan: warning: {warning}", file=sys.stderr)
    if args.output:
        write_file(smoothed, args.output, like=loaded.template)
    if args.plot:
        from companion.commands.plot import save_plan_plot

        save_plan_plot([sr.plan for sr in result.runs], args.plot,
                       title=os.path.basename(args.mission),
                       environment=environment_for(original, settings),
                       labels=[[f"item {seq}" for seq in sr.run.nav] for sr in result.runs])
    if args.json:
        print_json(doc)
        return 0
    print(f"{args.mission}: {doc['original_items']} items → {doc['smoothed_items']} items "
          f"(capacity {settings.capacity}), sensor range {settings.sensor_range_m:g} m")
    if not result.runs:
        print("no corner can be smoothed: the mission is unchanged")
    for run_doc, sr in zip(doc["runs"], result.runs):
        first, last = run_doc["items"]
        kinds = ", ".join(tr.kind.value for tr in sr.plan.transitions)
        print(f"  items {first}–{last}: {run_doc['length_m']:.1f} m, kinds {kinds}")
    for w in doc["waypoints"]:
        print(f"    item {w['index']:>4}: {w['kind']:<7} planned closest "
              f"{w['planned_closest_m']:.1f} m")
    for w in doc["sharp"]:
        print(f"    item {w['index']:>4}: kept sharp ({w['reason']}; docs/smoothing-rules.md)")
    if args.plot:
        print(f"plot written to {args.plot}")
    if args.output:
        print(f"written to {args.output}")
    return 0
