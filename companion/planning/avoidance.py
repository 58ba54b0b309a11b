"""Obstacle-aware selection of transitions (Hota & Ghose 2017, Sec. 4.2).

An :class:`Environment` holds the buildings (vertical cylinders, each radius grown by the safety
margin), a grid index over them and the geofences; it answers "where does this sequence of
pieces first hit something" exactly (:mod:`.obstacles`, :mod:`.fences`) and "how much room does
it leave".

:func:`plan_avoiding` runs the combined algorithm of Sec. 3.4.1 with the per-corner choice of
Sec. 4.2. At each corner the candidates are tried in the paper's order until one is clear:

1. the transition Sec. 3.4.1 picks;
2. the γ-trajectory of that family (γ2 when the pick was γ2, else γ1) with dγ = d0 − ρ·ε,
   ρ = 0 … ν−1, where d0 is the pick's dγ (dsensor after a simple turn) and ε defaults to
   d0/ν (the paper's ε1 = dsensor/ν, ε2 = dmax(d12)/ν, ε3 = dmax(d23)/ν); values where no
   γ-trajectory exists (dγ > ds) are skipped;
3. the other kinds: the other γ family over the same dγ values, then the simple turn (only when
   ds ≤ dsensor, so the waypoint stays within sensor range);
4. loops: the planar loop, then the non-planar loop of case 3(b) at ν values of s1.

Every candidate must fit on its legs. The straight parts of the path lie on the given legs, which
are checked first: a blocked leg is the user's input error. A corner where nothing is clear is
an :class:`~companion.errors.InfeasibleError` naming the corner, the kinds and the dγ values.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from companion.errors import InfeasibleError, InputError
from companion.geometry.exact import Contact
from companion.geometry.pieces import Line, Piece
from companion.geometry.spatial_index import GridIndex, piece_bbox
from companion.geometry.vec import Vec3
from companion.planning.combined import (
    Plan,
    forced,
    nonplanar_loop,
    plan,
    select,
    validate_waypoints,
)
from companion.planning.fences import Fence
from companion.planning.obstacles import Column, Cylinder
from companion.planning.transitions import (
    Corner,
    Kind,
    Transition,
    gamma1,
    gamma2,
    planar_loop,
    simple,
)
from companion.planning.vehicle import Vehicle

#: Obstacles farther than this from a transition are not looked at for its clearance (metres).
CLEARANCE_HORIZON_M = 200.0
#: Clearances are reported to within this (metres).
CLEARANCE_TOL_M = 1e-3


@dataclass(frozen=True, slots=True)
class Conflict:
    """The first contact of a sequence of pieces with an obstacle or a fence."""

    piece: int  #: index of the piece in the sequence
    contact: Contact  #: on that piece
    obstacle: int | None = None  #: index into Environment.cylinders
    fence: int | None = None  #: index into Environment.fences

    def to_dict(self) -> dict:
        d: dict = {"obstacle": self.obstacle} if self.obstacle is not None else {
            "fence": self.fence}
        d["contact"] = [round(c, 3) for c in self.contact.point]
        return d

    def what(self) -> str:
        return f"obstacle {self.obstacle}" if self.obstacle is not None else f"fence {self.fence}"

    def describe(self) -> str:
        return f"{self.what()} at {[round(c, 1) for c in self.contact.point]}"


@dataclass(frozen=True, slots=True)
class Clearance:
    """The least distance from a transition to any obstacle or fence near it."""

    distance_m: float
    obstacle: int | None = None
    fence: int | None = None


class Environment:
    """Buildings, safety margin and geofences (local metres, z up).

    ``cylinders`` are kept as given; every test uses them with ``margin_m`` added to the
    radius (Sec. 4.1, step 1).
    """

    def __init__(self, cylinders: Sequence[Cylinder] = (), margin_m: float = 0.0,
                 fences: Sequence[Fence] = (), cell_m: float | None = None,
                 fence_names: Sequence[str] = ()) -> None:
        if not (math.isfinite(margin_m) and margin_m >= 0.0):
            raise ValueError(f"safety margin must be a finite number ≥ 0, got {margin_m}")
        if len(fence_names) > len(fences):
            raise ValueError("more fence names than fences")
        self.cylinders: tuple[Cylinder, ...] = tuple(cylinders)
        self.fences: tuple[Fence, ...] = tuple(fences)
        #: What the user calls each fence (its place in the file), else "fence J".
        self.fence_names: tuple[str, ...] = tuple(fence_names) + tuple(
            f"fence {j}" for j in range(len(fence_names), len(self.fences)))
        self.margin_m = float(margin_m)
        x = np.array([c.x_m for c in self.cylinders], float)
        y = np.array([c.y_m for c in self.cylinders], float)
        r = np.array([c.radius_m for c in self.cylinders], float) + self.margin_m
        h = np.array([c.height_m for c in self.cylinders], float)
        self.index = GridIndex(x, y, r, h, cell_m)

    def __bool__(self) -> bool:
        return bool(self.cylinders or self.fences)

    def with_fences(self, fences: Sequence[Fence], names: Sequence[str] = ()) -> Environment:
        """The same buildings and margin with ``fences`` (called ``names``) added."""
        return Environment(self.cylinders, self.margin_m, [*self.fences, *fences],
                           fence_names=[*self.fence_names, *names])

    def name_of(self, conflict: Conflict) -> str:
        """The building or fence ``conflict`` hit, as the user knows it."""
        if conflict.fence is not None:
            return self.fence_names[conflict.fence]
        return conflict.what()

    def column(self, i: int) -> Column:
        ix = self.index
        return Column(float(ix.x[i]), float(ix.y[i]), float(ix.radius[i]), -math.inf,
                      float(ix.top[i]))

    def first_conflict(self, pieces: Sequence[Piece]) -> Conflict | None:
        """The earliest contact of ``pieces`` (flown in order) with a building or fence."""
        if not pieces or not self:
            return None
        for k, piece in enumerate(pieces):
            best: Conflict | None = None
            ids = self.index.query(piece_bbox(piece)) if len(self.index) else ()
            for i in ids:
                c = self.column(int(i)).first_contact(piece)
                if c is not None and (best is None or c.s_m < best.contact.s_m):
                    best = Conflict(k, c, obstacle=int(i))
            for j, fence in enumerate(self.fences):
                c = fence.first_breach(piece)
                if c is not None and (best is None or c.s_m < best.contact.s_m):
                    best = Conflict(k, c, fence=j)
            if best is not None:
                return best
        return None

    def clearance(self, pieces: Sequence[Piece],
                  horizon_m: float = CLEARANCE_HORIZON_M) -> Clearance | None:
        """The least distance from ``pieces`` to the buildings within ``horizon_m`` and to every
        fence, within :data:`CLEARANCE_TOL_M`; None when there is nothing to measure against."""
        best: Clearance | None = None
        for piece in pieces:
            lo, hi = piece_bbox(piece)
            ids = self.index.query((lo, hi), pad_m=horizon_m) if len(self.index) else []
            if len(ids):
                ix = self.index
                cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
                half = math.hypot(hi[0] - lo[0], hi[1] - lo[1]) / 2
                # a lower bound on each distance: from the box's circumcircle to the footprint
                bound = np.maximum(np.hypot(ix.x[ids] - cx, ix.y[ids] - cy) - half
                                   - ix.radius[ids], np.maximum(lo[2] - ix.top[ids], 0.0))
                for b, i in sorted(zip(bound.tolist(), ids.tolist())):
                    if best is not None and b >= best.distance_m:
                        break
                    if b > horizon_m:
                        break
                    d = self.column(i).clearance(piece, CLEARANCE_TOL_M)
                    if best is None or d < best.distance_m:
                        best = Clearance(d, obstacle=i)
            for j, fence in enumerate(self.fences):
                d = fence.clearance(piece, CLEARANCE_TOL_M)
                if best is None or d < best.distance_m:
                    best = Clearance(d, fence=j)
        return best


@dataclass(frozen=True, slots=True)
class Rejection:
    """A candidate transition that was tried at a corner and why it was not taken."""

    kind: Kind
    reason: str  #: "collision", "does not fit" (leads longer than the legs) or "does not exist"
    d_gamma_m: float | None = None
    s1_rad: float | None = None
    conflict: Conflict | None = None

    def to_dict(self) -> dict:
        d: dict = {"kind": self.kind.value, "reason": self.reason}
        if self.d_gamma_m is not None:
            d["d_gamma_m"] = round(self.d_gamma_m, 6)
        if self.s1_rad is not None:
            d["s1_rad"] = round(self.s1_rad, 6)
        if self.conflict is not None:
            d.update(self.conflict.to_dict())
        return d


@dataclass(frozen=True, slots=True)
class CornerReport:
    """What Sec. 4.2 did at one corner: the rejected candidates and the chosen one's room."""

    waypoint: int
    rejected: tuple[Rejection, ...]
    clearance: Clearance | None

    def to_dict(self) -> dict:
        c = self.clearance
        return {"rejected": [r.to_dict() for r in self.rejected],
                "clearance_m": None if c is None else round(c.distance_m, 3),
                "clearance_to": None if c is None else (
                    {"obstacle": c.obstacle} if c.obstacle is not None else {"fence": c.fence})}


@dataclass(frozen=True, slots=True)
class AvoidancePlan:
    """A plan chosen by Sec. 4.2 with what happened at each corner."""

    plan: Plan
    environment: Environment
    corners: tuple[CornerReport, ...]


@dataclass(frozen=True, slots=True)
class Alternative:
    """One transition Sec. 4.2 may try at a corner, built on demand."""

    kind: Kind
    build: Callable[[], Transition | None]
    d_gamma_m: float | None = None
    s1_rad: float | None = None


def _nonplanar_loops(corner: Corner, nu: int) -> list[Alternative]:
    """Case 3(b) loops at ν values of s1 evenly spread over [−π, π) (Sec. 3.3, Eqs. 23–39),
    all with radius rv."""
    s1_values = [-math.pi + 2.0 * math.pi * k / nu for k in range(nu)]
    return [Alternative(Kind.LOOP, partial(nonplanar_loop, corner, s1), s1_rad=s1)
            for s1 in s1_values]


def alternatives(corner: Corner, sensor_range_m: float, nu: int,
                epsilon_m: float | None) -> Iterator[Alternative]:
    """Sec. 4.2's order of retries at one corner (see the module docstring)."""
    first = select(corner, sensor_range_m)
    if first is not None:
        yield Alternative(first.kind, lambda: first, first.d_gamma_m)
    if corner.u is not None:
        d0 = first.d_gamma_m if first is not None and first.d_gamma_m is not None else (
            sensor_range_m)
        eps = d0 / nu if epsilon_m is None else epsilon_m
        d_values = [d0 - rho * eps for rho in range(nu) if d0 - rho * eps > 0.0]
        families = ((Kind.GAMMA2, gamma2), (Kind.GAMMA1, gamma1))
        if first is None or first.kind is not Kind.GAMMA2:
            families = families[::-1]
        for kind, make in families:
            for d in d_values:
                if first is not None and kind is first.kind and d == first.d_gamma_m:
                    continue
                yield Alternative(kind, lambda make=make, d=d: make(corner, d), d)
        if corner.ds_m <= sensor_range_m and (first is None or first.kind is not Kind.SIMPLE):
            yield Alternative(Kind.SIMPLE, lambda: simple(corner))
        if first is None or first.kind is not Kind.LOOP or not first.planar:
            yield Alternative(Kind.LOOP, lambda: planar_loop(corner))
    yield from _nonplanar_loops(corner, nu)


class _Selector:
    """The per-corner choice of Sec. 4.2 as a selector for :func:`combined.plan`, recording
    what it rejected. ``plan`` calls it once per corner, in order."""

    def __init__(self, env: Environment, nu: int, epsilon_m: float | None,
                 kind: Kind | None) -> None:
        self.env, self.nu, self.epsilon_m = env, nu, epsilon_m
        self.only = None if kind is None else (kind, forced(kind))
        self.reports: list[CornerReport] = []

    def _candidates(self, corner: Corner, sensor_range_m: float) -> Iterator[Alternative]:
        if self.only is None:
            return alternatives(corner, sensor_range_m, self.nu, self.epsilon_m)
        kind, make = self.only
        return iter([Alternative(kind, lambda: make(corner, sensor_range_m),
                                sensor_range_m if kind in (Kind.GAMMA1, Kind.GAMMA2) else None)])

    def __call__(self, corner: Corner, sensor_range_m: float) -> Transition | None:
        waypoint = len(self.reports) + 1
        rejected: list[Rejection] = []
        for cand in self._candidates(corner, sensor_range_m):
            tr = cand.build()
            if tr is None:
                rejected.append(Rejection(cand.kind, "does not exist", cand.d_gamma_m,
                                          cand.s1_rad))
                continue
            if not tr.fits():
                rejected.append(Rejection(cand.kind, "does not fit", cand.d_gamma_m,
                                          cand.s1_rad))
                continue
            conflict = self.env.first_conflict(tr.pieces)
            if conflict is None:
                self.reports.append(CornerReport(waypoint, tuple(rejected),
                                                 self.env.clearance(tr.pieces)))
                return tr
            rejected.append(Rejection(cand.kind, "collision", cand.d_gamma_m, cand.s1_rad,
                                      conflict))
        raise InfeasibleError(
            f"corner {waypoint} (waypoint {list(corner.w2)}): no collision-free transition; "
            f"tried {_tried(rejected) or 'nothing that exists here'}",
            corner=waypoint, tried=tuple(r.kind.value for r in rejected))


def _tried(rejected: Sequence[Rejection]) -> str:
    """"simple (collision); gamma1 dγ = 80.0, 72.0 m (does not exist); ..." in trying order."""
    groups: dict[tuple[str, str], list[str]] = {}
    for r in rejected:
        if r.s1_rad is not None:
            groups.setdefault(("non-planar loop s1 =", r.reason), []).append(f"{r.s1_rad:.2f}")
        elif r.d_gamma_m is not None:
            groups.setdefault((f"{r.kind.value} dγ =", r.reason), []).append(
                f"{r.d_gamma_m:.1f}")
        else:
            groups.setdefault((r.kind.value, r.reason), [])
    out = []
    for (label, reason), items in groups.items():
        unit = " rad" if label.startswith("non-planar") else " m"
        values = f" {', '.join(items)}{unit}" if items else ""
        out.append(f"{label}{values} ({reason})")
    blockers = {r.conflict.what() for r in rejected if r.conflict is not None}
    hits = f"; blocked by {', '.join(sorted(blockers))}" if blockers else ""
    return "; ".join(out) + hits


class BlockedLegError(InputError):
    """A leg of the given waypoints crosses a building or fence (Sec. 4.1, step 1)."""

    def __init__(self, leg: int, blocker: str, contact: Vec3, source: str) -> None:
        self.leg = leg
        self.blocker = blocker
        self.contact = contact
        super().__init__(f"leg {leg}→{leg + 1} is blocked by {blocker} (at "
                         f"{[round(c, 1) for c in contact]} m local)", source=source,
                         field=f"waypoints[{leg}]")

    def in_mission(self, seqs: Sequence[int]) -> InputError:
        """The same, for a run of mission items ``seqs`` (the waypoints' item numbers)."""
        a, b = seqs[self.leg], seqs[self.leg + 1]
        return InputError(f"the leg from item {a} to item {b} is blocked by {self.blocker}: "
                          f"move item {a} or {b}, or the fence", field=f"mission item {a}")


def check_legs(waypoints: Sequence[Vec3], env: Environment, source: str = "waypoints") -> None:
    """The given legs must be clear themselves (Sec. 4.1, step 1): else a
    :class:`BlockedLegError` naming the leg and the obstacle or fence."""
    for i, (a, b) in enumerate(zip(waypoints, waypoints[1:])):
        conflict = env.first_conflict([Line(a, b)])
        if conflict is not None:
            raise BlockedLegError(i, env.name_of(conflict), conflict.contact.point, source)


def plan_avoiding(waypoints: Sequence[Sequence[float]], vehicle: Vehicle | Sequence[Vehicle],
                  sensor_range_m: float, env: Environment, nu: int = 10,
                  epsilon_m: float | None = None, kind: Kind | None = None,
                  source: str = "waypoints") -> AvoidancePlan:
    """The combined trajectory whose every transition is clear of ``env`` (Sec. 4.2).

    ``nu`` (ν) is the number of tries per retry loop, ``epsilon_m`` (ε) the dγ step (default
    d0/ν). ``kind`` forces one transition kind at every corner (checked, never replaced).
    Raises InputError for blocked legs, InfeasibleError for a corner with no clear transition.
    """
    if isinstance(nu, bool) or not isinstance(nu, int) or nu < 1:
        raise InputError(f"ν must be an integer ≥ 1, got {nu!r}", source="argument", field="nu")
    if epsilon_m is not None and not (math.isfinite(epsilon_m) and epsilon_m > 0.0):
        raise InputError(f"ε must be a number > 0, got {epsilon_m!r}", source="argument",
                         field="epsilon")
    pts = validate_waypoints(waypoints, source)
    check_legs(pts, env, source)
    selector = _Selector(env, nu, epsilon_m, kind)
    result = plan(pts, vehicle, sensor_range_m, selector, source=source)
    return AvoidancePlan(result, env, tuple(selector.reports))


__all__ = ["AvoidancePlan", "BlockedLegError", "Clearance", "Conflict", "CornerReport",
           "Environment", "Rejection", "check_legs", "plan_avoiding"]
