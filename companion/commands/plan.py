"""``companion plan``: a problem file in; a summary, JSON document, plot or smoothed file out."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path as FilePath

from ..errors import InputError
from ..geometry.avoidance import Environment, plan_avoiding
from ..geometry.combined import forced, plan, select
from ..geometry.transitions import Kind
from ..obstacle_field import cylinders_from_specs, load_obstacle_field
from ..problem import Problem, load_problem
from ..report import plan_document, plan_summary

TRANSITIONS = ("auto", "simple", "gamma1", "gamma2", "loop")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan the smoothed trajectory of a mission or problem file",
                       description="Replace every corner by a flyable transition "
                                   "(Hota & Ghose 2017, Sec. 3.4.1).")
    p.add_argument("mission", help="problem file (YAML, see contracts.md)")
    p.add_argument("--sensor-range", type=float, metavar="M",
                   help="dγ target in metres (default: the file's sensor_range)")
    p.add_argument("--transition", choices=TRANSITIONS, default="auto",
                   help="force one kind at every corner (default auto: the combined algorithm)")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.add_argument("--plot", metavar="FILE.png", help="write a 3D plot of the plan")
    p.add_argument("-o", "--output", metavar="OUT", help="write the plan (.json)")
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


def _environment(problem: Problem, args: argparse.Namespace) -> Environment:
    if not (math.isfinite(args.safety_margin) and args.safety_margin >= 0.0):
        raise InputError(f"must be a finite number ≥ 0, got {args.safety_margin}",
                         source="argument", field="--safety-margin")
    cylinders = list(cylinders_from_specs(problem.obstacles))
    fences = []
    for path in args.obstacles:
        extra = load_obstacle_field(path)
        cylinders.extend(extra.cylinders)
        fences.extend(extra.fences)
    return Environment(cylinders, args.safety_margin, fences)


def run(args: argparse.Namespace) -> int:
    problem = load_problem(args.mission)
    sensor = problem.sensor_range_m if args.sensor_range is None else args.sensor_range
    if args.sensor_range is not None and not args.sensor_range >= 0.0:
        raise InputError(f"must be ≥ 0, got {args.sensor_range}", source="argument",
                         field="--sensor-range")
    env = _environment(problem, args)
    avoidance = None
    if env:
        kind = None if args.transition == "auto" else Kind(args.transition)
        avoidance = plan_avoiding(problem.waypoints, problem.vehicle, sensor, env, args.nu,
                                  args.epsilon, kind, source=problem.source)
        result = avoidance.plan
    else:
        selector = select if args.transition == "auto" else forced(Kind(args.transition))
        result = plan(problem.waypoints, problem.vehicle, sensor, selector, source=problem.source)
    doc = plan_document(result, avoidance)
    if args.output:
        out = FilePath(args.output)
        if out.suffix.lower() != ".json":
            raise InputError(f"unsupported output format {out.suffix!r} (use .json)",
                             source="argument", field="-o")
        out.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    if args.plot:
        from ..plot import save_plan_plot

        save_plan_plot(result, args.plot, title=f"{problem.name}: {result.length_m:.1f} m",
                       environment=env if env else None)
    if args.json:
        json.dump(doc, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(plan_summary(result, problem.name, avoidance))
        if args.plot:
            print(f"plot written to {args.plot}")
    return 0
