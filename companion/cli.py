"""The ``companion`` command line. Each subcommand lives in ``companion/commands/NAME.py`` and
exposes ``register(subparsers)``, which adds its parser and sets ``func`` (args → exit status)."""

from __future__ import annotations

import argparse
import importlib
import sys

from companion import __version__
from companion.errors import CompanionError

#: Subcommand modules under ``companion.commands``, in the order ``--help`` lists them.
COMMANDS = ("plan", "pull", "push", "sync", "serve", "status", "replay", "demo", "sim",
            "campaign")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="companion",
        description="Smooth, sensor-aware fixed-wing missions (Hota & Ghose 2017) over MAVLink.",
        epilog="File formats: docs/file-formats.md; the autopilots: docs/autopilots.md; the "
               "onboard daemon: docs/serve.md.")
    parser.add_argument("--version", action="version", version=f"companion {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"companion.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
