"""Command-line options more than one command takes."""

from __future__ import annotations

import argparse

CHORD_M = 2.0  #: default chord tolerance of the densified arcs
CAPACITY = 655  #: default mission capacity in items (ArduPlane)


def add_densify_arguments(p: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--chord`` and ``--capacity``: how finely arcs become waypoints, and the item budget."""
    p.add_argument("--chord", type=float, default=CHORD_M, metavar="M",
                   help=f"chord tolerance of the densified arcs (default {CHORD_M:g} m)")
    p.add_argument("--capacity", type=int, default=CAPACITY, metavar="N",
                   help=f"the vehicle's mission capacity in items (default {CAPACITY}, "
                        "ArduPlane)")
