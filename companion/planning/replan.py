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

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

from companion.errors import CompanionError, InputError
from companion.geometry.pieces import Arc, Line, Path
from companion.geometry.vec import Vec3
from companion.planning.avoidance import Environment, alternatives
from companion.planning.combined import Plan, plan, select
from companion.planning.conflicts import (
    DEFAULT_HORIZON_S,
    DEFAULT_VOLUME,
    Prediction,
    ProtectedVolume,
    predict,
    reach_bounds,
)
from companion.planning.traffic import Track
from companion.planning.transitions import Corner, Transition

#: a corner whose transition starts closer ahead than this is not changed (own ship may
#: already be turning into it by the time the rewrite lands), metres
MIN_LEAD_M = 50.0
#: a leg offset climbs or descends at most this gradient (rise over run)
MAX_GRADIENT = 0.2
#: a leg offset sidesteps at most this slope (sideways over run: 45°)
MAX_LATERAL_SLOPE = 1.0
#: a leg offset leaves the leg's line this far ahead of own ship (the turn into it begins
#: before, at least :data:`MIN_LEAD_M` ahead), metres
OFFSET_LEAD_M = 2.0 * MIN_LEAD_M
#: a leg offset after a turn leaves the next straight this far after the turn ends, metres
OFFSET_ROOM_M = 100.0
#: a resolution is checked over this many horizons (plus the time it adds): a detour that
#: only moves the meeting beyond the horizon resolves nothing
CHECK_HORIZONS = 1.5
#: a leg offset holds until own ship is this long past the predicted closest approach, s
OFFSET_HOLD_S = 10.0
#: see :attr:`Replanner.act_within_s`, :attr:`Replanner.sure_within_s` and
#: :attr:`Replanner.deep_within_s`
DEFAULT_ACT_WITHIN_S = 15.0
DEFAULT_SURE_WITHIN_S = 25.0
DEFAULT_DEEP_WITHIN_S = 35.0
#: a conflict predicted this far inside the volume (normalised separation below it) is sure
#: enough to act on early (:attr:`Replanner.sure_within_s`)
SURE_BELOW = 0.95
#: one predicted this deep inside is acted on earlier still (:attr:`Replanner.deep_within_s`):
#: several intruders at once need the room (seed 65: at 25 s nothing was left)
DEEP_BELOW = 0.6
#: a conflict with the protected volume widened by this many standard deviations of the
#: track's prediction (the fit's own uncertainty, :func:`~companion.planning.traffic.
#: _combined`), due within :data:`GRAZE_WITHIN_S`, is acted on: a graze the prediction
#: leaves just outside (a few metres of track error decide a graze). Was a fixed 2 % / 3 %
#: widening, which missed seed 3001 (0.995 flown, 1.03 predicted: a 2σ error of the track)
GRAZE_SIGMAS = 2.0
GRAZE_WITHIN_S = DEFAULT_ACT_WITHIN_S
#: the early rules (:attr:`Replanner.sure_within_s`, :attr:`Replanner.deep_within_s`) and
#: the graze rule act only on tracks fitted to at least this many reports: a young track's
#: prediction so far ahead moves by tens of metres as it settles, and the encounter is then
#: replanned again (seeds 3364, 3750)
SETTLED_REPORTS = 15
#: a resolution keeps at least this much more than the protected volume (normalised
#: separation ≥ 1 + margin), so that the next, noisier reports do not put it back in conflict
RESOLUTION_MARGIN = 0.15


#: the fallback's loiter radius (ArduPlane's WP_LOITER_RAD default), metres
LOITER_RADIUS_M = 60.0


def loiter_path(path: Path, s_m: float, length_m: float) -> Path:
    """Own ship loitering from arc length ``s_m`` of ``path``: clockwise (ArduPlane's default
    direction) at :data:`LOITER_RADIUS_M` about the point one radius to its right, for
    ``length_m``."""
    p = path.point_at(s_m)
    tx, ty, _ = path.tangent_at(s_m)
    n = math.hypot(tx, ty) or 1.0
    c = (p[0] + LOITER_RADIUS_M * ty / n, p[1] - LOITER_RADIUS_M * tx / n, p[2])
    start = (c[0] - LOITER_RADIUS_M * ty / n, c[1] + LOITER_RADIUS_M * tx / n, p[2])
    return Path([Arc(c, (0.0, 0.0, -1.0), LOITER_RADIUS_M, start, length_m / LOITER_RADIUS_M)])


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
class LegOffset:
    """The leg into waypoint ``waypoint`` leaves its line at ``start``, sidesteps by
    ``lateral_m`` (left of the leg's direction > 0) or climbs by ``dz_m`` (> 0) or descends,
    holds the offset to ``end`` and comes back to the leg at the waypoint."""

    waypoint: int
    start: Vec3
    end: Vec3
    lateral_m: float
    dz_m: float
    #: waypoints now passed at the offset, out of sensor range (used only when nothing else is)
    unseen: tuple[int, ...] = ()
    #: how many waypoints the change put in place of the leg's end (the plan's waypoint this
    #: many after ``waypoint`` is the original's next one)
    inserted: int = 3

    def describe(self) -> str:
        size = abs(self.lateral_m) + abs(self.dz_m)
        through = f", w{self.waypoint} passed {size:.0f} m off" if self.unseen else ""
        if self.lateral_m:
            side = "left" if self.lateral_m > 0 else "right"
            return f"leg to w{self.waypoint} {abs(self.lateral_m):.0f} m {side}{through}"
        return f"leg to w{self.waypoint} {self.dz_m:+.0f} m{through}"


@dataclass(frozen=True, slots=True)
class Resolution:
    """A conflict-free plan: the change, where on the path it begins, the flight time it
    adds, what it resolved."""

    plan: Plan
    change: CornerChange | LegOffset
    start_m: float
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


def _least(path: Path, s0_m: float, speed_mps: float, tracks: Sequence[Track],
           now_s: float, volume: ProtectedVolume, horizon_s: float) -> float:
    """The least normalised separation ``path`` (a plan's, or a loiter's circle) keeps from any
    of ``tracks`` (inf: none), the volume widened as the graze check widens it
    (:data:`GRAZE_SIGMAS`): a resolution the next report's graze check would flag again is none
    (seed 3589: accepted at 1.0 with half a σ, flagged a second later, replanned six times)."""
    return min((p.min_separation for p in predict(path, s0_m, speed_mps, tracks, now_s,
                                                  volume, horizon_s, GRAZE_SIGMAS)),
               default=math.inf)


#: the combined selection of one corner (a pure function of the corner): the corners after a
#: change are mostly those of the plan, and every candidate re-chains them
_select = functools.lru_cache(maxsize=4096)(select)


def _replanned(base: Plan, waypoints: Sequence[Vec3], vehicles: Sequence, keep: int,
               new: Transition | None, env: Environment | None) -> Plan | None:
    """A plan of ``waypoints`` whose first ``keep`` transitions are ``base``'s (the prefix is
    unchanged), then ``new`` if given, then the combined selection (None if that fails or a
    selected transition meets the static environment)."""
    count = [0]

    def selector(corner: Corner, sensor_range_m: float) -> Transition | None:
        i = count[0]
        count[0] += 1
        if i < keep:
            return base.transitions[i]
        if i == keep and new is not None:
            return new
        tr = _select(corner, sensor_range_m)
        if tr is not None and env and env.first_conflict(tr.pieces) is not None:
            return None
        return tr

    try:
        return plan(waypoints, vehicles, base.sensor_range_m, selector)
    except CompanionError:
        return None


def _corner_changes(base: Plan, s0_m: float, reach_m: float, nu: int,
                    env: Environment | None):
    """(change, start arc length, plan) for every alternative transition at the corners
    ahead of own ship within reach."""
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
            candidate = _replanned(base, base.waypoints, base.vehicles, k, tr, env)
            if candidate is not None:
                yield CornerChange(k + 1, old, tr), start_m, candidate


#: the sidesteps and climbs a leg offset tries, as multiples of the protected volume's radius
#: and half-height
LATERAL_SCALES = (1.4, 2.2, 3.2)
VERTICAL_SCALES = (1.6, 2.4)


def _straights(base: Plan, s0_m: float, speed_mps: float,
               conflicts: Sequence[Prediction]) -> list[tuple[int, float]]:
    """(line piece, where an offset may leave it) for the straights a leg offset is tried on:
    the first own ship reaches :data:`OFFSET_LEAD_M` ahead (after the turn it may be in), and
    the one it is on at the earliest predicted closest approach (past a corner ahead)."""
    out: list[tuple[int, float]] = []
    pieces = base.path.pieces
    lead_m = s0_m + OFFSET_LEAD_M
    t_min = min(p.time_of_min_s for p in conflicts)
    for s_m in (lead_m, s0_m + speed_mps * t_min):
        j, _ = base.path.locate(min(max(s_m, lead_m), base.path.length))
        while j < len(pieces) and not isinstance(pieces[j], Line):
            j += 1
        if j == len(pieces) or any(k == j for k, _ in out):
            continue
        start_m = base.path.piece_start_s(j)
        # on it already: from the lead on; else room for the turn into the offset after the
        # turn before it
        out.append((j, lead_m if start_m <= lead_m else start_m + OFFSET_ROOM_M))
    return out


def _offset_sizes(volume: ProtectedVolume, diagonal: bool) -> list[tuple[float, float]]:
    """The (sideways, vertical) sizes a leg offset tries, multiples of the protected volume's
    radius and half-height: sidesteps, climbs and descents; with ``diagonal`` both at once
    (tried when none of those resolves: several intruders)."""
    if diagonal:
        return [(volume.horizontal_m * a, volume.vertical_m * b)
                for a in LATERAL_SCALES for b in VERTICAL_SCALES]
    return [(volume.horizontal_m * k, 0.0) for k in LATERAL_SCALES] + [
        (0.0, volume.vertical_m * k) for k in VERTICAL_SCALES]


def _leg_offsets(base: Plan, s0_m: float, speed_mps: float,
                 conflicts: Sequence[Prediction], volume: ProtectedVolume,
                 env: Environment | None, diagonal: bool = False):
    """(change, start arc length, plan) for sidesteps and for climbs and descents (or, with
    ``diagonal``, both at once) on the straights of :func:`_straights`: from where the
    offset may leave the straight, out at :data:`MAX_LATERAL_SLOPE` or :data:`MAX_GRADIENT`
    to the offset, held until :data:`OFFSET_HOLD_S` past the earliest predicted closest
    approach (and at least that long once reached), then back to the leg's waypoint (three
    points inserted ahead of it; where the way back is too short, the waypoint is passed at
    the offset and the next leg flies back)."""
    t_min = min(p.time_of_min_s for p in conflicts)
    for j, s_p in _straights(base, s0_m, speed_mps, conflicts):
        piece = base.path.pieces[j]
        end_of_line = base.path.piece_start_s(j) + piece.length
        hold_m = s0_m + speed_mps * (t_min + OFFSET_HOLD_S)
        later = [k for k, f in enumerate(base.first_pieces) if f > j]
        m = later[0] + 1 if later else len(base.waypoints) - 1  # the waypoint it flies to
        p, w = base.path.point_at(s_p), base.waypoints[m]
        after = base.waypoints[m + 1] if m + 1 < len(base.waypoints) else None
        tx, ty, _ = piece.direction
        norm = math.hypot(tx, ty)
        if norm < 1e-9:
            continue
        left = (-ty / norm, tx / norm, 0.0)
        for size_lat, size_z in _offset_sizes(volume, diagonal):
            # the run the offset needs: the longer of the sidestep's and the climb's
            run = max(size_lat / MAX_LATERAL_SLOPE, size_z / MAX_GRADIENT)
            s_r = s_p + run
            # held to OFFSET_HOLD_S past the closest approach, and at least as long once
            # reached (an offset reached late may still clear), before the leg's end
            s_q = min(max(hold_m, s_r + speed_mps * OFFSET_HOLD_S), end_of_line - MIN_LEAD_M)
            if s_r >= s_q:
                continue
            r, q = base.path.point_at(s_r), base.path.point_at(s_q)
            run_out = math.hypot(w[0] - q[0], w[1] - q[1])
            signs = [(a, b) for a in (1.0, -1.0) for b in (1.0, -1.0)] if diagonal else \
                [(1.0, 1.0), (-1.0, -1.0)]
            for sign_lat, sign_z in signs:
                off = (left[0] * size_lat * sign_lat, left[1] * size_lat * sign_lat,
                       size_z * sign_z)
                r_off, q_off, w_off = (tuple(a + b for a, b in zip(pt, off))
                                       for pt in (r, q, w))
                if run <= max(run_out, 1e-9):
                    # back on the leg at the waypoint: it is still seen
                    inserted, kept, unseen = [p, r_off, q_off], [w], ()
                elif after is not None and run <= math.hypot(after[0] - w[0],
                                                             after[1] - w[1]):
                    # no room before the waypoint: pass it at the offset, back on the next leg
                    inserted, kept, unseen = [p, r_off, w_off], [], (m,)
                else:
                    continue
                legs = [Line(a, b) for a, b in zip(inserted, [*inserted[1:], *kept[:1]])]
                if env and env.first_conflict(legs) is not None:
                    continue
                waypoints = [*base.waypoints[:m], *inserted, *kept, *base.waypoints[m + 1:]]
                vehicles = list(base.vehicles)
                extra = len(waypoints) - len(base.waypoints)
                vehicles[m - 1:m - 1] = [base.vehicles[min(m - 1, len(base.vehicles) - 1)]] * extra
                candidate = _replanned(base, waypoints, vehicles, m - 1, None, env)
                if candidate is None:
                    continue
                # where the new path leaves the old: the turn into the offset begins before p
                start_m = candidate.path.piece_start_s(candidate.first_pieces[m - 1])
                if start_m >= s0_m + MIN_LEAD_M:
                    yield (LegOffset(m, p, inserted[-1], sign_lat * size_lat,
                                     sign_z * size_z, unseen), start_m, candidate)


def _corner_raises(base: Plan, s0_m: float, conflicts: Sequence[Prediction],
                   volume: ProtectedVolume, env: Environment | None):
    """(change, start arc length, plan) for climbs and descents through the next corner
    ahead: from :data:`OFFSET_LEAD_M` ahead of own ship straight to the corner's waypoint
    raised (lowered), then the leg after it back to its waypoint — the vertical offset for a
    conflict just past a corner, where a leg offset has no room before the corner nor time
    after it (an intruder overtaking below, seed 3737). The sizes: just enough to clear the
    conflicts' height differences by :data:`RESOLUTION_MARGIN` and more, and the leg
    offsets' climbs, each at most :data:`MAX_GRADIENT` of the run to the corner."""
    lead_m = s0_m + OFFSET_LEAD_M
    if lead_m >= base.path.length:
        return
    j, _ = base.path.locate(lead_m)
    if not isinstance(base.path.pieces[j], Line):
        return
    later = [k for k, f in enumerate(base.first_pieces) if f > j]
    if not later or later[0] + 2 >= len(base.waypoints):
        return
    m = later[0] + 1
    p, w, nxt = base.path.point_at(lead_m), base.waypoints[m], base.waypoints[m + 1]
    run = math.hypot(w[0] - p[0], w[1] - p[1])
    run_next = math.hypot(nxt[0] - w[0], nxt[1] - w[1])
    if run < 1.0 or run_next < 1.0:
        return
    sizes = sorted({round(min(dz, MAX_GRADIENT * run), 1) for dz in (
        *((1.0 + 2.0 * RESOLUTION_MARGIN) * volume.vertical_m - c.vertical_m
          for c in conflicts),
        *(volume.vertical_m * k for k in VERTICAL_SCALES)) if dz > 1.0})
    for size in sizes:
        for sign in (1.0, -1.0):
            w_off = (w[0], w[1], w[2] + sign * size)
            if abs(nxt[2] - w_off[2]) > max(MAX_GRADIENT, abs(nxt[2] - w[2]) / run_next) * (
                    run_next):
                continue
            if env and env.first_conflict([Line(p, w_off), Line(w_off, nxt)]) is not None:
                continue
            waypoints = [*base.waypoints[:m], p, w_off, *base.waypoints[m + 1:]]
            vehicles = list(base.vehicles)
            vehicles[m - 1:m - 1] = [base.vehicles[min(m - 1, len(base.vehicles) - 1)]]
            candidate = _replanned(base, waypoints, vehicles, m - 1, None, env)
            if candidate is None:
                continue
            start_m = candidate.path.piece_start_s(candidate.first_pieces[m - 1])
            if start_m >= s0_m + MIN_LEAD_M:
                unseen = (m,) if size > base.sensor_range_m else ()
                yield (LegOffset(m, p, w_off, 0.0, sign * size, unseen, inserted=2),
                       start_m, candidate)


def resolve(base: Plan, s0_m: float, speed_mps: float, tracks: Sequence[Track], now_s: float,
            *, volume: ProtectedVolume = DEFAULT_VOLUME, horizon_s: float = DEFAULT_HORIZON_S,
            env: Environment | None = None, nu: int = 10,
            fallback: FallbackAction = FallbackAction.LOITER,
            conflicts: Sequence[Prediction] | None = None) -> Resolution | Fallback | None:
    """None when ``base`` is conflict-free over the horizon; else the least-added-time
    single-corner :class:`Resolution`, or a :class:`Fallback` when no corner ahead has one.

    ``s0_m`` is own ship's arc length along ``base.path``, ``speed_mps`` its ground speed.
    """
    if nu < 1:
        raise InputError(f"nu must be ≥ 1, got {nu}", field="nu")
    if conflicts is None:
        conflicts = _conflicts(base, s0_m, speed_mps, tracks, now_s, volume, horizon_s)
    conflicts = tuple(conflicts)
    if not conflicts:
        return None
    ids = {p.ident for p in conflicts}
    threats = [t for t in tracks if t.ident in ids]
    others = [t for t in tracks if t.ident not in ids]
    reach_m = s0_m + speed_mps * horizon_s
    tried = 0
    checked = []  # (least separation reached, the candidate) of those not clear
    phases = (
        lambda: itertools.chain(_corner_changes(base, s0_m, reach_m, nu, env),
                                _leg_offsets(base, s0_m, speed_mps, conflicts, volume, env)),
        # a sidestep and a climb at once only when nothing simpler resolves
        lambda: _leg_offsets(base, s0_m, speed_mps, conflicts, volume, env, diagonal=True),
        # and a climb or descent through the next corner when nothing else does
        lambda: _corner_raises(base, s0_m, conflicts, volume, env))
    for phase in phases:
        ranked = []
        for change, start_m, candidate in phase():
            added_s = (candidate.path.length - base.path.length) / speed_mps
            # every waypoint kept within sensor range first, then the least added time (then
            # the order tried)
            ranked.append(((len(getattr(change, "unseen", ())), added_s, len(ranked)),
                           change, start_m, candidate))
        tried += len(ranked)
        if not ranked:
            continue
        # the other tracks that could come within the margin of any candidate (own ship
        # flies no farther than its speed allows): only those are checked
        longest_s = CHECK_HORIZONS * horizon_s + max(0.0, max(r[0][1] for r in ranked))
        near = [t for t, b in zip(others, reach_bounds(base.path, s0_m, speed_mps, others,
                                                       now_s, volume, longest_s,
                                                       GRAZE_SIGMAS))
                if b < 1.0 + RESOLUTION_MARGIN]
        # the best first: the first one clear is the resolution (few are checked)
        for (_, added_s, _), change, start_m, candidate in sorted(ranked, key=lambda r: r[0]):
            # the tracks it must resolve first (few), then every track
            check_s = CHECK_HORIZONS * horizon_s + max(0.0, added_s)
            least = _least(candidate.path, s0_m, speed_mps, threats, now_s, volume, check_s)
            if least >= 1.0 and near:
                least = min(least, _least(candidate.path, s0_m, speed_mps, near, now_s,
                                          volume, check_s))
            resolution = Resolution(candidate, change, start_m, added_s, conflicts)
            if least >= 1.0 + RESOLUTION_MARGIN:
                return resolution
            checked.append((least, resolution))
    # none keeps the margin (several intruders at once): the one that keeps every track
    # farthest, if it keeps them out of the volume at all
    if checked:
        least, best = max(checked, key=lambda c: c[0])
        if least >= 1.0:
            return best
    return Fallback(fallback, conflicts, tried)


@dataclass(frozen=True, slots=True)
class Decision:
    """What the replanner decided at ``time_s``: fly ``plan`` (``kind`` says why)."""

    time_s: float
    kind: str  #: "replan", "revert", "fallback", "resume" (the mission after a fallback)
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
        if self.kind == "resume":
            return "traffic clear; mission resumed"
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
    #: a predicted conflict is acted on once it is this close (seconds), one predicted well
    #: inside the volume (:data:`SURE_BELOW`) from ``sure_within_s``, one deep inside
    #: (:data:`DEEP_BELOW`) from ``deep_within_s``: later decisions see the intruder's
    #: position at closest approach with less uncertainty (fewer false alarms), and a graze
    #: needs only a small change late
    act_within_s: float = DEFAULT_ACT_WITHIN_S
    sure_within_s: float = DEFAULT_SURE_WITHIN_S
    deep_within_s: float = DEFAULT_DEEP_WITHIN_S
    env: Environment | None = None
    fallback: FallbackAction = FallbackAction.LOITER
    flying: Plan = field(init=False)
    encounter: frozenset[str] = field(init=False, default=frozenset())
    #: arc length where the changed corner's transition starts (a revert only before it)
    change_start_m: float = field(init=False, default=math.inf)
    fell_back: bool = field(init=False, default=False)
    #: where (arc length) and when the fallback's loiter began
    loiter_from_m: float = field(init=False, default=0.0)
    loiter_since_s: float = field(init=False, default=0.0)
    #: the encounter's loiter was left for the mission (it met a track): no second one
    left_loiter: bool = field(init=False, default=False)
    decisions: list[Decision] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self.flying = self.original

    def step(self, now_s: float, s_m: float, speed_mps: float,
             tracks: Sequence[Track]) -> Decision | None:
        live = {t.ident for t in tracks}
        if self.encounter:
            ahead = s_m < self.change_start_m  # the plans agree up to the changed corner
            if not (self.encounter & live) or self._passed(now_s, s_m, speed_mps, tracks):
                resume = self.fell_back
                self.encounter = frozenset()
                self.change_start_m = math.inf
                self.fell_back = self.left_loiter = False
                kind = "resume" if resume else None
                if self.flying is not self.original:
                    if ahead:
                        self.flying, kind = self.original, "revert"
                    else:  # the change is flown already: it is the plan from here on
                        self.original = self.flying
                if kind is None:
                    return None
                return self._decide(Decision(now_s, kind, self.flying, None, frozenset()))
            # same encounter: keep the replanned path unless it is no longer conflict-free; a
            # fallback already commanded is not repeated, but the loiter is watched
            if self.fell_back:
                return self._while_loitering(now_s, s_m, speed_mps, tracks)
        # the volume widened by the graze padding first: nothing in conflict there, nothing
        # anywhere (the common case); the conflicts proper are among those
        wide = [p for p in predict(self.flying.path, s_m, speed_mps, tracks, now_s,
                                   self.volume, self.horizon_s, GRAZE_SIGMAS) if p.conflict]
        if not wide:
            return None
        # a graze due in the last decision window: a conflict although the prediction leaves
        # it just outside (a few metres of track error decide a graze)
        # (not in an encounter already replanned: its resolution kept the graze padding, and
        # a graze on it is the next reports' noise, not a new conflict)
        # Only on settled tracks: a young track's 2σ is tens of metres (seed 6874: flagged on
        # its first report, 1.24 of the volume flown), and its conflicts proper are acted on.
        settled = {t.ident for t in tracks if t.reports >= SETTLED_REPORTS}
        grazes = [] if self.encounter else [p for p in wide
                                            if p.time_to_conflict_s <= GRAZE_WITHIN_S
                                            and p.ident in settled]
        near = {p.ident for p in wide}
        conflicts = _conflicts(self.flying, s_m, speed_mps,
                               [t for t in tracks if t.ident in near], now_s, self.volume,
                               self.horizon_s)
        if not self.due(conflicts, tracks) and not grazes:
            return None
        seen = {p.ident for p in conflicts}
        conflicts = (*conflicts, *(p for p in grazes if p.ident not in seen))
        out = resolve(self.flying, s_m, speed_mps, tracks, now_s, volume=self.volume,
                      horizon_s=self.horizon_s, env=self.env, fallback=self.fallback,
                      conflicts=conflicts)
        if out is None:
            return None
        urgent = [*self.due(conflicts, tracks), *grazes]
        until_s = min(self.horizon_s, OFFSET_HOLD_S + max(
            (p.time_of_min_s for p in urgent), default=self.horizon_s))
        if isinstance(out, Fallback) and (self.left_loiter or not self._loiter_helps(
                now_s, s_m, speed_mps, tracks, until_s)):
            return None  # the loiter would be no safer than flying on: fly on, look again
        ids = frozenset(p.ident for p in out.conflicts)
        self.encounter = self.encounter | ids
        if isinstance(out, Resolution):
            self.flying = out.plan
            self.change_start_m = min(self.change_start_m, out.start_m)
            return self._decide(Decision(now_s, "replan", out.plan, out, ids))
        self.fell_back = True
        self.loiter_from_m, self.loiter_since_s = s_m, now_s
        return self._decide(Decision(now_s, "fallback", None, out, ids))

    def _while_loitering(self, now_s: float, s_m: float, speed_mps: float,
                         tracks: Sequence[Track]) -> Decision | None:
        """The fallback's loiter is checked as a path is: a conflict on it due now (or a
        graze) and the mission from here resolved, or flying on keeping every track farther
        than the loiter does, leaves the loiter (seed 9029: a descending intruder met the
        loiter 46 s after it began, 0.59; leaving it 18 s in keeps 1.37). Once per encounter."""
        flown_m = speed_mps * (now_s - self.loiter_since_s)
        circle = loiter_path(self.flying.path, self.loiter_from_m,
                             flown_m + speed_mps * CHECK_HORIZONS * self.horizon_s)
        wide = [p for p in predict(circle, flown_m, speed_mps, tracks, now_s, self.volume,
                                   self.horizon_s, GRAZE_SIGMAS) if p.conflict]
        if not wide:
            return None
        settled = {t.ident for t in tracks if t.reports >= SETTLED_REPORTS}
        near = [t for t in tracks if t.ident in {p.ident for p in wide}]
        on_loiter = [p for p in predict(circle, flown_m, speed_mps, near, now_s, self.volume,
                                        self.horizon_s) if p.conflict]
        grazes = [p for p in wide if p.time_to_conflict_s <= GRAZE_WITHIN_S
                  and p.ident in settled]
        if not self.due(on_loiter, tracks) and not grazes:
            return None
        out = resolve(self.flying, s_m, speed_mps, tracks, now_s, volume=self.volume,
                      horizon_s=self.horizon_s, env=self.env, fallback=self.fallback)
        if isinstance(out, Fallback) and _least(
                self.flying.path, s_m, speed_mps, tracks, now_s, self.volume,
                self.horizon_s) <= _least(circle, flown_m, speed_mps, tracks, now_s,
                                          self.volume, self.horizon_s):
            return None  # the loiter is still the better of the two
        self.fell_back, self.left_loiter = False, True
        if isinstance(out, Resolution):
            self.flying = out.plan
            self.change_start_m = min(self.change_start_m, out.start_m)
            self.encounter = self.encounter | {p.ident for p in out.conflicts}
            return self._decide(Decision(now_s, "replan", out.plan, out, self.encounter))
        return self._decide(Decision(now_s, "resume", self.flying, None, frozenset()))

    def not_flown(self, held: Plan) -> None:
        """The last decision's plan could not be written to the vehicle, which still flies
        ``held``: fly it here too; after a replan, the encounter is decided afresh on the
        next step (another rewrite may be tried)."""
        last = self.decisions[-1] if self.decisions else None
        self.flying = held
        if last is not None and last.kind == "replan":
            self.encounter = frozenset()
            self.change_start_m = math.inf

    def _loiter_helps(self, now_s: float, s_m: float, speed_mps: float,
                      tracks: Sequence[Track], until_s: float) -> bool:
        """Would loitering from here keep every track farther than flying on does, over the
        next ``until_s`` (the conflicts acted on, and :data:`OFFSET_HOLD_S` past them)? Both at
        the graze check's padding (seed 7373: a graze at 2σ, 0.995, against the loiter at
        half a σ, 1.0, "helped" into a loss; flying on passed at 1.03). Not over the whole
        horizon: a deep conflict 40 s away, which a later decision can resolve, made a loiter
        into the graze due in 4 s look better (seed 8915: 0.24 flown, 0.41 flying on). And
        over the whole horizon the loiter keeps every track at least as far as flying on
        does (or outside the volume): it is held until the tracks are past, and an intruder
        that meets the loiter later is not acted on there (seed 9029: 0.35 flown, 0.53)."""
        def least(path: Path, s0_m: float, horizon_s: float) -> float:
            return _least(path, s0_m, speed_mps, tracks, now_s, self.volume, horizon_s)

        circle = loiter_path(self.flying.path, s_m, speed_mps * self.horizon_s)
        if least(circle, 0.0, until_s) <= least(self.flying.path, s_m, until_s):
            return False
        return least(circle, 0.0, self.horizon_s) >= min(
            1.0, least(self.flying.path, s_m, self.horizon_s))

    def due(self, predictions: Sequence[Prediction],
            tracks: Sequence[Track]) -> list[Prediction]:
        """The predicted conflicts close enough to act on now (``tracks``: those predicted;
        the early rules only for settled ones, :data:`SETTLED_REPORTS`)."""
        settled = {t.ident for t in tracks if t.reports >= SETTLED_REPORTS}
        return [p for p in predictions if p.time_to_conflict_s is not None and (
            p.time_to_conflict_s <= self.act_within_s
            or (p.ident in settled and (
                (p.time_to_conflict_s <= self.sure_within_s and p.min_separation < SURE_BELOW)
                or (p.time_to_conflict_s <= self.deep_within_s
                    and p.min_separation < DEEP_BELOW))))]

    def _passed(self, now_s: float, s_m: float, speed_mps: float,
                tracks: Sequence[Track]) -> bool:
        """Every track of the encounter is past its closest approach to the original plan
        (where own ship is still on it) and to the flown one, and outside the volume: the
        separation only grows from now on."""
        mine = [t for t in tracks if t.ident in self.encounter]
        plans = [self.flying] + ([self.original] if s_m < self.change_start_m else [])
        return all(not p.conflict and p.time_of_min_s <= 1.0
                   for pl in plans
                   for p in predict(pl.path, s_m, speed_mps, mine, now_s, self.volume,
                                    self.horizon_s))

    def _decide(self, d: Decision) -> Decision:
        self.decisions.append(d)
        return d
