"""Moving obstacles (end of Sec. 5.2): traffic tracks with constant-velocity prediction.

A :class:`Track` is one intruder as last reported, in the planning frame (ENU metres, seconds
on the caller's clock): where it was, how fast it moved, and how uncertain that is. Its
predicted position is a straight line; its uncertainty grows with age (position error plus
velocity error times the time since the report). :class:`TrafficPicture` keeps the latest
track per intruder, drops tracks that fell silent, and ignores own ship's echo. Pure: time is
passed in, nothing here reads a clock or a link.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from companion.errors import InputError
from companion.geometry.vec import Vec3

#: ADS-B horizontal position uncertainty when the report carries no accuracy, metres
DEFAULT_POSITION_SIGMA_M = 30.0
#: velocity uncertainty, metres per second (grows the position uncertainty with age)
DEFAULT_VELOCITY_SIGMA_MPS = 1.0
#: a track silent for longer than this is dropped, seconds
DEFAULT_STALE_AFTER_S = 5.0


def _finite_vec(v: Vec3, name: str) -> None:
    if len(v) != 3 or not all(math.isfinite(c) for c in v):
        raise InputError(f"{name} must be three finite numbers, got {v!r}", field=name)


@dataclass(frozen=True, slots=True)
class Track:
    """One intruder: ``position_m`` at ``time_s`` moving at ``velocity_mps`` (ENU).

    ``position_sigma_m`` is the position uncertainty at ``time_s``; ``velocity_sigma_mps`` the
    velocity uncertainty that widens it as the prediction ages. ``vertical_sigma_m`` and
    ``climb_sigma_mps`` are the same for the altitude.
    """

    ident: str
    time_s: float
    position_m: Vec3
    velocity_mps: Vec3
    position_sigma_m: float = DEFAULT_POSITION_SIGMA_M
    velocity_sigma_mps: float = DEFAULT_VELOCITY_SIGMA_MPS
    vertical_sigma_m: float = 10.0
    climb_sigma_mps: float = 0.5
    #: how many reports the track was fitted to (1: a single report)
    reports: int = 1

    def __post_init__(self) -> None:
        _finite_vec(self.position_m, "position_m")
        _finite_vec(self.velocity_mps, "velocity_mps")
        for name in ("time_s", "position_sigma_m", "velocity_sigma_mps", "vertical_sigma_m",
                     "climb_sigma_mps"):
            v = getattr(self, name)
            if not math.isfinite(v) or (name != "time_s" and v < 0.0):
                raise InputError(f"track {self.ident}: {name} must be finite and ≥ 0, got {v}",
                                 field=name)

    def position_at(self, t_s: float) -> Vec3:
        dt = t_s - self.time_s
        p, v = self.position_m, self.velocity_mps
        return (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)

    def sigma_at(self, t_s: float) -> float:
        """Horizontal position uncertainty of the prediction for time ``t_s``, metres."""
        return self.position_sigma_m + self.velocity_sigma_mps * max(0.0, t_s - self.time_s)

    def vertical_sigma_at(self, t_s: float) -> float:
        """Altitude uncertainty of the prediction for time ``t_s``, metres."""
        return self.vertical_sigma_m + self.climb_sigma_mps * max(0.0, t_s - self.time_s)


#: reports of the last this many seconds are combined into a track, seconds (a manoeuvre
#: starts the track afresh, :data:`MANOEUVRE_SIGMAS`)
DEFAULT_SMOOTHING_S = 60.0
#: a report this many standard deviations off the track's prediction (position or velocity,
#: horizontal or vertical) is a manoeuvre: the reports before it no longer describe the
#: intruder's straight line and are dropped. Five, not four: a two-dimensional test at 4σ
#: fires on 3·10⁻⁴ of straight-flying reports, a few per cent of 90-report encounters (a
#: track reset to one report just before a decision: seed 3750); at 5σ on 4·10⁻⁶
MANOEUVRE_SIGMAS = 5.0
#: floors under the standard deviations of that test (reports that claim no error at all)
_MIN_SIGMA_M = 0.5
_MIN_SIGMA_MPS = 0.05
#: the reports' claimed errors count as this many degrees of freedom against their residuals
#: when the track's uncertainty is scaled by how well the reports fit (:func:`_fit`)
PRIOR_DOF = 10.0


def _fit(reports: list[Track], axes: tuple[int, ...], sigma_p: list[float],
         sigma_v: list[float],
         ) -> tuple[list[float], list[float], float, float, float, int]:
    """Weighted least squares of a straight line at constant velocity through the reports'
    positions (errors ``sigma_p``) and velocities (``sigma_v``), per axis of ``axes``, at the
    latest report's time: (positions, velocities, their standard deviations from the fit's
    covariance, each axis alike, and χ² of the residuals with its degrees of freedom)."""
    t_last = reports[-1].time_s
    wp = [1.0 / max(s, _MIN_SIGMA_M) ** 2 for s in sigma_p]
    wv = [1.0 / max(s, _MIN_SIGMA_MPS) ** 2 for s in sigma_v]
    taus = [r.time_s - t_last for r in reports]
    s0 = sum(wp)
    s1 = sum(w * u for w, u in zip(wp, taus))
    s2 = sum(w * u * u for w, u in zip(wp, taus)) + sum(wv)
    det = s0 * s2 - s1 * s1
    pos, vel, chi2 = [], [], 0.0
    for ax in axes:
        z0 = sum(w * r.position_m[ax] for w, r in zip(wp, reports))
        z1 = (sum(w * u * r.position_m[ax] for w, u, r in zip(wp, taus, reports))
              + sum(w * r.velocity_mps[ax] for w, r in zip(wv, reports)))
        a = (s2 * z0 - s1 * z1) / det
        b = (s0 * z1 - s1 * z0) / det
        chi2 += (sum(w * (r.position_m[ax] - a - b * u) ** 2
                     for w, u, r in zip(wp, taus, reports))
                 + sum(w * (r.velocity_mps[ax] - b) ** 2 for w, r in zip(wv, reports)))
        pos.append(a)
        vel.append(b)
    dof = len(axes) * (2 * len(reports) - 2)
    return pos, vel, math.sqrt(s2 / det), math.sqrt(s0 / det), chi2, dof


def _combined(reports: list[Track]) -> Track:
    """One track from the reports of one intruder, assumed at constant velocity: a weighted
    least-squares fit of position and velocity to the reported positions and velocities
    (:func:`_fit`), horizontally and vertically, at the latest report. Its uncertainties are
    the fit's own (the position's at the latest report, the velocity's, which widens it with
    age: a bound on the fit's covariance carried forward), scaled up by the residuals where
    the reports scatter more than they claim (χ² over its degrees of freedom, the claims
    counting as :data:`PRIOR_DOF` of them)."""
    last = reports[-1]
    n = len(reports)
    if n == 1:
        return last
    (x, y), (vx, vy), sp, sv, chi_h, dof_h = _fit(
        reports, (0, 1), [r.position_sigma_m for r in reports],
        [r.velocity_sigma_mps for r in reports])
    (z,), (vz,), sz, szv, chi_z, dof_z = _fit(
        reports, (2,), [r.vertical_sigma_m for r in reports],
        [r.climb_sigma_mps for r in reports])
    k_h = math.sqrt(max(1.0, (PRIOR_DOF + chi_h) / (PRIOR_DOF + dof_h)))
    k_z = math.sqrt(max(1.0, (PRIOR_DOF + chi_z) / (PRIOR_DOF + dof_z)))
    return Track(last.ident, last.time_s, (x, y, z), (vx, vy, vz),
                 position_sigma_m=sp * k_h, velocity_sigma_mps=sv * k_h,
                 vertical_sigma_m=sz * k_z, climb_sigma_mps=szv * k_z, reports=n)


def manoeuvred(track: Track, report: Track) -> bool:
    """Is ``report`` more than :data:`MANOEUVRE_SIGMAS` standard deviations (its own error and
    the track's prediction error together) off ``track``'s straight line?"""
    t = report.time_s
    p, q = track.position_at(t), report.position_m
    v, w = track.velocity_mps, report.velocity_mps
    tests = (
        (math.hypot(p[0] - q[0], p[1] - q[1]), track.sigma_at(t), report.position_sigma_m,
         _MIN_SIGMA_M),
        (abs(p[2] - q[2]), track.vertical_sigma_at(t), report.vertical_sigma_m, _MIN_SIGMA_M),
        (math.hypot(v[0] - w[0], v[1] - w[1]), track.velocity_sigma_mps,
         report.velocity_sigma_mps, _MIN_SIGMA_MPS),
        (abs(v[2] - w[2]), track.climb_sigma_mps, report.climb_sigma_mps, _MIN_SIGMA_MPS),
    )
    return any(d > MANOEUVRE_SIGMAS * max(math.hypot(a, b), floor) for d, a, b, floor in tests)


@dataclass(slots=True)
class TrafficPicture:
    """The live tracks, one per intruder.

    ``own_idents`` are own ship's ICAO address / system id (its own ADS-B out echoed back):
    reports under them are ignored. A track with no report for ``stale_after_s`` is dropped.
    Reports older than the latest one held (out of order) are ignored. The reports of the last
    ``smoothing_s`` seconds are combined into the track (:func:`_combined`); 0 keeps only the
    latest report. A report that does not fit the track (:func:`manoeuvred`) starts it afresh.
    """

    stale_after_s: float = DEFAULT_STALE_AFTER_S
    own_idents: frozenset[str] = frozenset()
    smoothing_s: float = DEFAULT_SMOOTHING_S
    _reports: dict[str, list[Track]] = field(default_factory=dict)
    _tracks: dict[str, Track] = field(default_factory=dict)  #: combined, per ident

    def __post_init__(self) -> None:
        if not (math.isfinite(self.stale_after_s) and self.stale_after_s > 0.0):
            raise InputError(f"stale_after_s must be > 0, got {self.stale_after_s}",
                             field="stale_after_s")
        if not (math.isfinite(self.smoothing_s) and self.smoothing_s >= 0.0):
            raise InputError(f"smoothing_s must be ≥ 0, got {self.smoothing_s}",
                             field="smoothing_s")

    def update(self, report: Track) -> bool:
        """Take a report; True when it changed the picture."""
        if report.ident in self.own_idents:
            return False
        held = self._reports.setdefault(report.ident, [])
        if held and held[-1].time_s >= report.time_s:
            return False
        if held and manoeuvred(self._tracks[report.ident], report):
            held.clear()
        held.append(report)
        while held[0].time_s < report.time_s - self.smoothing_s:
            held.pop(0)
        self._tracks[report.ident] = _combined(held)
        return True

    def track(self, ident: str) -> Track | None:
        """The live track of ``ident`` as last combined (None if there is none)."""
        return self._tracks.get(ident)

    def current(self, now_s: float) -> tuple[Track, ...]:
        """The live tracks at ``now_s`` (stale ones are dropped first), by ident."""
        for ident in [i for i, r in self._reports.items()
                      if now_s - r[-1].time_s > self.stale_after_s]:
            del self._reports[ident]
            del self._tracks[ident]
        return tuple(self._tracks[i] for i in sorted(self._tracks))

    def extend(self, reports: Iterable[Track]) -> None:
        for r in reports:
            self.update(r)
