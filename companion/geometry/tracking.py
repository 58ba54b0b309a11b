"""Compare a flown track with the planned path (docs/autopilots.md).

Closest approach is 3D, from the track with consecutive samples joined by straight segments.
Cross-track is horizontal: each track sample's distance, in the horizontal plane, to the
planned pieces (lines exactly; arcs as chords at most ``arc_step_m`` apart), found through a
KD-tree of the planned segments' midpoints (an hour of 20 Hz samples against a long plan in well
under a second; ``benchmarks/track_bench.py``). ``compare_track`` gives both per corner and the
max/RMS; ``companion replay`` uses it on real flights.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from companion.errors import InputError
from companion.geometry.pieces import Arc, Line, Path, Piece, piece_from_dict
from companion.geometry.vec import Vec3, vec

PieceLike = Line | Arc | Mapping


def as_pieces(pieces: Sequence[PieceLike]) -> list[Piece]:
    """Pieces from ``Line``/``Arc`` values or their contract dicts."""
    out: list[Piece] = []
    for i, p in enumerate(pieces):
        if isinstance(p, (Line, Arc)):
            out.append(p)
            continue
        try:
            out.append(piece_from_dict(dict(p)))
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"not a piece: {e}", field=f"pieces[{i}]") from e
    if not out:
        raise InputError("no planned pieces", field="pieces")
    return out


def _points(track: Sequence[Sequence[float]]) -> np.ndarray:
    a = np.asarray(track, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) == 0:
        raise InputError("a track is a non-empty list of (east, north, up) points", field="track")
    if not np.all(np.isfinite(a)):
        raise InputError("track points must be finite", field="track")
    return a


def _segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each point, the distance to the nearest of the segments a[j]→b[j]."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    dd = np.where(dd > 0.0, dd, 1.0)
    best = np.full(len(points), np.inf)
    for lo in range(0, len(points), 512):
        p = points[lo:lo + 512, None, :]
        t = np.clip(np.einsum("pjk,jk->pj", p - a[None], d) / dd[None], 0.0, 1.0)
        q = a[None] + t[..., None] * d[None]
        best[lo:lo + 512] = np.sqrt(((p - q) ** 2).sum(axis=2)).min(axis=1)
    return best


def _pair_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each ``points[i]`` to the segment ``a[i]→b[i]`` (pairwise, any dimension)."""
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", points - a, d) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


def _split(a: np.ndarray, b: np.ndarray, max_length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The segments a[j]→b[j] cut into equal parts of at most ``max_length_m``."""
    parts = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / max_length_m)).astype(int)
    seg = np.repeat(np.arange(len(a)), parts)
    first = np.repeat(np.cumsum(parts) - parts, parts)
    k = np.arange(len(seg)) - first
    n = parts[seg][:, None]
    d = (b - a)[seg]
    return a[seg] + d * (k[:, None] / n), a[seg] + d * ((k[:, None] + 1) / n)


def nearest_segment_m(points: np.ndarray, a: np.ndarray, b: np.ndarray,
                      max_length_m: float = 2.0) -> np.ndarray:
    """For each point, the exact distance to the nearest of the segments a[j]→b[j].

    The segments are cut to at most ``max_length_m`` and their midpoints put in a KD-tree. A
    segment of half-length ≤ h whose midpoint is m away is at least m − h away, so once a
    candidate at distance δ is known, only midpoints within δ + h can hold a nearer segment:
    those are searched exactly (no segment is ever missed)."""
    a, b = _split(a, b, max_length_m)
    mid = 0.5 * (a + b)
    half = 0.5 * float(np.linalg.norm(b - a, axis=1).max())
    tree = cKDTree(mid)
    _, nearest = tree.query(points, k=1)
    bound = (_pair_distances(points, a[nearest], b[nearest]) + half) * (1.0 + 1e-9) + 1e-9
    candidates = tree.query_ball_point(points, bound, return_sorted=False)
    counts = np.fromiter(map(len, candidates), dtype=int, count=len(points))  # each ≥ 1
    owner = np.repeat(np.arange(len(points)), counts)
    seg = np.fromiter(chain.from_iterable(candidates), dtype=int, count=int(counts.sum()))
    d = _pair_distances(points[owner], a[seg], b[seg])
    return np.minimum.reduceat(d, np.cumsum(counts) - counts)


def closest_approach_m(track: Sequence[Sequence[float]], point: Sequence[float]) -> float:
    """3D distance from ``point`` to the track, its samples joined by segments."""
    pts = _points(track)
    p = np.asarray(vec(point))[None]
    if len(pts) == 1:
        return float(np.linalg.norm(pts[0] - p[0]))
    return float(_segment_distances(p, pts[:-1], pts[1:])[0])


def _planned_polyline(pieces: Sequence[Piece], arc_step_m: float) -> np.ndarray:
    pts: list[Vec3] = []
    for piece in pieces:
        s = [piece.start, piece.end] if isinstance(piece, Line) else piece.sample(arc_step_m)
        pts.extend(s if not pts else s[1:] if math.dist(pts[-1], s[0]) < 1e-6 else s)
    return np.asarray(pts, dtype=float)


def crosstrack_m(track: Sequence[Sequence[float]], pieces: Sequence[PieceLike],
                 arc_step_m: float = 0.5) -> np.ndarray:
    """Horizontal distance of every track sample to the planned pieces."""
    pts = _points(track)
    poly = _planned_polyline(as_pieces(pieces), arc_step_m)
    if len(poly) == 1:
        return np.linalg.norm(pts[:, :2] - poly[0, :2], axis=1)
    flat = poly[:, :2]
    return nearest_segment_m(pts[:, :2], flat[:-1], flat[1:])


@dataclass(frozen=True, slots=True)
class CornerComparison:
    index: int  #: the waypoint's index in the list given
    planned_m: float  #: closest approach of the planned path (3D)
    flown_m: float  #: closest approach of the track (3D)

    @property
    def difference_m(self) -> float:
        return self.flown_m - self.planned_m


@dataclass(frozen=True, slots=True)
class TrackComparison:
    corners: tuple[CornerComparison, ...]
    crosstrack_max_m: float
    crosstrack_rms_m: float

    @property
    def worst_corner_m(self) -> float:
        return max((abs(c.difference_m) for c in self.corners), default=0.0)

    def to_dict(self) -> dict:
        return {
            "corners": [{"index": c.index, "planned_m": c.planned_m, "flown_m": c.flown_m}
                        for c in self.corners],
            "crosstrack_max_m": self.crosstrack_max_m,
            "crosstrack_rms_m": self.crosstrack_rms_m,
            "worst_corner_m": self.worst_corner_m,
        }


def compare_track(track: Sequence[Sequence[float]], pieces: Sequence[PieceLike],
                  corners: Sequence[Sequence[float]]) -> TrackComparison:
    """Closest approach per corner (planned and flown) and cross-track max/RMS of ``track``
    (already cut to the stretch to compare, e.g. w1 to the last waypoint)."""
    plist = as_pieces(pieces)
    path = Path(plist)
    out = []
    for i, w in enumerate(corners):
        w3 = vec(w)
        out.append(CornerComparison(i, path.closest(w3).distance, closest_approach_m(track, w3)))
    xt = crosstrack_m(track, plist)
    return TrackComparison(tuple(out), float(xt.max()), float(np.sqrt(np.mean(xt * xt))))
