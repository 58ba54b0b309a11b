"""3D plots of plans in the style of the paper's figures: waypoints labelled, the given legs
dashed, each transition coloured by kind."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path as FilePath
from typing import Any

from companion.errors import InputError
from companion.planning.avoidance import Environment
from companion.planning.combined import Plan

KIND_COLOURS = {
    "straight": "tab:gray",
    "simple": "tab:blue",
    "gamma1": "tab:green",
    "gamma2": "tab:olive",
    "loop": "tab:red",
}


def _xyz(points: Sequence[Sequence[float]]):
    return [p[0] for p in points], [p[1] for p in points], [p[2] for p in points]


#: At most this many buildings are drawn (those nearest the path's box first).
MAX_DRAWN_CYLINDERS = 400


def _draw_environment(ax, plan: Plan, env: Environment) -> None:
    """Buildings as grey cylinders (radius as given; the margin is not drawn) near the path,
    exclusion fences red, inclusion fences green."""
    import numpy as np

    from companion.geometry.spatial_index import union_bbox
    from companion.planning.fences import CircleFence, GroundFloor

    lo, hi = union_bbox(plan.path.pieces)
    ids = env.index.query((lo, hi), pad_m=50.0) if len(env.index) else []
    cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    ids = sorted(ids, key=lambda i: math.hypot(env.cylinders[i].x_m - cx,
                                               env.cylinders[i].y_m - cy))
    theta = np.linspace(0.0, 2.0 * math.pi, 17)
    for k, i in enumerate(ids[:MAX_DRAWN_CYLINDERS]):
        c = env.cylinders[i]
        xs = c.x_m + c.radius_m * np.cos(theta)
        ys = c.y_m + c.radius_m * np.sin(theta)
        ax.plot_surface(np.vstack([xs, xs]), np.vstack([ys, ys]),
                        np.vstack([np.zeros_like(xs), np.full_like(xs, c.height_m)]),
                        color="0.6", alpha=0.35, linewidth=0, shade=True)
        ax.plot(xs, ys, np.full_like(xs, c.height_m), color="0.35", lw=0.5,
                label="buildings" if k == 0 else None)
    zmax = max(hi[2], 1.0)
    for j, f in enumerate(env.fences):
        if isinstance(f, GroundFloor):  # the ground: the plot's own floor
            continue
        colour = "tab:green" if f.inclusion else "tab:red"
        if isinstance(f, CircleFence):
            xs = f.x_m + f.radius_m * np.cos(theta)
            ys = f.y_m + f.radius_m * np.sin(theta)
        else:
            xs = np.array([p[0] for p in f.vertices + f.vertices[:1]])
            ys = np.array([p[1] for p in f.vertices + f.vertices[:1]])
        bottom = f.floor_m if math.isfinite(f.floor_m) else 0.0
        top = f.ceiling_m if math.isfinite(f.ceiling_m) else zmax
        for z in (bottom, top):
            ax.plot(xs, ys, np.full_like(xs, z), color=colour, lw=1.0,
                    label=("inclusion fence" if f.inclusion else "exclusion fence")
                    if j == 0 and z == bottom else None)


def plan_figure(plans: Plan | Sequence[Plan], title: str = "",
                environment: Environment | None = None,
                labels: Sequence[Sequence[str]] | None = None):
    """A matplotlib figure of one plan or several (the runs of a mission), with the buildings
    and fences of ``environment`` if given (Agg backend; nothing is shown); waypoints named
    by ``labels`` (per plan), else w1, w2, …"""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from companion.geometry.pieces import Line

    plans = [plans] if isinstance(plans, Plan) else list(plans)
    fig = plt.figure(figsize=(9, 7))
    ax = fig.add_subplot(projection="3d")
    labelled: set[str] = set()

    def label(name: str) -> str | None:
        if name in labelled:
            return None
        labelled.add(name)
        return name

    number = 0
    for i, plan in enumerate(plans):
        ax.plot(*_xyz(plan.waypoints), "k--", lw=0.8, label=label("waypoint legs"))
        step = max(1.0, plan.length_m / 2000.0)
        for piece in plan.path:
            if isinstance(piece, Line):
                ax.plot(*_xyz([piece.start, piece.end]), color="tab:gray", lw=1.5)
        for tr in plan.transitions:
            for piece in tr.pieces:
                ax.plot(*_xyz(piece.sample(step)), color=KIND_COLOURS[tr.kind.value], lw=2,
                        label=label(tr.kind.value))
        for k, w in enumerate(plan.waypoints):
            number += 1
            name = f"w{number}" if labels is None else labels[i][k]
            ax.scatter([w[0]], [w[1]], [w[2]], color="k", s=12)
            ax.text(w[0], w[1], w[2], f"  {name}", fontsize=9)
        if environment is not None:
            _draw_environment(ax, plan, environment)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    if not title and len(plans) == 1:
        title = (f"length {plans[0].length_m:.1f} m, "
                 f"kinds {', '.join(k.value for k in plans[0].kinds)}")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    return fig, ax


def save_figure(fig: Any, out: str | FilePath) -> None:
    """``fig`` as the file ``out`` (format by suffix); a bad path or suffix is an input error."""
    try:
        fig.savefig(out, dpi=110, bbox_inches="tight")
    except (OSError, ValueError) as e:
        raise InputError(f"cannot write the plot: {e}", source=str(out)) from None


def save_plan_plot(plans: Plan | Sequence[Plan], out: str | FilePath, title: str = "",
                   environment: Environment | None = None,
                   labels: Sequence[Sequence[str]] | None = None) -> None:
    """Write the 3D plot of one plan or several as a PNG; ``labels``: per plan, the name of
    each waypoint (default w1, w2, … over all plans)."""
    import matplotlib.pyplot as plt

    fig, _ = plan_figure(plans, title, environment, labels)
    save_figure(fig, out)
    plt.close(fig)
