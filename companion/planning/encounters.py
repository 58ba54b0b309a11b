"""Random traffic encounters flown with and without the replanner (issue 13's campaign).

An :class:`Encounter` puts one or more intruders on constant-velocity tracks that pass own
ship's *planned* position at a chosen time with a chosen miss distance: head-on, crossing,
overtaking, climbing/descending, or several at once. :func:`fly` steps own ship along the plan
at 1 Hz (ADS-B's report rate), feeding noisy reports to a
:class:`~companion.planning.replan.Replanner` (or to none: the baseline), and measures the true
separation (no uncertainty padding) against the protected volume. Own ship flies the planned
path exactly: the campaign measures the replanner's decisions, not the autopilot's tracking
(tens of metres against a 150 m volume).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np

from companion.planning.avoidance import Environment
from companion.planning.combined import Plan
from companion.planning.conflicts import DEFAULT_VOLUME, ProtectedVolume, TimedPath
from companion.planning.fences import GroundFloor
from companion.planning.replan import Replanner, loiter_path
from companion.planning.traffic import Track, TrafficPicture

#: the Tracking mission (the paper's Table 4 waypoints, x and y doubled, z + 100 m), 22 m/s
TRACKING_WAYPOINTS = ((0.0, 0.0, 100.0), (400.0, 400.0, 200.0), (1000.0, -1000.0, 250.0),
                      (1600.0, 1000.0, 250.0), (600.0, 940.0, 300.0), (800.0, 860.0, 315.0))
KINDS = ("head-on", "crossing", "overtaking", "climbing", "descending", "several")
#: ADS-B report noise, one sigma: horizontal position and velocity (NACp 9 / NACv 3 class),
#: altitude (25 ft steps and baro error) and climb rate
REPORT_SIGMA_M = 10.0
REPORT_SIGMA_MPS = 0.5
REPORT_SIGMA_Z_M = 5.0
REPORT_SIGMA_CLIMB_MPS = 0.25


@dataclass(frozen=True, slots=True)
class Intruder:
    ident: str
    start_m: tuple[float, float, float]  #: position at t = 0
    velocity_mps: tuple[float, float, float]

    def at(self, t_s: np.ndarray) -> np.ndarray:
        return np.asarray(self.start_m) + np.outer(t_s, self.velocity_mps)


@dataclass(frozen=True, slots=True)
class Encounter:
    kind: str
    s0_m: float  #: own ship's arc length on the plan at t = 0
    speed_mps: float
    intruders: tuple[Intruder, ...]
    duration_s: float
    seed: int


@dataclass(frozen=True, slots=True)
class Outcome:
    """One encounter flown: the least true separation (below 1: a loss of separation), how
    many replans and fallbacks, and the flight time the replans added."""

    kind: str
    min_separation: float
    replans: int
    fallbacks: int
    added_time_s: float

    @property
    def loss(self) -> bool:
        return self.min_separation < 1.0


def _intruder(rng: random.Random, kind: str, base: Plan, enc_s0: float, speed: float,
              ident: str, later_s: float = 0.0) -> Intruder:
    t_meet = rng.uniform(40.0, 55.0) + later_s
    s_meet = enc_s0 + speed * t_meet
    p = np.asarray(base.path.point_at(s_meet))
    tx, ty, _ = base.path.tangent_at(s_meet)
    heading = math.atan2(ty, tx)
    vz = 0.0
    if kind == "head-on":
        course, v = heading + math.pi + rng.uniform(-0.3, 0.3), rng.uniform(20.0, 45.0)
    elif kind == "crossing":
        course = heading + rng.choice((-1, 1)) * rng.uniform(math.pi / 3, 2 * math.pi / 3)
        v = rng.uniform(15.0, 45.0)
    elif kind == "overtaking":
        course, v = heading + rng.uniform(-0.2, 0.2), speed + rng.uniform(8.0, 25.0)
    else:  # climbing / descending
        course, v = heading + rng.uniform(-math.pi, math.pi), rng.uniform(15.0, 35.0)
        vz = rng.uniform(2.0, 5.0) * (1.0 if kind == "climbing" else -1.0)
    vel = np.array([v * math.cos(course), v * math.sin(course), vz])
    # miss distance: perpendicular to the intruder's course, horizontal; a vertical offset
    miss = rng.uniform(0.0, 450.0) * rng.choice((-1, 1))
    side = np.array([-math.sin(course), math.cos(course), 0.0])
    dz = rng.uniform(-90.0, 90.0)
    meet = p + miss * side + np.array([0.0, 0.0, dz])
    start = meet - vel * t_meet
    return Intruder(ident, tuple(float(c) for c in start), tuple(float(c) for c in vel))


#: an encounter starts at least this long before any intruder can enter the volume: ADS-B
#: hears traffic kilometres away, so a campaign of pop-ups would measure nothing of ours
MIN_WARNING_S = 45.0


def _first_entry_s(base: Plan, s0_m: float, speed_mps: float, intr: Intruder,
                   vol: ProtectedVolume, until_s: float) -> float:
    t = np.arange(0.0, until_s, 0.05)
    d = TimedPath(base.path, s0_m, speed_mps).positions(t) - intr.at(t)
    inside = np.nonzero((np.hypot(d[:, 0], d[:, 1]) < vol.horizontal_m)
                        & (np.abs(d[:, 2]) < vol.vertical_m))[0]
    return float(t[inside[0]]) if inside.size else math.inf


def random_encounter(base: Plan, seed: int, speed_mps: float,
                     volume: ProtectedVolume = DEFAULT_VOLUME) -> Encounter:
    """The encounter of ``seed`` (its kind cycles through :data:`KINDS`): intruders that pass
    own ship's planned position 40–55 s after the start with a horizontal miss distance of
    0–450 m and a height difference of ±90 m, started earlier where needed so that none can
    enter the protected volume in the first :data:`MIN_WARNING_S` seconds (where starting
    earlier is not enough — near the path's beginning, or own ship's earlier path crossing an
    intruder's earlier line — the meeting is timed later instead)."""
    rng = random.Random(seed)
    kind = KINDS[seed % len(KINDS)]
    s0 = rng.uniform(0.0, max(1.0, base.path.length - 2200.0))
    n = rng.randint(2, 3) if kind == "several" else 1
    kinds = [rng.choice(KINDS[:-1]) for _ in range(n)] if kind == "several" else [kind]
    drawn = rng.getstate()
    later = 0.0
    for _ in range(8):
        rng.setstate(drawn)  # the same draws each time, only timed later
        intruders = tuple(_intruder(rng, k, base, s0, speed_mps, f"{seed:04X}{i:02X}", later)
                          for i, k in enumerate(kinds))
        entry = min(_first_entry_s(base, s0, speed_mps, i, volume, 60.0 + later)
                    for i in intruders)
        # own ship starts earlier on its path, the intruders earlier on their lines; not
        # before the path's beginning
        lead = min(max(0.0, MIN_WARNING_S - entry), s0 / speed_mps)
        start_m = s0 - lead * speed_mps
        if lead > 0.0:
            intruders = tuple(Intruder(i.ident,
                                       tuple(float(c) for c in i.at(np.array([-lead]))[0]),
                                       i.velocity_mps) for i in intruders)
        duration = 90.0 + lead + later
        # where that is not enough (near the beginning, or own ship's earlier path crosses an
        # intruder's earlier line), the meeting is timed later
        entry = min(_first_entry_s(base, start_m, speed_mps, i, volume, duration)
                    for i in intruders)
        if entry >= MIN_WARNING_S - 0.05:
            break
        later += MIN_WARNING_S - entry
    return Encounter(kind, start_m, speed_mps, intruders, duration, seed)


def _report(rng: random.Random, intr: Intruder, t: float) -> Track:
    p = intr.at(np.array([t]))[0]
    v = intr.velocity_mps
    noisy = (float(p[0] + rng.gauss(0.0, REPORT_SIGMA_M)),
             float(p[1] + rng.gauss(0.0, REPORT_SIGMA_M)),
             float(p[2] + rng.gauss(0.0, REPORT_SIGMA_Z_M)))
    vel = (v[0] + rng.gauss(0.0, REPORT_SIGMA_MPS), v[1] + rng.gauss(0.0, REPORT_SIGMA_MPS),
           v[2] + rng.gauss(0.0, REPORT_SIGMA_CLIMB_MPS))
    # each report carries its own sigmas; the tracker combines them, the prediction pads
    # conflicts.PAD_SIGMAS of the result
    return Track(intr.ident, t, noisy, vel, position_sigma_m=REPORT_SIGMA_M,
                 velocity_sigma_mps=REPORT_SIGMA_MPS, vertical_sigma_m=REPORT_SIGMA_Z_M,
                 climb_sigma_mps=REPORT_SIGMA_CLIMB_MPS)


@dataclass(frozen=True, slots=True)
class Loiter:
    """Own ship flying the fallback's loiter (:func:`~companion.planning.replan.loiter_path`)
    from ``t0_s``."""

    path: TimedPath
    t0_s: float

    @classmethod
    def entered(cls, plan: Plan, s_m: float, t_s: float, speed_mps: float) -> Loiter:
        return cls(TimedPath(loiter_path(plan.path, s_m, speed_mps * 3600.0), 0.0, speed_mps),
                   t_s)

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        return self.path.positions(t_s - self.t0_s)


def _true_separation(own: np.ndarray, t: np.ndarray, intr: Intruder,
                     vol: ProtectedVolume) -> float:
    """The least true normalised separation of own ship at ``own`` (positions at times ``t``)
    from ``intr`` (fine steps: the campaign's measurement, not a decision)."""
    d = own - intr.at(t)
    g = np.maximum(np.hypot(d[:, 0], d[:, 1]) / vol.horizontal_m,
                   np.abs(d[:, 2]) / vol.vertical_m)
    return float(g.min()) if g.size else math.inf


def fly(base: Plan, enc: Encounter, replanner: bool,
        volume: ProtectedVolume = DEFAULT_VOLUME) -> Outcome:
    """Fly ``enc`` from t = 0 for its duration, with or without the replanner. A fallback is
    flown as a loiter (:class:`Loiter`) until the replanner resumes the mission, from the
    point where own ship left it."""
    rng = random.Random(enc.seed * 7919 + 1)
    floor = Environment(fences=[GroundFloor(min(0.0, *(w[2] for w in base.waypoints)))])
    rp = Replanner(base, volume=volume, env=floor) if replanner else None
    picture = TrafficPicture()
    flying, s, t = base, enc.s0_m, 0.0
    loiter: Loiter | None = None
    worst = math.inf
    while t < enc.duration_s and s < base.path.length:
        for intr in enc.intruders:
            picture.update(_report(rng, intr, t))
        if rp is not None:
            d = rp.step(t, s, enc.speed_mps, picture.current(t))
            if d is not None and d.kind == "fallback":
                loiter = Loiter.entered(flying, s, t, enc.speed_mps)
            elif d is not None:
                flying, loiter = d.plan, None
        steps = np.arange(t, t + 1.0, 0.02)
        own = (loiter.positions(steps) if loiter is not None
               else TimedPath(flying.path, s, enc.speed_mps).positions(steps - t))
        for intr in enc.intruders:
            worst = min(worst, _true_separation(own, steps, intr, volume))
        if loiter is None:
            s += enc.speed_mps
        t += 1.0
    replans = sum(d.kind == "replan" for d in rp.decisions) if rp else 0
    fallbacks = sum(d.kind == "fallback" for d in rp.decisions) if rp else 0
    added = (flying.path.length - base.path.length) / enc.speed_mps
    return Outcome(enc.kind, worst, replans, fallbacks, added)
