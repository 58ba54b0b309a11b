"""A plan as its JSON document (docs/file-formats.md, `companion plan --json`) and as a text
summary."""

from __future__ import annotations

from collections.abc import Callable

from companion.geometry.vec import Vec3
from companion.planning.combined import Plan

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing (plan's start-up)
if TYPE_CHECKING:  # (numpy: imported only where obstacles are planned)
    from companion.planning.avoidance import AvoidancePlan, CornerReport


def _rounder() -> Callable[[Vec3], list[float]]:
    """3-vectors rounded to the document's 6 decimals, each waypoint once (it is w3, w2 and
    w1 of three corners: ``round`` is most of the document's time). ``round(c, 6)`` bit for
    bit; where c·10⁶ is a whole number N (a coordinate as files write them) that is N / 10⁶,
    which is what ``round`` computes (N = round(c·10⁶) below 2⁵¹: the product's error is
    under ½; the quotient of two exact doubles is correctly rounded, as ``round``'s decimal
    is) at a tenth of its cost."""
    done: dict[int, list[float]] = {}

    def r(v: Vec3) -> list[float]:
        out = done.get(id(v))
        if out is None:
            x, y, z = v[0] * 1e6, v[1] * 1e6, v[2] * 1e6
            if x.is_integer() and y.is_integer() and z.is_integer() and \
                    -1e15 < x < 1e15 and -1e15 < y < 1e15 and -1e15 < z < 1e15:
                out = [x / 1e6, y / 1e6, z / 1e6]
            else:
                out = [round(v[0], 6), round(v[1], 6), round(v[2], 6)]
            done[id(v)] = out
        return out

    return r


def plan_document(plan: Plan, avoidance: AvoidancePlan | None = None) -> dict:
    """The ``--json`` document of ``companion plan``; with ``avoidance`` (Sec. 4.2) every
    transition also names what was rejected at its corner and why, and its clearance."""
    pieces = plan.path.pieces
    path = [p.to_dict() for p in pieces]
    transitions = []
    _r = _rounder()
    for i, (tr, k) in enumerate(zip(plan.transitions, plan.first_pieces), start=1):
        c = tr.corner
        d_gamma = tr.d_gamma_m
        own = tr.pieces
        n = len(own)
        transition = {
            "waypoint": i,
            "kind": tr.kind._value_,  # (Enum.value is a Python-level property: 1 µs a call)
            "w1": _r(c.w1), "w2": _r(c.w2), "w3": _r(c.w3),
            "radius_m": round(tr.radius_m, 6),
            "closest_m": round(tr.closest_m, 6),
            "d_gamma_m": None if d_gamma is None else round(d_gamma, 6),
            "planar": tr.planar,
            # the path's own dicts where its pieces k, k + 1, … are the transition's
            "pieces": path[k:k + n] if pieces[k:k + n] == own else [p.to_dict() for p in own],
        }
        if avoidance is not None:
            transition.update(avoidance.corners[i - 1].to_dict())
        transitions.append(transition)
    doc = {
        "length_m": round(plan.length_m, 6),
        "flight_time_s": round(plan.flight_time_s, 6),
        "kinds": [k._value_ for k in plan.kinds],
        "rh_m": round(plan.vehicle.rh_m, 6),
        "rv_m": round(plan.vehicle.rv_m, 6),
        "sensor_range_m": plan.sensor_range_m,
        "transitions": transitions,
        "path": path,
    }
    if avoidance is not None:
        env = avoidance.environment
        doc["obstacles"] = {"cylinders": len(env.cylinders), "fences": len(env.fences),
                            "safety_margin_m": env.margin_m}
    return doc


def _avoidance_lines(report: CornerReport) -> list[str]:
    out = []
    for r in report.rejected:
        if r.reason == "does not exist":
            continue
        what = r.kind.value
        if r.d_gamma_m is not None:
            what += f" dγ {r.d_gamma_m:.2f} m"
        if r.s1_rad is not None:
            what += f" s1 {r.s1_rad:.2f}"
        why = r.reason if r.conflict is None else f"hits {r.conflict.describe()}"
        out.append(f"{'':8}rejected {what}: {why}")
    return out


def plan_summary(plan: Plan, name: str = "", avoidance: AvoidancePlan | None = None) -> str:
    """A short human-readable table of the plan (with Sec. 4.2's rejections and clearances)."""
    v = plan.vehicle
    lines = [
        f"{name or 'plan'}: {len(plan.waypoints)} waypoints, va {v.airspeed_mps:g} m/s, "
        f"η {v.max_load_factor:g}, rh {v.rh_m:.2f} m, rv {v.rv_m:.2f} m, "
        f"sensor range {plan.sensor_range_m:g} m",
        f"{'corner':>6}  {'kind':<8} {'radius m':>9} {'closest m':>10} {'dγ m':>8}"
        + ("" if avoidance is None else f" {'clear m':>8}"),
    ]
    for i, tr in enumerate(plan.transitions, start=1):
        dg = "-" if tr.d_gamma_m is None else f"{tr.d_gamma_m:.2f}"
        kind = tr.kind.value + ("" if tr.planar else "*")
        row = (f"{'w' + str(i + 1):>6}  {kind:<8} {tr.radius_m:9.2f} "
               f"{tr.closest_m:10.2f} {dg:>8}")
        if avoidance is not None:
            report = avoidance.corners[i - 1]
            clear = report.clearance
            row += f" {'-' if clear is None else f'{clear.distance_m:.2f}':>8}"
            lines.append(row)
            lines.extend(_avoidance_lines(report))
        else:
            lines.append(row)
    lines.append(f"length {plan.length_m:.2f} m, flight time {plan.flight_time_s:.2f} s, "
                 f"kinds {', '.join(k.value for k in plan.kinds)}")
    if avoidance is not None:
        env = avoidance.environment
        lines.append(f"obstacles: {len(env.cylinders)} buildings (safety margin "
                     f"{env.margin_m:g} m), {len(env.fences)} fences; every transition clear")
    if any(not t.planar for t in plan.transitions):
        lines.append("* non-planar loop (three planes, radius rv)")
    return "\n".join(lines)
