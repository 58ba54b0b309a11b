"""3D plots of plans in the style of the paper's figures: waypoints labelled, the given legs
dashed, each transition coloured by kind."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path as FilePath

from .geometry.combined import Plan
from .geometry.pieces import Piece

KIND_COLOURS = {
    "straight": "tab:gray",
    "simple": "tab:blue",
    "gamma1": "tab:green",
    "gamma2": "tab:olive",
    "loop": "tab:red",
}


def _xyz(points: Sequence[Sequence[float]]):
    return [p[0] for p in points], [p[1] for p in points], [p[2] for p in points]


def plan_figure(plan: Plan, title: str = ""):
    """A matplotlib figure of ``plan`` (Agg backend; nothing is shown)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(9, 7))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*_xyz(plan.waypoints), "k--", lw=0.8, label="waypoint legs")
    step = max(1.0, plan.length_m / 2000.0)
    arcs_by_kind: dict[str, list[Piece]] = {}
    for tr in plan.transitions:
        arcs_by_kind.setdefault(tr.kind.value, []).extend(tr.pieces)
    from .geometry.pieces import Line

    for piece in plan.path:
        if isinstance(piece, Line):
            ax.plot(*_xyz([piece.start, piece.end]), color="tab:gray", lw=1.5)
    for kind, pieces in arcs_by_kind.items():
        first = True
        for piece in pieces:
            ax.plot(*_xyz(piece.sample(step)), color=KIND_COLOURS[kind], lw=2,
                    label=kind if first else None)
            first = False
    for i, w in enumerate(plan.waypoints, start=1):
        ax.scatter([w[0]], [w[1]], [w[2]], color="k", s=12)
        ax.text(w[0], w[1], w[2], f"  w{i}", fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title or f"length {plan.length_m:.1f} m, "
                 f"kinds {', '.join(k.value for k in plan.kinds)}")
    ax.legend(loc="upper left", fontsize=8)
    return fig, ax


def save_plan_plot(plan: Plan, out: str | FilePath, title: str = "") -> None:
    """Write the plan's 3D plot as a PNG."""
    import matplotlib.pyplot as plt

    fig, _ = plan_figure(plan, title)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
