"""Command-line options more than one command takes."""

from __future__ import annotations

import argparse
import math
import os

from companion.errors import InputError

CHORD_M = 2.0  #: default chord tolerance of the densified arcs
CAPACITY = 655  #: default mission capacity in items (ArduPlane)


def add_densify_arguments(p: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--chord`` and ``--capacity``: how finely arcs become waypoints, and the item budget."""
    p.add_argument("--chord", type=float, default=CHORD_M, metavar="M",
                   help=f"chord tolerance of the densified arcs (default {CHORD_M:g} m)")
    p.add_argument("--capacity", type=int, default=CAPACITY, metavar="N",
                   help=f"the vehicle's mission capacity in items (default {CAPACITY}, "
                        "ArduPlane)")


def check_densify_arguments(args: argparse.Namespace) -> None:
    """``--chord`` a positive number of metres, ``--capacity`` at least 2 items."""
    if not (math.isfinite(args.chord) and args.chord > 0.0):
        raise InputError(f"must be a positive number of metres, got {args.chord:g}",
                         source="argument", field="--chord")
    if args.capacity < 2:
        raise InputError(f"must be at least 2 items (home and one more), got {args.capacity}",
                         source="argument", field="--capacity")


def check_positive(args: argparse.Namespace, name: str) -> float:
    """The value of option ``--NAME`` (``name`` with underscores), which must be finite > 0."""
    value = getattr(args, name)
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"must be a positive number, got {value:g}", source="argument",
                         field=f"--{name.replace('_', '-')}")
    return value


def check_output(path: str | None, option: str) -> None:
    """An output file named by ``option`` must go into a directory that exists: a mistyped
    path is an input error before any work, never a new directory tree."""
    if path is None:
        return
    parent = os.path.dirname(os.path.normpath(path)) or "."  # pathlib's parent, without pathlib
    if not os.path.isdir(parent):
        raise InputError(f"directory {parent!r} does not exist", source=path, field=option)
