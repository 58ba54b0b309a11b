"""Command-line options more than one command takes."""

from __future__ import annotations

import argparse


def add_densify_arguments(p: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--chord`` and ``--capacity``: how finely arcs become waypoints, and the item budget."""
    p.add_argument("--chord", type=float, default=2.0, metavar="M",
                   help="chord tolerance of the densified arcs (default 2 m)")
    p.add_argument("--capacity", type=int, default=655, metavar="N",
                   help="the vehicle's mission capacity in items (default 655, ArduPlane)")
