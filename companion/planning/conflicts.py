"""Conflict prediction along the timed planned path (moving obstacles, end of Sec. 5.2).

Own ship flies the planned :class:`~companion.geometry.pieces.Path` from arc length ``s0_m`` at
a constant ground speed; each intruder flies its :class:`~companion.planning.traffic.Track`'s
straight line. Both are known exactly at every time, on arcs as on lines, so the separation is
a function of time, not a set of samples. With the protected volume (a cylinder of radius
``horizontal_m`` and half-height ``vertical_m`` about own ship), the *normalised separation*

    g(t) = max((h(t) − k·σh(t)) / horizontal_m, (|Δz(t)| − k·σz(t)) / vertical_m)

(h the horizontal distance, Δz the height difference, σ the intruder's uncertainties, growing
linearly with the prediction's age, k = :data:`PAD_SIGMAS`) is below 1 exactly when the
intruder may be inside the volume. g is Lipschitz in t with a constant ``L`` known from the
speeds, so a branch and bound over time intervals (an interval whose midpoint value minus
``L·width/2`` is not below the bound sought is discarded, the others are halved) finds, for
every track at once (numpy), the first time g < 1 and the minimum of g to a stated tolerance —
with a proof that nothing in between was missed, unlike a sampling step.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from companion.errors import InputError
from companion.geometry.pieces import Arc, Line, Path
from companion.planning.traffic import Track

#: protected volume for small-UAS traffic: horizontal radius and vertical half-height, metres
DEFAULT_HORIZONTAL_M = 150.0
DEFAULT_VERTICAL_M = 50.0
DEFAULT_HORIZON_S = 60.0
#: the protected volume is widened by this many standard deviations of the prediction (k
#: above): half of one, chosen on the campaign's seeds 0–299 against one (FAs 6.2 → 4.8 %,
#: losses unchanged; the campaign reports seeds 0–999)
PAD_SIGMAS = 0.5
#: the time tolerance of the first-conflict time and of the time of closest approach, seconds
TIME_TOLERANCE_S = 0.01
#: each interval still searched is split into this many (eight: four rounds from one second
#: to the tolerance instead of seven halvings; a round's cost is mostly numpy's per-call
#: overhead, not the intervals)
SPLIT = 8
#: the minimum separation is refined to the tolerance where it may be below this (elsewhere the
#: first round's value stands: a separation really reached, and the true minimum is above this)
REFINE_BELOW = 2.0


@dataclass(frozen=True, slots=True)
class ProtectedVolume:
    horizontal_m: float = DEFAULT_HORIZONTAL_M
    vertical_m: float = DEFAULT_VERTICAL_M

    def __post_init__(self) -> None:
        for name in ("horizontal_m", "vertical_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"{name} must be > 0, got {v}", field=name)


DEFAULT_VOLUME = ProtectedVolume()


@dataclass(frozen=True, slots=True)
class Prediction:
    """One track against own ship over the horizon (times in seconds from ``now``).

    ``min_separation`` is the minimum of g (below 1: a conflict), reached at
    ``time_of_min_s`` with ``horizontal_m`` / ``vertical_m`` the plain distances there;
    ``time_to_conflict_s`` is the first time g < 1 to within :data:`TIME_TOLERANCE_S` (None
    when there is none; a graze within the tolerance of the volume counts as a conflict).
    """

    ident: str
    min_separation: float
    time_of_min_s: float
    horizontal_m: float
    vertical_m: float
    time_to_conflict_s: float | None

    @property
    def conflict(self) -> bool:
        return self.time_to_conflict_s is not None


#: the piece arrays of the last few paths predicted on (a path is predicted on many times:
#: every report, every candidate's check), keyed by identity; the path is held so that its
#: id is not reused while cached
_PATH_ARRAYS: OrderedDict[int, tuple[Path, tuple]] = OrderedDict()
_PATH_CACHE_SIZE = 64


def _path_arrays(path: Path) -> tuple:
    hit = _PATH_ARRAYS.get(id(path))
    if hit is not None and hit[0] is path:
        _PATH_ARRAYS.move_to_end(id(path))
        return hit[1]
    n = len(path)
    starts = np.array([path.piece_start_s(i) for i in range(n)])
    kind = np.zeros(n, dtype=bool)  # True: arc
    a = np.zeros((n, 3))  # line start | arc center
    b = np.zeros((n, 3))  # line direction | arc e0 (times radius)
    c = np.zeros((n, 3))  # arc t0 (times radius)
    r = np.ones(n)
    lengths = np.array([p.length for p in path.pieces])
    for i, p in enumerate(path.pieces):
        if isinstance(p, Line):
            a[i], b[i] = p.start, p.direction
        elif isinstance(p, Arc):
            kind[i] = True
            a[i] = p.center
            b[i] = np.multiply(p.e0, p.radius)
            c[i] = np.multiply(p.t0, p.radius)
            r[i] = p.radius
    # the steepest tangent: a line's own, an arc's at most √(1 − n_z²)
    slope = max(abs(p.direction[2]) if isinstance(p, Line)
                else math.sqrt(max(0.0, 1.0 - p.normal[2] ** 2)) for p in path.pieces)
    arrays = (starts, kind, a, b, c, r, lengths, slope, bool(kind.any()))
    _PATH_ARRAYS[id(path)] = (path, arrays)
    if len(_PATH_ARRAYS) > _PATH_CACHE_SIZE:
        _PATH_ARRAYS.popitem(last=False)
    return arrays


class TimedPath:
    """Own ship on ``path`` from arc length ``s0_m`` at ``speed_mps``: positions at times
    (seconds from now) for many times at once. After the path's end own ship is held there."""

    __slots__ = ("speed_mps", "s0_m", "_starts", "_kind", "_a", "_b", "_c", "_r", "_len",
                 "_arcs", "duration_s", "max_climb_mps")

    def __init__(self, path: Path, s0_m: float, speed_mps: float) -> None:
        if not (math.isfinite(speed_mps) and speed_mps > 0.0):
            raise InputError(f"own ground speed must be > 0, got {speed_mps}", field="speed_mps")
        if not math.isfinite(s0_m):
            raise InputError(f"arc length must be finite, got {s0_m}", field="s0_m")
        self.speed_mps = speed_mps
        self.s0_m = min(max(s0_m, 0.0), path.length)
        (self._starts, self._kind, self._a, self._b, self._c, self._r, self._len, slope,
         self._arcs) = _path_arrays(path)
        self.duration_s = (path.length - self.s0_m) / speed_mps
        self.max_climb_mps = speed_mps * slope

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        """Own positions (…, 3) at times ``t_s`` (…) seconds from now."""
        s = self.s0_m + np.minimum(np.maximum(t_s, 0.0), self.duration_s) * self.speed_mps
        i = np.maximum(np.searchsorted(self._starts, s, side="right") - 1, 0)
        ds = np.minimum(np.maximum(s - self._starts[i], 0.0), self._len[i])[..., None]
        a, b = self._a[i], self._b[i]
        line = a + ds * b
        if not self._arcs:
            return line
        phi = ds / self._r[i][..., None]
        arc = a + np.cos(phi) * b + np.sin(phi) * self._c[i]
        return np.where(self._kind[i][..., None], arc, line)


#: the columns of the packed track array: position (3), velocity (3), report time relative to
#: now, horizontal position and velocity sigma, vertical position and climb sigma
_P, _V, _T0, _SP, _SV, _SZ, _SZV = slice(0, 3), slice(3, 6), 6, 7, 8, 9, 10


def _pack(tracks: Sequence[Track], now_s: float) -> np.ndarray:
    return np.array([(*t.position_m, *t.velocity_mps, t.time_s - now_s, t.position_sigma_m,
                      t.velocity_sigma_mps, t.vertical_sigma_m, t.climb_sigma_mps)
                     for t in tracks], dtype=float)


def _separation(own: TimedPath, t: np.ndarray, trk: np.ndarray,
                vol: ProtectedVolume, pad: float = PAD_SIGMAS,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """g, horizontal and vertical distance for packed track rows ``trk`` (n, 11) × times
    ``t`` (n, m)."""
    p = own.positions(t)
    t0 = trk[:, _T0, None]
    d = p - (trk[:, None, _P] + trk[:, None, _V] * (t - t0)[..., None])
    h = np.hypot(d[..., 0], d[..., 1])
    dz = np.abs(d[..., 2])
    age = np.maximum(0.0, t - t0)
    sigma_h = pad * (trk[:, _SP, None] + trk[:, _SV, None] * age)
    sigma_z = pad * (trk[:, _SZ, None] + trk[:, _SZV, None] * age)
    g = np.maximum((h - sigma_h) / vol.horizontal_m, (dz - sigma_z) / vol.vertical_m)
    return g, h, dz


def _closest_over(d0: np.ndarray, v: np.ndarray, c: np.ndarray, t_end: float) -> np.ndarray:
    """min over t in [0, t_end] of |d0 + v·t| − c·t, per row (d0, v: (n, k); c ≥ 0: (n,)):
    convex in t, so the least of the ends and the stationary point."""
    def f(t: np.ndarray) -> np.ndarray:
        u = d0 + v * t[:, None]
        return np.sqrt(np.einsum("ij,ij->i", u, u)) - c * t

    speed = np.sqrt(np.einsum("ij,ij->i", v, v))
    moving = np.where(speed > 0.0, speed, 1.0)
    along = np.einsum("ij,ij->i", d0, v) / moving
    across = np.sqrt(np.maximum(0.0, np.einsum("ij,ij->i", d0, d0) - along ** 2))
    ratio = np.minimum(c / moving, 1.0 - 1e-12)
    t_star = (ratio * across / np.sqrt(1.0 - ratio ** 2) - along) / moving
    t_star = np.where(speed > c, np.minimum(np.maximum(t_star, 0.0), t_end), t_end)
    zero = np.zeros(len(c))
    return np.minimum(np.minimum(f(zero), f(zero + t_end)), f(t_star))


def _reach_bound(own: TimedPath, trk: np.ndarray, vol: ProtectedVolume,
                 horizon_s: float, pad: float, climb_mps: float | None = None) -> np.ndarray:
    """A lower bound on each track's g over the horizon wherever own ship flies: it stays
    within its ground speed × t of where it is now (horizontally; vertically its steepest
    climb × t, ``climb_mps`` if given), and the padding grows at most linearly with t."""
    p0 = own.positions(np.zeros(1))[0]
    v = trk[:, _V]
    d0 = trk[:, _P] - v * trk[:, _T0, None] - p0
    age0 = np.maximum(0.0, -trk[:, _T0])  # the padding at t = 0 is at most that of this age
    h = (_closest_over(d0[:, :2], v[:, :2], own.speed_mps + pad * trk[:, _SV], horizon_s)
         - pad * (trk[:, _SP] + trk[:, _SV] * age0)) / vol.horizontal_m
    climb = own.max_climb_mps if climb_mps is None else climb_mps
    z = (_closest_over(d0[:, 2:], v[:, 2:], climb + pad * trk[:, _SZV], horizon_s)
         - pad * (trk[:, _SZ] + trk[:, _SZV] * age0)) / vol.vertical_m
    return np.maximum(h, z)


def reach_bounds(path: Path, s0_m: float, speed_mps: float, tracks: Sequence[Track],
                 now_s: float, volume: ProtectedVolume = DEFAULT_VOLUME,
                 horizon_s: float = DEFAULT_HORIZON_S,
                 pad_sigmas: float = PAD_SIGMAS) -> list[float]:
    """Per track, a lower bound on the normalised separation over ``horizon_s`` for own ship
    on *any* path from where it is on ``path`` (at ``s0_m``) at ``speed_mps``: it is never
    farther than speed × t from there. A track bounded above a separation cannot come closer
    on any candidate plan (checked once for all of them)."""
    if not tracks:
        return []
    own = TimedPath(path, s0_m, speed_mps)
    return [float(b) for b in _reach_bound(own, _pack(tracks, now_s), volume, horizon_s,
                                           pad_sigmas, climb_mps=speed_mps)]


def predict(path: Path, s0_m: float, speed_mps: float, tracks: Sequence[Track], now_s: float,
            volume: ProtectedVolume = DEFAULT_VOLUME,
            horizon_s: float = DEFAULT_HORIZON_S,
            pad_sigmas: float = PAD_SIGMAS) -> list[Prediction]:
    """Every track's :class:`Prediction` against own ship on the timed path over
    ``[0, horizon_s]`` seconds from ``now_s`` (track times are on the same clock), the
    volume widened by ``pad_sigmas`` standard deviations of each prediction."""
    if not (math.isfinite(horizon_s) and horizon_s > 0.0):
        raise InputError(f"horizon must be > 0 s, got {horizon_s}", field="horizon_s")
    if not tracks:
        return []
    own = TimedPath(path, s0_m, speed_mps)
    n = len(tracks)
    trk = _pack(tracks, now_s)
    # |dg/dt| ≤ L: horizontal closing speed (own + intruder + uncertainty growth) over the
    # radius, vertical closing speed (own steepest climb + intruder's) over the half-height.
    w_h = np.hypot(trk[:, 3], trk[:, 4])
    w_z = np.abs(trk[:, 5])
    lip = ((speed_mps + w_h + pad_sigmas * trk[:, _SV]) / volume.horizontal_m
           + (own.max_climb_mps + w_z + pad_sigmas * trk[:, _SZV]) / volume.vertical_m)

    # initial intervals: about one second wide over the horizon
    k = max(1, math.ceil(horizon_s))
    width = horizon_s / k
    # the interval ends are candidates as well (t = 0 and t = horizon; the first on a tie)
    g_e, _, _ = _separation(own, np.tile((0.0, horizon_s), (n, 1)), trk, volume, pad_sigmas)
    at_end = g_e[:, 1] < g_e[:, 0]
    best = np.where(at_end, g_e[:, 1], g_e[:, 0])
    best_t = np.where(at_end, horizon_s, 0.0)
    first = np.where(g_e[:, 0] < 1.0, 0.0, np.where(g_e[:, 1] < 1.0, horizon_s, np.inf))
    # a track that cannot come near own ship wherever on its path it flies (the ends' values
    # stand, the true minimum is above REFINE_BELOW) is not searched: most of 50 tracks
    near = np.nonzero(_reach_bound(own, trk, volume, horizon_s, pad_sigmas) < REFINE_BELOW)[0]
    rows = np.repeat(near, k)
    lo = np.tile(np.arange(k) * width, near.size)
    while lo.size:
        mid = lo + width / 2.0
        g, _, _ = _separation(own, mid[:, None], trk[rows], volume, pad_sigmas)
        g = g[:, 0]
        # per-track minimum over this round's midpoints
        order = np.lexsort((g, rows))
        r_sorted, g_sorted, m_sorted = rows[order], g[order], mid[order]
        head = np.concatenate(([True], r_sorted[1:] != r_sorted[:-1]))
        cand_r, cand_g, cand_t = r_sorted[head], g_sorted[head], m_sorted[head]
        improve = cand_g < best[cand_r]
        best[cand_r[improve]] = cand_g[improve]
        best_t[cand_r[improve]] = cand_t[improve]
        inside = g < 1.0
        if inside.any():
            np.minimum.at(first, rows[inside], mid[inside])
        if width <= TIME_TOLERANCE_S:
            # a track with no proven conflict whose bound still reaches below 1 grazes the
            # volume to within the tolerance: flagged, from the earliest such interval
            lb = g - lip[rows] * width / 2.0
            graze = (lb < 1.0) & ~np.isfinite(first[rows])
            if graze.any():
                np.minimum.at(first, rows[graze], lo[graze])
            break
        lb = g - lip[rows] * width / 2.0
        keep = (((lb < best[rows]) & (lb < REFINE_BELOW))
                | ((lb < 1.0) & (lo < first[rows])))
        lo, rows = lo[keep], rows[keep]
        width /= SPLIT
        lo = (lo[None, :] + width * np.arange(SPLIT)[:, None]).ravel()
        rows = np.tile(rows, SPLIT)
    _, h_min, z_min = _separation(own, best_t[:, None], trk, volume, pad_sigmas)
    out = []
    for i, t in enumerate(tracks):
        ttc = None if not math.isfinite(first[i]) else float(first[i])
        out.append(Prediction(t.ident, float(best[i]), float(best_t[i]), float(h_min[i, 0]),
                              float(z_min[i, 0]), ttc))
    return out
