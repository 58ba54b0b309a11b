"""``companion push FILE --connect URL``: a verified upload (backup, write, read back,
restore on any failure; see :mod:`companion.link.safe_write`)."""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path

from companion.link.safe_write import PushReport, default_state_dir, safe_push
from companion.link.session import LinkOptions, add_link_arguments, dialect_of, open_vehicle
from companion.link.signals import interruptible
from companion.mission.formats import SUFFIXES, read_file
from companion.mission.model import MissionSet, MissionType


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion push`; sets ``func`` (args → exit status)."""
    p.description = ("Back up what the vehicle has, upload FILE, read it back and "
                     "compare; on any failure restore the backup and exit "
                     "non-zero saying what is on the vehicle. The fence and rally "
                     "points are written only if FILE has some.")
    p.add_argument("file", metavar="FILE", help=f"mission file ({', '.join(SUFFIXES)})")
    add_link_arguments(p)
    p.add_argument("--state-dir", type=Path, metavar="DIR",
                   help=f"where backups go (default {default_state_dir()})")
    p.set_defaults(func=run)


def lists_to_write(ms: MissionSet) -> tuple[MissionType, ...]:
    return (MissionType.MISSION,) + tuple(t for t in (MissionType.FENCE, MissionType.RALLY)
                                          if ms.by_type(t).items)


async def push(args: argparse.Namespace, ms: MissionSet) -> tuple[PushReport, str]:
    """The report and the vehicle it went to (``system S component C``)."""
    async with open_vehicle(LinkOptions.from_args(args)) as (link, vehicle):
        report = await safe_push(link.run, ms, dialect=dialect_of(vehicle),
                                 types=lists_to_write(ms), state_dir=args.state_dir,
                                 label=f"sys{vehicle.system}", attempts=args.attempts)
        return report, f"system {vehicle.system} component {vehicle.component}"


def run(args: argparse.Namespace) -> int:
    ms = read_file(args.file)
    report, where = asyncio.run(interruptible(push(args, ms)))
    counts = ", ".join(f"{n} {name} items" for name, n in report.written.items())
    note = f" ({report.normalised} stored in the autopilot's own form)" if report.normalised \
        else ""
    print(f"pushed and verified {counts}{note} to {where}; previous contents backed up to "
          f"{report.backup}")
    return 0
