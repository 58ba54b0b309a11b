"""The model-predictive encoder (issue 14 items 2 and 4): for each corner, fly candidate
encodings of its transition in the ArduPlane models and keep the one predicted to fly closest
to the plan.

Each candidate is flown over a local window only, never the whole mission: from the state the
previous window's chosen flight handed over, or else steady on the leg before the transition
(flown from ``RUNUP_M`` further back along it, wings level at cruise, tracking the leg from
its start with the leg's altitude slope, so that it arrives as the mission flies there, a
climbing leg climbing), ``ENTRY_M`` before it leaves the leg (or where the previous transition
joined it if that is nearer), to ``EXIT_M`` along the leg after it; the first window of a
mission's first run is entered as the models fly there from the launch (:class:`Approach`:
after a kept sharp waypoint the aircraft is still converging on the leg). The models fly at
the settings' physics rate (50 Hz, the forecast's, where the arcs are at the look-ahead;
``STEEP`` for steep arcs). Candidates:

- densified points, *pre-compensated*: fly them, measure the flight's sideways and height
  error at each point's place on the plan (the height error ``LEAD_UP_M`` further on: the
  climb lags the demand), move the points against it (``GAIN`` of it) and fly again,
  ``ITERATIONS`` times, each round from the best so far (a round that scores worse halves
  the gain); the best iteration (the first is the points on the plan) is the candidate. What
  is uploaded is chosen so that the modelled flight matches the plan;
- each level arc that starts from a straight flown as a NAV_LOITER_TURNS
  (:mod:`companion.planning.encoding`) — alone, and for a γ both arcs together; flown only
  where the points score worse than ``LOITER_TRY_M``.

The score of a candidate is its cross-track RMS against the window's planned pieces plus the
excess of its closest-approach error over ``CORNER_SLACK_M``, weighted ``CORNER_WEIGHT``; on a
tie the earlier candidate wins. Loops are points on the plan, not flown.

A window's choice is a pure function of the window (its planned pieces and where it starts),
its candidates, the parameters, the settings, the airframe and the state it is entered with;
the last :data:`MEMO_WINDOWS` choices are kept by exactly those, so the same mission planned
again (a ground station uploading it once more, the daemon's periodic check after a restore)
or the corners an edit left as they were, entered as before, are not flown again. What is
chosen is the same either way.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from companion.autopilot.flight_model import AircraftState, Airframe
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import AutoFlight, LoiterTurns, MissionItem, NavWaypoint
from companion.geometry.pieces import Arc, Line, Path, Piece
from companion.geometry.tracking import closest_approach_m, crosstrack_m
from companion.geometry.vec import Vec3, axpy, dist, dot, sub
from companion.planning.atmosphere import eas2tas
from companion.planning.combined import Plan
from companion.planning.densify import densify
from companion.planning.encoding import (
    Encoding,
    Loiter,
    LoiterSpan,
    Stretch,
    Waypoint,
    encode,
    loiterable,
    with_extra,
)
from companion.planning.transitions import Kind

#: the window flown per candidate: this far along the leg before the transition, and after it
ENTRY_M, EXIT_M = 100.0, 300.0
#: a window entered with no state handed over is flown from this far before it along the leg
#: (where the leg allows), so that it is entered as steady on the leg as the mission flies it
RUNUP_M = 300.0
#: pre-compensation: iterations flown after the first, and the share of the error moved
ITERATIONS, GAIN = 4, 0.7
#: a round that scores no better is taken back and the gain multiplied by this
BACKOFF = 0.5
#: the height error at a point is corrected this far back along the path (m): TECS's climb
#: lags its height demand by seconds, so a point's altitude shapes the height flown after it
LEAD_UP_M = 50.0
#: pre-compensation reaches this far along the leg after the transition, through extra points
#: this many point spacings apart (the swing out of a turn outlasts the arc)
EXIT_COMP_M, EXTRA_SPACINGS = 200.0, 2.0
#: pre-compensated points are kept only if they score at most this fraction of the points on
#: the plan (a window is a local view; a small gain there is not worth moving the points)
PRECOMP_KEEP = 0.75
#: the iterations stop once a score is this good (m)
GOOD_ENOUGH_M = 1.0
#: corners whose leg in is shorter than this (m) are flown in one window with the corner before
GROUP_LEG_M = 100.0
#: loiters are flown only where the points score worse than this (m): they have not beaten
#: pre-compensated points in the acceptance missions, and each costs a flight
LOITER_TRY_M = 3.0
#: corner errors up to ``EncodingSettings.corner_slack_m`` are free; beyond it each metre
#: costs CORNER_WEIGHT metres of RMS
CORNER_WEIGHT = 2.0
#: the physics rate of the choice's flights where the settings do not say (the prediction's)
PHYSICS_HZ = 50.0
#: window choices remembered (by everything they depend on: see the module docstring)
MEMO_WINDOWS = 1024
#: a run starts at a mission item if that item is this close to the run's first point (m)
APPROACH_MATCH_M = 0.5


@dataclass(frozen=True, slots=True)
class EncodingSettings:
    """What the encoder must know to write items as ``sync`` does: param2 of the densified
    points, their chord tolerance and spacing, the roll-in lead before a loiter (m) and home's
    altitude (AMSL, for EAS2TAS); and how its candidates are flown and scored: the physics
    rate of the models (Hz, a multiple of 10) and the corner error that is free (m).

    Small slack: the real autopilot adds its own metres to the modelled corner error (on the
    real SITL at the defaults the last γ of the Tracking mission flew 4.5 m off its plan with
    2.0 m free, forecast 1.9). Where the arcs are steep (:data:`STEEP`) the airframe is a
    rougher model of the real plane, and a harder fit to it flew worse."""

    acceptance_m: float
    chord_m: float
    max_chord_m: float | None
    lead_m: float
    home_amsl_m: float
    physics_hz: float = PHYSICS_HZ
    corner_slack_m: float = 0.5


#: how the candidates are flown and scored where the arcs are steep (their level-turn bank
#: above ``flight_model.STEEP_BANK_DEG``: the short periods), with
#: ``flight_model.ENCODER_AIRFRAME_STEEP`` (physics rate Hz, corner slack m): as before
#: 2026-12-24, whose uploads flew the real SITL at NAVL1_PERIOD 7 at RMS 1.41–1.56 m, every
#: corner within 1.25 m; at 50 Hz with 0.5 m free the same airframe's uploads flew 1.30 m but
#: three corners 0.9–1.6 m off (the real plane turns harder than the model there)
STEEP = (10.0, 1.0)


@dataclass(frozen=True, slots=True)
class CornerChoice:
    """What was kept at one corner: the arcs flown as loiters, the pre-compensated stretch (if
    any), and each candidate's score ("points", "loiter N" ...; the points' best iteration)."""

    spans: tuple[LoiterSpan, ...]
    stretch: Stretch | None
    scores: tuple[tuple[str, float], ...]
    chosen: str


def _candidates(plan: Plan, i: int) -> list[tuple[LoiterSpan, ...]]:
    tr = plan.transitions[i]
    out: list[tuple[LoiterSpan, ...]] = [()]
    if tr.kind in (Kind.LOOP, Kind.STRAIGHT):
        return out
    k0 = plan.first_pieces[i]
    spans = []
    for j, piece in enumerate(tr.pieces):
        before = plan.path.pieces[k0 + j - 1] if k0 + j > 0 else None
        if isinstance(piece, Arc) and loiterable(piece) and isinstance(before, Line):
            spans.append(LoiterSpan(piece, plan.path.piece_start_s(k0 + j)))
    out.extend((sp,) for sp in spans)
    if len(spans) > 1:
        out.append(tuple(spans))
    return out


@dataclass(frozen=True, slots=True)
class _Window:
    """Corners i..j's window: its planned pieces (from ``s0_m`` along the run's path), the
    transitions' stretch (``s_x0_m`` to ``s_xf_m``), each waypoint with its planned closest
    approach, and where the next corner's window starts if this window's flight reaches it."""

    pieces: tuple[Piece, ...]
    s0_m: float
    s_x0_m: float
    s_xf_m: float
    corners: tuple[tuple[Vec3, float], ...]
    handoff: Handoff | None
    extra_s: tuple[float, ...]  #: extra points on the leg after (arc length), pre-compensated
    #: how far back along the leg before ``pieces`` a flight with no entry state starts, to be
    #: steady on the leg (climbing with it) where the window starts
    runup_m: float = 0.0
    #: where that leg starts (the NAV point before the window: its altitude slope is the
    #: leg's), or None: the window's own start
    leg_start: Vec3 | None = None

    @property
    def comp_end_s_m(self) -> float:
        """Where the pre-compensated stretch ends."""
        return self.extra_s[-1] if self.extra_s else self.s_xf_m


def _group_end(plan: Plan, i: int) -> int:
    """The last corner flown in one window with corner i: the corners after it whose leg in
    is shorter than ``GROUP_LEG_M`` (their turns run into each other)."""
    j = i
    pieces = plan.path.pieces
    while j + 1 < len(plan.transitions):
        k = plan.first_pieces[j] + len(plan.transitions[j].pieces)
        gap = pieces[k].length if k < plan.first_pieces[j + 1] else 0.0
        if gap >= GROUP_LEG_M or plan.transitions[j + 1].kind is Kind.STRAIGHT:
            break
        j += 1
    return j


def _window(plan: Plan, i: int, j: int, spacing_m: float) -> _Window:
    transitions = plan.transitions[i:j + 1]
    tr = plan.transitions[j]
    k0 = plan.first_pieces[i]
    k1 = plan.first_pieces[j] + len(tr.pieces)
    pieces = plan.path.pieces
    s_x0 = plan.path.piece_start_s(k0)
    before = pieces[k0 - 1] if k0 > 0 and isinstance(pieces[k0 - 1], Line) else None
    out: list[Piece] = []
    s0 = s_x0
    runup = 0.0
    leg_start = None
    if before is not None:
        leg_start = before.start
        back = min(ENTRY_M, before.length)
        start = axpy(-back, before.end_tangent, before.end)
        out.append(Line(start, before.end))
        s0 = s_x0 - back
        runup = min(RUNUP_M, before.length - back)
    out.extend(pieces[k0:k1])
    after = pieces[k1] if k1 < len(pieces) and isinstance(pieces[k1], Line) else None
    handoff = None
    extra: list[float] = []
    s_xf = plan.path.piece_start_s(k1) if k1 < len(pieces) else plan.path.length
    if after is not None:
        exit_m = min(EXIT_M, after.length)
        k = 1
        while k * spacing_m <= min(EXIT_COMP_M, exit_m - spacing_m):
            extra.append(s_xf + k * spacing_m)
            k += 1
        out.append(Line(after.start, axpy(exit_m, after.start_tangent, after.start)))
        next_start_m = after.length - min(ENTRY_M, after.length)
        if j + 1 < len(plan.transitions) and next_start_m <= exit_m:
            handoff = Handoff(axpy(next_start_m, after.start_tangent, after.start),
                              after.start_tangent)
    return _Window(tuple(out), s0, s_x0, s_xf,
                   tuple((t.corner.w2, t.closest_m) for t in transitions), handoff, tuple(extra),
                   runup, leg_start)


def _items(pieces: Sequence[Piece], s0: float, spans: Sequence[LoiterSpan],
           enc: EncodingSettings, offsets: Sequence[Sequence[float]] | None = None,
           extra_s: Sequence[float] = ()) -> tuple[list[MissionItem], list[Waypoint]]:
    """The window's items, and its densified points on the plan (arc lengths from the run's
    path), with extra points at ``extra_s``; ``offsets`` moves each densified point sideways
    and up (m, + left, + up)."""
    d = densify(pieces, enc.chord_m, max_chord_m=enc.max_chord_m)
    path = Path(pieces)
    points = with_extra([(p.point, s0 + p.s_m) for p in d.points], extra_s,
                        lambda sm: path.point_at(sm - s0))
    entries = encode(points, spans, enc.lead_m,
                     lambda c: eas2tas(enc.home_amsl_m + c[2]), lambda sp: None)
    plain = [e for e in entries if isinstance(e, Waypoint) and e.acceptance_m is None]
    moved = dict(zip((id(e) for e in plain), offsets)) if offsets is not None else {}
    items: list[MissionItem] = []
    for e in entries:
        if isinstance(e, Loiter):
            p1, _, p3, p4 = e.params
            items.append(LoiterTurns.from_params(e.center, p1, p3, p4))
            continue
        point = e.point
        left, up = moved.get(id(e), (0.0, 0.0))
        if left:
            point = axpy(left, _left(path, e.s_m - s0), point)
        if up:
            point = (point[0], point[1], point[2] + up)
        accept = enc.acceptance_m if e.acceptance_m is None else e.acceptance_m
        items.append(NavWaypoint(point, int(accept)))
    return items, plain


def _left(path: Path, s_m: float) -> Vec3:
    """The horizontal left normal of ``path`` at ``s_m``."""
    t = path.tangent_at(s_m)
    h = math.hypot(t[0], t[1]) or 1.0
    return (-t[1] / h, t[0] / h, 0.0)


@dataclass(frozen=True, slots=True)
class Handoff:
    """Where the next corner's window starts (a point and the leg's direction there): the
    state a flight has when it crosses it is that window's entry."""

    at: Vec3
    direction: Vec3


@dataclass(frozen=True, slots=True)
class WindowFlight:
    track: list[Vec3]  #: positions, 10 Hz
    handoff: AircraftState | None  #: the state at the handoff point, if it was crossed


def fly_window(pieces: Sequence[Piece], items: Sequence[MissionItem], params: ArduPlaneParams,
               airframe: Airframe | None, entry: AircraftState | None = None,
               handoff: Handoff | None = None, runup_m: float = 0.0,
               leg_start: Vec3 | None = None, physics_hz: float = PHYSICS_HZ
               ) -> WindowFlight:
    """Fly ``items`` from ``entry`` (default: steady on the line at the start of ``pieces``,
    at cruise: flown from ``runup_m`` back along it, wings level, the track kept from the
    start of ``pieces``), tracking the line from the start of ``pieces`` (for that steady
    entry: from ``leg_start``, on its line behind it, if given: the leg's altitude slope) as
    AUTO tracks a leg from the waypoint before; the track, and the state where it crossed
    ``handoff``."""
    start, tangent = pieces[0].start, pieces[0].start_tangent
    origin = start if entry is not None else axpy(-runup_m, tangent, start)
    state = entry or AircraftState(0.0, origin[0], origin[1], origin[2],
                                   math.atan2(tangent[0], tangent[1]),
                                   params.airspeed_cruise_mps)
    length = sum(p.length for p in pieces) + dist(origin, start)
    behind = leg_start if entry is None and leg_start is not None else origin
    flight = AutoFlight([NavWaypoint(behind), *items], state, params, airframe,
                        physics_hz=physics_hz)
    flight.set_current(1)  # the leg from the window's start, cross-tracked
    every = round(physics_hz / 10.0)
    started = origin is start
    track = [state.position] if started else []
    crossed = None
    limit = int((3.0 * length / params.airspeed_cruise_mps + 30.0) * physics_hz)
    # the handoff's plane, unpacked: this runs at every physics step (dot(sub(pos, at), d))
    (ax, ay, az), (dx, dy, dz) = (handoff.at, handoff.direction) if handoff is not None \
        else ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    pending = handoff is not None
    for k in range(1, limit):
        if flight.completed:
            break
        flight.step()
        st = flight.state
        pos = (st.east_m, st.north_m, st.up_m)
        if not started:
            started = dot(sub(pos, start), tangent) >= 0.0
            if started:
                track.append(pos)
            continue
        if pending and (pos[0] - ax) * dx + (pos[1] - ay) * dy + (pos[2] - az) * dz >= 0.0:
            crossed, pending = st, False
        if k % every == 0:
            track.append(pos)
    track.append(flight.state.position)
    return WindowFlight(track, crossed)


def _score(track: Sequence[Vec3], pieces: Sequence[Piece],
           corners: Sequence[tuple[Vec3, float]], slack_m: float) -> float:
    if dist(track[-1], pieces[-1].end) > 3.0 * ENTRY_M:
        return math.inf  # it never came back to the leg
    xt = crosstrack_m(track, pieces)
    rms = float(math.sqrt(float((xt * xt).mean())))
    err = max(abs(closest_approach_m(track, w2) - planned_m) for w2, planned_m in corners)
    return rms + CORNER_WEIGHT * max(0.0, err - slack_m)


def _errors(track: Sequence[Vec3], plain: Sequence[Waypoint], path: Path, s0: float
            ) -> np.ndarray:
    """The flight's error at each densified point's place on the plan (rows: m, + left, and
    m, + up): the track sample nearest to it horizontally, projected on the plan's left
    normal there, and its height above the point."""
    t = np.asarray(track)
    out = np.empty((len(plain), 2))
    for j, e in enumerate(plain):
        p = np.asarray(e.point)
        k = int(np.argmin(((t[:, :2] - p[:2]) ** 2).sum(axis=1)))
        n = _left(path, e.s_m - s0)
        out[j, 0] = (t[k, 0] - p[0]) * n[0] + (t[k, 1] - p[1]) * n[1]
        out[j, 1] = t[k, 2] - p[2]
    s = np.array([e.s_m for e in plain])
    if LEAD_UP_M and len(plain) > 1:
        out[:, 1] = np.interp(s + LEAD_UP_M, s, out[:, 1])
    return out


@dataclass(frozen=True, slots=True)
class _Candidate:
    name: str
    score: float
    spans: tuple[LoiterSpan, ...] = ()
    stretch: Stretch | None = None
    handoff: AircraftState | None = None


def _fly(w: _Window, items: Sequence[MissionItem], params: ArduPlaneParams,
         enc: EncodingSettings, airframe: Airframe | None, entry: AircraftState | None
         ) -> tuple[float, WindowFlight]:
    flight = fly_window(w.pieces, items, params, airframe, entry, w.handoff, w.runup_m,
                        w.leg_start, enc.physics_hz)
    return _score(flight.track, w.pieces, w.corners, enc.corner_slack_m), flight


def _precompensated(w: _Window, params: ArduPlaneParams, enc: EncodingSettings,
                    airframe: Airframe | None, entry: AircraftState | None
                    ) -> list[_Candidate]:
    """The points on the plan, and the best of ``ITERATIONS`` rounds of moving them against
    the flown error (only the points of the transition) if it scores at most
    ``PRECOMP_KEEP`` of the points on the plan. Each round steps from the best offsets so
    far by ``gain`` of that flight's error; a round that scores no better halves the gain."""
    path = Path(w.pieces)
    items, plain = _items(w.pieces, w.s0_m, (), enc)
    score, flight = _fly(w, items, params, enc, airframe, entry)
    out = [_Candidate("points", score, handoff=flight.handoff)]
    if not math.isfinite(score):
        return out
    _, plain = _items(w.pieces, w.s0_m, (), enc, None, w.extra_s)
    inside = np.array([[w.s_x0_m - 1e-6 <= e.s_m <= w.comp_end_s_m + 1e-6] * 2
                       for e in plain], dtype=float)
    base = np.zeros((len(plain), 2))
    error = _errors(flight.track, plain, path, w.s0_m) * inside
    best: _Candidate | None = None
    gain = GAIN
    for _ in range(ITERATIONS):
        offsets = base - gain * error
        items, plain = _items(w.pieces, w.s0_m, (), enc, offsets.tolist(), w.extra_s)
        score, flight = _fly(w, items, params, enc, airframe, entry)
        if best is None or score < best.score - 1e-9:
            stretch = tuple((e.s_m, float(o[0]), float(o[1])) for e, o in zip(plain, offsets)
                            if w.s_x0_m - 1e-6 <= e.s_m <= w.comp_end_s_m + 1e-6)
            best = _Candidate("points, pre-compensated", score, (), stretch, flight.handoff)
            base, error = offsets, _errors(flight.track, plain, path, w.s0_m) * inside
            if best.score <= GOOD_ENOUGH_M:
                break
        else:
            gain *= BACKOFF
    if best is not None and best.score <= PRECOMP_KEEP * out[0].score:
        out.append(best)
    return out


def choose_group(plan: Plan, i: int, j: int, params: ArduPlaneParams, enc: EncodingSettings,
                 airframe: Airframe | None = None, entry: AircraftState | None = None
                 ) -> tuple[CornerChoice, AircraftState | None]:
    """Fly the candidates of corners i..j (one corner, or corners whose turns run into each
    other: :func:`_group_end`) over their window, from ``entry`` (the state the previous
    window's chosen flight handed over; None: steady on the leg); the best, and the state
    its flight hands to the next window. Loiters are tried for a single corner only."""
    tr = plan.transitions[i]
    if i == j and tr.kind is Kind.STRAIGHT:  # nothing to choose: not flown
        return CornerChoice((), None, (), "points"), None
    w = _window(plan, i, j, EXTRA_SPACINGS * (enc.max_chord_m or enc.acceptance_m or 40.0))
    loiters = tuple(_candidates(plan, i)[1:]) if i == j else ()
    return _choose_window(w, loiters, params, enc, airframe, entry)


@functools.lru_cache(maxsize=MEMO_WINDOWS)
def _choose_window(w: _Window, loiters: tuple[tuple[LoiterSpan, ...], ...],
                   params: ArduPlaneParams, enc: EncodingSettings, airframe: Airframe | None,
                   entry: AircraftState | None) -> tuple[CornerChoice, AircraftState | None]:
    """:func:`choose_group` for window ``w`` with the loiter candidates ``loiters`` (flown only
    where the points score worse than ``LOITER_TRY_M``); remembered (module docstring)."""
    candidates = _precompensated(w, params, enc, airframe, entry)
    worst = min(c.score for c in candidates)
    tries = loiters if worst > LOITER_TRY_M else ()
    for spans in tries:
        items, _ = _items(w.pieces, w.s0_m, spans, enc)
        score, flight = _fly(w, items, params, enc, airframe, entry)
        candidates.append(_Candidate(f"loiter {len(spans)}", score, spans,
                                     handoff=flight.handoff))
    best = candidates[0]
    for c in candidates[1:]:
        if c.score < best.score - 1e-9:
            best = c
    return CornerChoice(best.spans, best.stretch, tuple((c.name, c.score) for c in candidates),
                        best.name), best.handoff


@dataclass(frozen=True, slots=True)
class Approach:
    """How the aircraft comes to a run: the mission's items as the models fly them
    (:func:`~companion.autopilot.predict.flight_items`, index = seq) from ``start`` (the
    launch). Only for the first run of a mission: everything before it is flown as stored."""

    items: tuple[MissionItem, ...]
    start: AircraftState

    def entry(self, run_start: Vec3, handoff: Handoff, params: ArduPlaneParams,
              airframe: Airframe | None, physics_hz: float = PHYSICS_HZ
              ) -> AircraftState | None:
        """The state in which the flight, once it has reached the item at ``run_start``, crosses
        ``handoff`` (the first window's start); None when no item is there (a run that starts
        where a takeoff's climb ends) or the flight never crosses it."""
        seq = next((k for k, it in enumerate(self.items) if k > 0
                    and isinstance(it, (NavWaypoint, LoiterTurns))
                    and dist(it.position, run_start) <= APPROACH_MATCH_M), None)
        if seq is None:
            return None
        flight = AutoFlight(self.items, self.start, params, airframe, physics_hz=physics_hz,
                            first=1)
        nav = [it.position for it in self.items[1:seq + 1]
               if isinstance(it, (NavWaypoint, LoiterTurns))]
        length = sum(dist(a, b) for a, b in zip(nav, nav[1:]))
        limit = int((3.0 * (length + dist(self.start.position, run_start) + ENTRY_M)
                     / params.airspeed_cruise_mps + 60.0) * physics_hz)
        for _ in range(limit):
            if flight.completed:
                return None
            flight.step()
            if (flight.reached and flight.reached[-1].seq >= seq
                    and dot(sub(flight.state.position, handoff.at), handoff.direction) >= 0.0):
                return flight.state
        return None


def choose(plan: Plan, params: ArduPlaneParams, enc: EncodingSettings,
           airframe: Airframe | None = None, approach: Approach | None = None
           ) -> tuple[Encoding, list[CornerChoice]]:
    """Every corner's choice, in order (each window entered as the previous window's chosen
    flight left it, where that flight reached it); the run's encoding. The corners of a group
    (:func:`_group_end`) share one choice, reported at the first and named at the others.
    ``approach``: the first window is entered as the aircraft comes to the run (after a kept
    sharp turn before it, not steady on the leg), where the run starts at a mission item."""
    choices: list[CornerChoice] = []
    entry = None
    i = 0
    while i < len(plan.transitions):
        j = _group_end(plan, i)
        if i == 0 and approach is not None and plan.transitions[0].kind is not Kind.STRAIGHT:
            first = _window(plan, 0, j, 1.0).pieces[0]
            entry = approach.entry(plan.waypoints[0], Handoff(first.start, first.start_tangent),
                                   params, airframe, enc.physics_hz)
        choice, entry = choose_group(plan, i, j, params, enc, airframe, entry)
        choices.append(choice)
        choices.extend(CornerChoice((), None, (), f"with corner {i + 1}")
                       for _ in range(i + 1, j + 1))
        i = j + 1
    return Encoding(tuple(sp for c in choices for sp in c.spans), enc.lead_m,
                    tuple(c.stretch for c in choices if c.stretch is not None)), choices
