"""``companion pull --connect URL -o FILE``: read the vehicle's mission into a file."""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path

from companion.commands.options import check_output
from companion.errors import InputError, LinkError
from companion.link.safe_write import retrying
from companion.link.session import LinkOptions, add_link_arguments, open_vehicle
from companion.link.signals import interruptible
from companion.mission.formats import SUFFIXES, write_file
from companion.mission.model import Mission, MissionSet, MissionType
from companion.mission.protocol import Download


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion pull`; sets ``func`` (args → exit status)."""
    p.description = ("Download the mission, and for .plan/.json also the fence "
                     "and rally points, into FILE (format by suffix).")
    add_link_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="FILE",
                   help=f"file to write ({', '.join(SUFFIXES)})")
    p.set_defaults(func=run)


async def pull(args: argparse.Namespace, out: Path) -> MissionSet:
    async with open_vehicle(LinkOptions.from_args(args)) as (link, vehicle):
        lists = {}
        wanted = (MissionType.MISSION,) if out.suffix.lower() == ".waypoints" else \
            tuple(MissionType)
        run = retrying(link.run, args.attempts)
        for t in wanted:
            outcome = await run(Download(t))
            if outcome.ok and outcome.mission is not None:
                lists[t] = outcome.mission
            elif t == MissionType.MISSION:
                raise LinkError(f"cannot read the mission of system {vehicle.system}: "
                                f"{outcome}")
            else:
                print(f"companion pull: warning: the vehicle's {t.name.lower()} was not read "
                      f"({outcome}); {out} has none", file=sys.stderr)
        return MissionSet(*(lists.get(t, Mission(mission_type=t)) for t in MissionType))


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    if out.suffix.lower() not in SUFFIXES:
        raise InputError(f"unknown mission file type {out.suffix!r} (want one of "
                         f"{', '.join(SUFFIXES)})", source="argument", field="-o")
    check_output(args.output, "-o")
    ms = asyncio.run(interruptible(pull(args, out)))
    try:
        write_file(ms, out)
    except ValueError as e:
        raise InputError(f"cannot write the vehicle's mission as {out.suffix}: {e}",
                         source=str(out)) from None
    print(f"{out}: {len(ms.mission)} mission items, {len(ms.fence)} fence items, "
          f"{len(ms.rally)} rally points")
    return 0
