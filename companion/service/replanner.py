"""The dynamic-obstacle replanner on a flying vehicle: ADS-B traffic and own position in,
decisions out (issue 13).

:func:`track_of` turns an ADS-B target (:class:`~companion.service.state.Traffic`, geodetic,
as ``ADSB_VEHICLE`` reports it) into a planning :class:`~companion.planning.traffic.Track` in
the mission's ENU frame at home (:mod:`companion.geometry.geodesy`): heading and horizontal
speed become a velocity, ``tslc`` dates the report, ``flags`` say what is valid. An unknown
velocity is kept as none with a wide uncertainty; a target without valid coordinates or
altitude is no track.

:class:`OnboardReplanner` holds the traffic picture and the
:class:`~companion.planning.replan.Replanner` for one planned mission: :meth:`~OnboardReplanner.
traffic` takes one target, :meth:`~OnboardReplanner.position` own ship's position (its arc
length on the plan being flown is the closest point near where it was) and each returns the
decision that changes what to fly, if any. Pure and synchronous: the clock is passed in, so
``companion serve`` (live) and ``companion replay --replanner`` (from a log's timestamps) make
the same decisions from the same messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.geometry.geodesy import LocalFrame
from companion.geometry.pieces import Path
from companion.geometry.vec import Vec3
from companion.planning.avoidance import Environment
from companion.planning.combined import Plan
from companion.planning.conflicts import DEFAULT_VOLUME, ProtectedVolume, predict
from companion.planning.replan import Decision, FallbackAction, Replanner
from companion.planning.traffic import (
    DEFAULT_POSITION_SIGMA_M,
    DEFAULT_STALE_AFTER_S,
    Track,
    TrafficPicture,
)
from companion.service.state import Traffic, VehicleState

ADSB_FLAGS_VALID_COORDS = 1
ADSB_FLAGS_VALID_ALTITUDE = 2
ADSB_FLAGS_VALID_HEADING = 4
ADSB_FLAGS_VALID_VELOCITY = 8
#: the velocity uncertainty of a target that reports no velocity, m/s
UNKNOWN_VELOCITY_SIGMA_MPS = 40.0
#: own ship is looked for on the plan this far behind and ahead of where it last was, metres
SEARCH_BACK_M = 300.0
SEARCH_AHEAD_M = 3000.0


def track_of(target: Traffic, frame: LocalFrame) -> Track | None:
    """``target`` in ``frame`` (None without valid coordinates and altitude)."""
    need = ADSB_FLAGS_VALID_COORDS | ADSB_FLAGS_VALID_ALTITUDE
    if target.flags & need != need:
        return None
    p = frame.to_local(target.lat_deg, target.lon_deg, target.alt_amsl_m)
    moving = ADSB_FLAGS_VALID_HEADING | ADSB_FLAGS_VALID_VELOCITY
    if target.flags & moving == moving:
        h = math.radians(target.heading_deg)
        v: Vec3 = (target.speed_mps * math.sin(h), target.speed_mps * math.cos(h),
                   target.climb_mps)
        sv = 1.0
    else:
        v, sv = (0.0, 0.0, 0.0), UNKNOWN_VELOCITY_SIGMA_MPS
    return Track(f"{target.icao:06X}", target.heard_s - target.tslc_s, p, v,
                 position_sigma_m=DEFAULT_POSITION_SIGMA_M, velocity_sigma_mps=sv)


def arc_length_near(path: Path, p: Vec3, s_m: float) -> float:
    """The arc length of the point of ``path`` closest to ``p`` among those from
    :data:`SEARCH_BACK_M` behind ``s_m`` to :data:`SEARCH_AHEAD_M` ahead of it (a path that
    crosses itself has other close points)."""
    lo, hi = s_m - SEARCH_BACK_M, s_m + SEARCH_AHEAD_M
    best = (math.inf, s_m)
    for i, piece in enumerate(path.pieces):
        start = path.piece_start_s(i)
        if start > hi or start + piece.length < lo:
            continue
        c = piece.closest(p)
        if c.distance < best[0]:
            best = (c.distance, start + c.s)
    return best[1]


@dataclass(frozen=True, slots=True)
class ReplannerConfig:
    volume: ProtectedVolume = DEFAULT_VOLUME
    horizon_s: float = 60.0
    stale_after_s: float = DEFAULT_STALE_AFTER_S
    fallback: FallbackAction = FallbackAction.LOITER
    own_icao: int | None = None


class OnboardReplanner:
    """One planned mission's replanner fed with live (or logged) messages; see the module
    docstring. ``speed_mps`` is own ship's ground speed until positions give a better one."""

    def __init__(self, plan: Plan, frame: LocalFrame, speed_mps: float,
                 config: ReplannerConfig = ReplannerConfig(),
                 env: Environment | None = None) -> None:
        self.frame = frame
        self.config = config
        own = frozenset() if config.own_icao is None else frozenset({f"{config.own_icao:06X}"})
        self.picture = TrafficPicture(stale_after_s=config.stale_after_s, own_idents=own)
        self.replanner = Replanner(plan, volume=config.volume, horizon_s=config.horizon_s,
                                   env=env, fallback=config.fallback)
        self.speed_mps = speed_mps
        self.s_m = 0.0
        self.now_s = -math.inf
        self._last: tuple[float, Vec3] | None = None

    def traffic(self, target: Traffic) -> Decision | None:
        """Take one ADS-B target (heard at ``target.heard_s``); the decision it causes."""
        trk = track_of(target, self.frame)
        if trk is None or not self.picture.update(trk):
            return None
        now_s = max(self.now_s, target.heard_s)
        rp = self.replanner
        if trk.ident not in rp.encounter and not rp.fell_back:
            # a track outside the encounter can only bring a new conflict: predicted alone
            # first, the whole picture only when it is due (the encounter's own tracks, and
            # silence, are looked at on every report of theirs and every own position)
            one = self.picture.track(trk.ident)
            pred = predict(rp.flying.path, self.s_m, self.speed_mps, [one], now_s, rp.volume,
                           rp.horizon_s)
            if not rp.due(pred, [one]):
                return None
        return self._step(now_s)

    def position(self, lat_deg: float, lon_deg: float, alt_m: float,
                 now_s: float) -> Decision | None:
        """Own ship at a geodetic position at ``now_s``; the decision, if any (a track that
        fell silent or an encounter that is over shows here)."""
        p = self.frame.to_local(lat_deg, lon_deg, alt_m)
        if self._last is not None and now_s > self._last[0]:
            dt = now_s - self._last[0]
            moved = math.dist(p, self._last[1]) / dt
            if moved > 1.0:
                self.speed_mps = moved
        self._last = (now_s, p)
        self.s_m = self._arc_length(p)
        return self._step(now_s)

    def observe(self, before: VehicleState, after: VehicleState,
                now_s: float) -> list[Decision]:
        """The decisions the news between two states brings: a new own position, each
        target heard anew (the one path of ``serve`` and ``replay --replanner``)."""
        out = []
        if after.lat_deg is not None and after.alt_amsl_m is not None and (
                after.time_boot_ms != before.time_boot_ms or after.lat_deg != before.lat_deg
                or after.lon_deg != before.lon_deg):
            out.append(self.position(after.lat_deg, after.lon_deg, after.alt_amsl_m, now_s))
        for icao, target in after.traffic.items():
            if before.traffic.get(icao) is not target:
                out.append(self.traffic(target))
        return [d for d in out if d is not None]

    def _arc_length(self, p: Vec3) -> float:
        return arc_length_near(self.replanner.flying.path, p, self.s_m)

    def _step(self, now_s: float) -> Decision | None:
        self.now_s = now_s
        return self.replanner.step(now_s, self.s_m, self.speed_mps,
                                   self.picture.current(now_s))
