"""Safe writes: never leave a vehicle with a mission nobody meant, and say what it has.

ArduPilot stores uploads in place as items arrive (autopilot-facts.md), so a failed upload can
leave half a mission. :func:`safe_push` therefore, for every list it writes:

1. downloads what the vehicle has and saves it as a backup (atomic write in the state
   directory) before anything is written;
2. uploads the new list, downloads it again and compares item by item (allowing only the
   vehicle's documented normalisations, :mod:`companion.mission.dialect`);
3. on any failure or mismatch reads the list again and, unless it is still exactly the backup,
   uploads the backup, downloads and compares again; then raises a
   :class:`~companion.errors.LinkError` that says exactly what is now on the vehicle.
"""

from __future__ import annotations

import os
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import LinkError
from .dialect import Dialect, mismatches, normalised_items
from .formats import write_items_json
from .model import Mission, MissionSet, MissionType
from .protocol import Download, Outcome, Upload, Work

Runner = Callable[[Work], Awaitable[Outcome]]


def default_state_dir() -> Path:
    """``$COMPANION_STATE_DIR``, else ``$XDG_STATE_HOME/companion``, else
    ``~/.local/state/companion``."""
    if os.environ.get("COMPANION_STATE_DIR"):
        return Path(os.environ["COMPANION_STATE_DIR"])
    base = os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state"
    return Path(base) / "companion"


@dataclass(frozen=True, slots=True)
class PushReport:
    """A verified push: the backup's path and, per list written, the item count."""

    backup: Path
    written: dict[str, int]
    normalised: int  #: items the vehicle stores in its own documented form (not as sent)


def _name(t: MissionType) -> str:
    return t.name.lower()


async def _download(run: Runner, t: MissionType) -> Mission:
    out = await run(Download(t))
    if not out.ok or out.mission is None:
        raise LinkError(f"cannot read the vehicle's {_name(t)}: {out}")
    return out.mission


async def _write_and_verify(run: Runner, mission: Mission, dialect: Dialect) -> list[str]:
    """Upload and read back; the problems found (empty: verified)."""
    up = await run(Upload(mission))
    try:
        back = await _download(run, mission.mission_type)
    except LinkError as e:
        return [f"upload: {up}", str(e)] if not up.ok else [str(e)]
    diffs = mismatches(mission, back, dialect)
    if not up.ok:
        return [str(up), *diffs]
    return diffs


async def safe_push(run: Runner, new: MissionSet, *, dialect: Dialect,
                    types: tuple[MissionType, ...] = (MissionType.MISSION,),
                    state_dir: Path | None = None, label: str = "vehicle") -> PushReport:
    """Write the lists ``types`` of ``new`` with backup, read-back and restore (see module)."""
    state = state_dir or default_state_dir()
    old = {t: await _download(run, t) for t in types}
    backup_set = MissionSet(*(old.get(t, Mission(mission_type=t)) for t in MissionType))
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
    backup = write_items_json(
        backup_set, state / "backups" / f"{label}-{stamp}-{time.time_ns() % 10**9:09d}.json",
        saved_utc=stamp, lists=[_name(t) for t in types])
    written: list[MissionType] = []
    for t in types:
        written.append(t)
        problems = await _write_and_verify(run, new.by_type(t), dialect)
        if problems:
            raise LinkError(await _restore(run, old, written, dialect, backup, t, problems))
    normalised = sum(len(normalised_items(new.by_type(t), dialect)) for t in types)
    return PushReport(backup, {_name(t): len(new.by_type(t)) for t in types}, normalised)


async def _restore(run: Runner, old: dict[MissionType, Mission], written: list[MissionType],
                   dialect: Dialect, backup: Path, failed: MissionType,
                   problems: list[str]) -> str:
    shown = "; ".join(problems[:5]) + (f"; … {len(problems) - 5} more" if len(problems) > 5
                                        else "")
    lines = [f"writing the {_name(failed)} failed or did not read back exactly: {shown}"]
    for t in written:
        try:
            unchanged = not mismatches(old[t], await _download(run, t), Dialect.EXACT)
        except LinkError:
            unchanged = False
        if unchanged:  # e.g. NO_SPACE or DENIED before anything was stored
            lines.append(f"the vehicle still has its previous {_name(t)}, unchanged "
                         f"({len(old[t])} items, verified against the backup {backup})")
            continue
        restore_problems = await _write_and_verify(run, old[t], dialect)
        if restore_problems:
            lines.append(
                f"RESTORING the previous {_name(t)} FAILED too "
                f"({'; '.join(restore_problems[:3])}): the vehicle's {_name(t)} is now NOT "
                f"known to be either mission; do not fly it. Backup: {backup} "
                f"(push it again with: companion push {backup} --connect URL)")
        else:
            lines.append(f"the vehicle has its previous {_name(t)} back ({len(old[t])} items, "
                         f"verified against the backup {backup})")
    return "; ".join(lines)
