"""The ``companion`` command line. Each subcommand lives in ``companion/commands/NAME.py`` and
exposes ``configure(parser)``, which adds its options and sets ``func`` (args → exit status).
Only the subcommand that runs is imported (``companion --help`` loads none of them)."""

from __future__ import annotations

import argparse
import gc
import importlib
import sys

from companion import __version__
from companion.errors import CompanionError

#: Subcommand modules under ``companion.commands`` and their one-line help, in ``--help`` order.
COMMANDS = {
    "plan": "plan the smoothed trajectory of a mission or problem file",
    "pull": "download the vehicle's mission (and fence, rally) to a file",
    "push": "upload a mission file, verified, with a backup",
    "sync": "pull, smooth, densify and push the vehicle's mission",
    "serve": "the onboard daemon: smooth every mission a ground station uploads",
    "status": "what the daemon (companion serve) is doing",
    "replay": "compare a recorded flight (tlog) with its plan",
    "demo": "simulated vehicle + sync + flight, on loopback",
    "sim": "run a simulated ArduPlane on MAVLink (UDP/TCP, serial)",
    "campaign": "random traffic encounters, baseline vs replanner",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser. With a ``command`` of :data:`COMMANDS` it knows that one subcommand only
    (the others' parsers would cost a few milliseconds of argparse and gettext work for
    nothing: ``companion plan`` runs in a fraction of a second); otherwise (None, a typing
    error, ``--help``) every subcommand is listed and only their names and one-line help set."""
    parser = argparse.ArgumentParser(
        prog="companion",
        description="Smooth, sensor-aware fixed-wing missions (Hota & Ghose 2017) over MAVLink.",
        epilog="File formats: docs/file-formats.md; the autopilots: docs/autopilots.md; the "
               "onboard daemon: docs/serve.md.")
    parser.add_argument("--version", action="version", version=f"companion {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    names = (command,) if command in COMMANDS else COMMANDS
    for name in names:
        p = sub.add_parser(name, help=COMMANDS[name])
        if command is None or name == command:
            importlib.import_module(f"companion.commands.{name}").configure(p)
    return parser


def _command(argv: list[str]) -> str:
    """The subcommand ``argv`` names: its first word that is not an option (the top-level
    parser has no option that takes a value)."""
    return next((a for a in argv if not a.startswith("-")), "")


#: the cyclic collector's first threshold while a command runs (Python's default is 700): a
#: 30,000-waypoint plan allocates millions of acyclic objects, and collecting every 700 of them
#: took half its time (benchmarks/cli_bench.py)
GC_THRESHOLD = 20_000


def main(argv: list[str] | None = None) -> int:
    words = sys.argv[1:] if argv is None else argv
    args = build_parser(_command(words)).parse_args(words)
    if argv is None:  # the process's own command line (a caller's process is left alone)
        gc.freeze()  # what the imports made lives as long as the process: never scan it again
        gc.set_threshold(GC_THRESHOLD, 20, 20)
    try:
        return int(args.func(args) or 0)
    except CompanionError as e:
        print(f"companion {args.command}: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print(f"companion {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (`| head`): not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
