"""Top view of a flown track over its plan (``companion replay --plot``, ``demo --plot``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path as FilePath

from companion.commands.plot import save_figure
from companion.geometry.pieces import Line, Piece
from companion.geometry.vec import Vec3


def save_track_plot(pieces: Sequence[Piece], track: Sequence[Vec3],
                    waypoints: Sequence[tuple[int, Vec3]], out: str | FilePath,
                    title: str = "") -> FilePath:
    """East/north plot: planned pieces (arcs sampled every 2 m), the flown track, the
    waypoints labelled by index; PNG (or what the suffix names) at ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 7))
    plan_pts: list[Vec3] = []
    for p in pieces:
        pts = [p.start, p.end] if isinstance(p, Line) else p.sample(2.0)
        plan_pts.extend(pts)
    ax.plot([q[0] for q in plan_pts], [q[1] for q in plan_pts], color="tab:blue", lw=1.5,
            label="plan")
    if track:
        ax.plot([q[0] for q in track], [q[1] for q in track], color="tab:red", lw=1.0,
                label="flown")
    for i, w in waypoints:
        ax.plot(w[0], w[1], "ko", ms=4)
        ax.annotate(str(i), (w[0], w[1]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    if title:
        ax.set_title(title)
    out = FilePath(out)
    save_figure(fig, out)
    plt.close(fig)
    return out
