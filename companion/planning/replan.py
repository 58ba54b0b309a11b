"""Replanning for moving obstacles (end of Sec. 5.2): other transitions for the corners ahead.

When :func:`~companion.planning.conflicts.predict` sees a conflict on the timed planned path,
:func:`resolve` tries, at each corner whose transition starts ahead of own ship (and within the
horizon), the alternatives Sec. 4.2 allows there (γ at other dγ, γ1↔γ2, the simple turn, the
planar loop, non-planar loops at ν values of s1 — all keep the waypoint within sensor range, a
loop through it), re-chains the corners after it with the combined selection, and keeps the
candidate that is conflict-free against every track over the horizon, clear of the static
environment, and adds the least flight time. Nothing found: a :class:`Fallback`.

:class:`Replanner` adds the hysteresis: one encounter (a set of conflicting tracks) gives one
replan; the original plan comes back once the original is conflict-free again. Pure: time
and own ship's progress are passed in; decisions are frozen values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

from companion.errors import CompanionError, InputError
from companion.planning.avoidance import Environment, alternatives
from companion.planning.combined import Plan, plan, select
from companion.planning.conflicts import (
    DEFAULT_HORIZON_S,
    DEFAULT_VOLUME,
    Prediction,
    ProtectedVolume,
    predict,
)
from companion.planning.traffic import Track
from companion.planning.transitions import Corner, Transition

#: a corner whose transition starts closer ahead than this is not changed (own ship may
#: already be turning into it by the time the rewrite lands), metres
MIN_LEAD_M = 50.0


class FallbackAction(Enum):
    LOITER = "loiter"
    RTL = "rtl"


@dataclass(frozen=True, slots=True)
class CornerChange:
    """Corner ``waypoint`` (index into the plan's waypoints) flies ``new`` instead of ``old``."""

    waypoint: int
    old: Transition
    new: Transition

    def describe(self) -> str:
        d = "" if self.new.d_gamma_m is None else f" dγ {self.new.d_gamma_m:.0f} m"
        return f"w{self.waypoint} {self.old.kind.value}→{self.new.kind.value}{d}"


@dataclass(frozen=True, slots=True)
class Resolution:
    """A conflict-free plan: the change, the flight time it adds, what it resolved."""

    plan: Plan
    change: CornerChange
    added_time_s: float
    conflicts: tuple[Prediction, ...]  #: the predictions on the old plan that it resolves


@dataclass(frozen=True, slots=True)
class Fallback:
    """Nothing ahead resolves the conflicts: ``action`` (loiter where it is, or RTL)."""

    action: FallbackAction
    conflicts: tuple[Prediction, ...]
    tried: int  #: candidate transitions tried


def _conflicts(pl: Plan, s0_m: float, speed_mps: float, tracks: Sequence[Track], now_s: float,
               volume: ProtectedVolume, horizon_s: float) -> tuple[Prediction, ...]:
    return tuple(p for p in predict(pl.path, s0_m, speed_mps, tracks, now_s, volume, horizon_s)
                 if p.conflict)


def _with_change(base: Plan, k: int, new: Transition, env: Environment | None) -> Plan | None:
    """``base`` with corner k's transition replaced by ``new``; the corners before it kept as
    they are, the ones after it re-chained by the combined selection (None if that fails)."""
    count = [0]

    def selector(corner: Corner, sensor_range_m: float) -> Transition | None:
        i = count[0]
        count[0] += 1
        if i < k:
            return base.transitions[i]
        if i == k:
            return new
        tr = select(corner, sensor_range_m)
        if tr is not None and env and env.first_conflict(tr.pieces) is not None:
            return None
        return tr

    try:
        return plan(base.waypoints, base.vehicles, base.sensor_range_m, selector)
    except CompanionError:
        return None


def resolve(base: Plan, s0_m: float, speed_mps: float, tracks: Sequence[Track], now_s: float,
            *, volume: ProtectedVolume = DEFAULT_VOLUME, horizon_s: float = DEFAULT_HORIZON_S,
            env: Environment | None = None, nu: int = 10,
            fallback: FallbackAction = FallbackAction.LOITER) -> Resolution | Fallback | None:
    """None when ``base`` is conflict-free over the horizon; else the least-added-time
    single-corner :class:`Resolution`, or a :class:`Fallback` when no corner ahead has one.

    ``s0_m`` is own ship's arc length along ``base.path``, ``speed_mps`` its ground speed.
    """
    if nu < 1:
        raise InputError(f"nu must be ≥ 1, got {nu}", field="nu")
    conflicts = _conflicts(base, s0_m, speed_mps, tracks, now_s, volume, horizon_s)
    if not conflicts:
        return None
    reach_m = s0_m + speed_mps * horizon_s
    best: Resolution | None = None
    tried = 0
    for k, old in enumerate(base.transitions):
        start_m = base.path.piece_start_s(base.first_pieces[k]) if old.pieces else (
            base.corner_s_m(k))
        if start_m < s0_m + MIN_LEAD_M:
            continue
        if start_m > reach_m:
            break
        for alt in alternatives(old.corner, base.sensor_range_m, nu, None):
            tr = alt.build()
            if tr is None or not tr.fits() or tr == old:
                continue
            if env and env.first_conflict(tr.pieces) is not None:
                continue
            tried += 1
            candidate = _with_change(base, k, tr, env)
            if candidate is None:
                continue
            added_s = (candidate.path.length - base.path.length) / speed_mps
            if best is not None and added_s >= best.added_time_s:
                continue
            if _conflicts(candidate, s0_m, speed_mps, tracks, now_s, volume, horizon_s):
                continue
            best = Resolution(candidate, CornerChange(k + 1, old, tr), added_s, conflicts)
    if best is not None:
        return best
    return Fallback(fallback, conflicts, tried)


@dataclass(frozen=True, slots=True)
class Decision:
    """What the replanner decided at ``time_s``: fly ``plan`` (``kind`` says why)."""

    time_s: float
    kind: str  #: "replan", "revert", "fallback"
    plan: Plan | None
    detail: Resolution | Fallback | None
    tracks: frozenset[str]

    def describe(self) -> str:
        if isinstance(self.detail, Resolution):
            c = min(self.detail.conflicts, key=lambda p: p.time_to_conflict_s or math.inf)
            return (f"traffic {c.ident} conflict in {c.time_to_conflict_s:.0f} s at "
                    f"{c.horizontal_m:.0f} m; {self.detail.change.describe()}, "
                    f"{self.detail.added_time_s:+.1f} s")
        if isinstance(self.detail, Fallback):
            ids = ", ".join(sorted(self.tracks))
            return f"traffic {ids}: no conflict-free transition ahead; {self.detail.action.value}"
        return "traffic clear; original plan restored"


@dataclass(slots=True)
class Replanner:
    """Hysteresis over :func:`resolve`: at most one replan per encounter.

    ``original`` is the mission's own plan. :meth:`step` is called with the live tracks and
    own ship's arc length on the plan being flown; it returns a :class:`Decision` when the
    plan to fly changes, else None.
    """

    original: Plan
    volume: ProtectedVolume = DEFAULT_VOLUME
    horizon_s: float = DEFAULT_HORIZON_S
    env: Environment | None = None
    fallback: FallbackAction = FallbackAction.LOITER
    flying: Plan = field(init=False)
    encounter: frozenset[str] = field(init=False, default=frozenset())
    #: arc length where the changed corner's transition starts (a revert only before it)
    change_start_m: float = field(init=False, default=math.inf)
    decisions: list[Decision] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self.flying = self.original

    def step(self, now_s: float, s_m: float, speed_mps: float,
             tracks: Sequence[Track]) -> Decision | None:
        live = {t.ident for t in tracks}
        if self.encounter:
            ahead = s_m < self.change_start_m  # the plans agree up to the changed corner
            if not (self.encounter & live) or (ahead and not _conflicts(
                    self.original, s_m, speed_mps, tracks, now_s, self.volume,
                    self.horizon_s)) or (not ahead and self._passed(now_s, s_m, speed_mps,
                                                                     tracks)):
                self.encounter = frozenset()
                self.change_start_m = math.inf
                if self.flying is self.original:
                    return None
                if not ahead:  # the change is flown already: it is the plan from here on
                    self.original = self.flying
                    return None
                self.flying = self.original
                return self._decide(Decision(now_s, "revert", self.original, None,
                                             frozenset()))
            # same encounter: keep the replanned path unless it is no longer conflict-free
            if not _conflicts(self.flying, s_m, speed_mps, tracks, now_s, self.volume,
                              self.horizon_s):
                return None
        out = resolve(self.flying, s_m, speed_mps, tracks, now_s, volume=self.volume,
                      horizon_s=self.horizon_s, env=self.env, fallback=self.fallback)
        if out is None:
            return None
        ids = frozenset(p.ident for p in out.conflicts)
        self.encounter = self.encounter | ids
        if isinstance(out, Resolution):
            self.flying = out.plan
            k = out.change.waypoint - 1
            self.change_start_m = min(self.change_start_m,
                                      out.plan.path.piece_start_s(out.plan.first_pieces[k]))
            return self._decide(Decision(now_s, "replan", out.plan, out, ids))
        return self._decide(Decision(now_s, "fallback", None, out, ids))

    def _passed(self, now_s: float, s_m: float, speed_mps: float,
                tracks: Sequence[Track]) -> bool:
        """Every track of the encounter is past its closest approach to the flown plan (the
        separation only grows from now on) and outside the volume."""
        mine = [t for t in tracks if t.ident in self.encounter]
        preds = predict(self.flying.path, s_m, speed_mps, mine, now_s, self.volume,
                        self.horizon_s)
        return all(not p.conflict and p.time_of_min_s <= 1.0 for p in preds)

    def _decide(self, d: Decision) -> Decision:
        self.decisions.append(d)
        return d
