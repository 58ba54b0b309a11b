"""Bounding boxes of pieces and a uniform-grid index over vertical cylinders.

The grid hashes each cylinder's footprint box into square cells; a query walks only the cells
its box covers, so the work per corner depends on how crowded the neighbourhood is, not on how
many buildings the field holds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from companion.geometry.pieces import Arc, Line, Piece
from companion.geometry.vec import Vec3

Box = tuple[Vec3, Vec3]  #: (min corner, max corner)


def piece_bbox(piece: Piece) -> Box:
    """The exact axis-aligned bounding box of a line or an arc.

    Along an arc each coordinate is ``c + r(e0·cos φ + t0·sin φ) = c + r·A·cos(φ − ψ)``: its
    extremes are at the ends and at φ = ψ and ψ + π where those fall inside the arc.
    """
    if isinstance(piece, Line):
        a, b = piece.start, piece.end
        return (tuple(map(min, a, b)), tuple(map(max, a, b)))
    if not isinstance(piece, Arc):
        raise TypeError(f"not a piece: {piece!r}")
    end = piece.end
    lo, hi = list(map(min, piece.start, end)), list(map(max, piece.start, end))
    r = piece.radius
    for k in range(3):
        amp = math.hypot(piece.e0[k], piece.t0[k])
        if amp == 0.0:
            continue
        psi = math.atan2(piece.t0[k], piece.e0[k]) % (2.0 * math.pi)
        for phi, sign in ((psi, 1.0), ((psi + math.pi) % (2.0 * math.pi), -1.0)):
            if phi <= piece.angle:
                v = piece.center[k] + sign * r * amp
                lo[k], hi[k] = min(lo[k], v), max(hi[k], v)
    return (tuple(lo), tuple(hi))


def union_bbox(pieces: Sequence[Piece]) -> Box:
    boxes = [piece_bbox(p) for p in pieces]
    return (tuple(min(b[0][k] for b in boxes) for k in range(3)),
            tuple(max(b[1][k] for b in boxes) for k in range(3)))


#: A cylinder spanning this many grid cells (per axis) or more is kept out of the cells.
MAX_SPAN_CELLS = 64


class GridIndex:
    """Uniform grid hash over cylinders given as arrays ``x, y, radius, top`` (metres).

    ``cell_m`` defaults to four times the median radius (at least 1 m). A cylinder wider than
    :data:`MAX_SPAN_CELLS` cells is not hashed into cells (an obstacle of the Earth's radius
    among 15 m buildings was 10⁹ cells of work): it is a candidate of every query.
    """

    __slots__ = ("x", "y", "radius", "top", "cell_m", "_cells", "_wide")

    def __init__(self, x: np.ndarray, y: np.ndarray, radius: np.ndarray, top: np.ndarray,
                 cell_m: float | None = None) -> None:
        self.x, self.y = np.asarray(x, float), np.asarray(y, float)
        self.radius, self.top = np.asarray(radius, float), np.asarray(top, float)
        n = len(self.x)
        if cell_m is None:
            cell_m = max(1.0, 4.0 * float(np.median(self.radius))) if n else 1.0
        if not (math.isfinite(cell_m) and cell_m > 0.0):
            raise ValueError(f"cell size must be > 0, got {cell_m}")
        self.cell_m = float(cell_m)
        self._cells: dict[tuple[int, int], np.ndarray] = {}
        self._wide = np.empty(0, dtype=np.int64)
        if n == 0:
            return
        i0 = np.floor((self.x - self.radius) / cell_m).astype(np.int64)
        i1 = np.floor((self.x + self.radius) / cell_m).astype(np.int64)
        j0 = np.floor((self.y - self.radius) / cell_m).astype(np.int64)
        j1 = np.floor((self.y + self.radius) / cell_m).astype(np.int64)
        wide = (i1 - i0 >= MAX_SPAN_CELLS) | (j1 - j0 >= MAX_SPAN_CELLS)
        if wide.any():
            self._wide = np.nonzero(wide)[0]
            narrow = np.nonzero(~wide)[0]
            i0, i1, j0, j1 = i0[narrow], i1[narrow], j0[narrow], j1[narrow]
        else:
            narrow = np.arange(n)
        if len(narrow) == 0:
            return
        ids, ci, cj = [], [], []
        for di in range(int((i1 - i0).max()) + 1):
            for dj in range(int((j1 - j0).max()) + 1):
                m = (i0 + di <= i1) & (j0 + dj <= j1)
                ids.append(narrow[np.nonzero(m)[0]])
                ci.append(i0[m] + di)
                cj.append(j0[m] + dj)
        idx, cii, cjj = np.concatenate(ids), np.concatenate(ci), np.concatenate(cj)
        order = np.lexsort((cjj, cii))
        idx, cii, cjj = idx[order], cii[order], cjj[order]
        cut = np.nonzero((np.diff(cii) != 0) | (np.diff(cjj) != 0))[0] + 1
        starts = np.concatenate(([0], cut))
        for s, part in zip(starts, np.split(idx, cut)):
            self._cells[(int(cii[s]), int(cjj[s]))] = part

    def __len__(self) -> int:
        return len(self.x)

    def query(self, box: Box, pad_m: float = 0.0) -> np.ndarray:
        """Indices (sorted) of the cylinders whose solid can meet ``box`` grown by ``pad_m``:
        footprint within the box horizontally, roof not below the box's bottom."""
        (x0, y0, z0), (x1, y1, _) = box
        x0, y0, x1, y1, z0 = x0 - pad_m, y0 - pad_m, x1 + pad_m, y1 + pad_m, z0 - pad_m
        c = self.cell_m
        i0, i1 = math.floor(x0 / c), math.floor(x1 / c)
        j0, j1 = math.floor(y0 / c), math.floor(y1 / c)
        cells = self._cells
        if (i1 - i0 + 1) * (j1 - j0 + 1) > len(cells):
            found = [v for (i, j), v in cells.items() if i0 <= i <= i1 and j0 <= j <= j1]
        else:
            found = [cells[k] for k in ((i, j) for i in range(i0, i1 + 1)
                                        for j in range(j0, j1 + 1)) if k in cells]
        if len(self._wide):
            found.append(self._wide)
        if not found:
            return np.empty(0, dtype=np.int64)
        ids = np.unique(np.concatenate(found))
        x, y, r = self.x[ids], self.y[ids], self.radius[ids]
        dx = np.maximum(np.maximum(x0 - x, x - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - y, y - y1), 0.0)
        keep = (dx * dx + dy * dy <= r * r) & (self.top[ids] >= z0)
        return ids[keep]


__all__ = ["Box", "GridIndex", "piece_bbox", "union_bbox"]
