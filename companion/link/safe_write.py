"""Safe writes: never leave a vehicle with a mission nobody meant, and say what it has.

ArduPilot stores uploads in place as items arrive (docs/autopilots.md), so a failed upload can
leave half a mission. :func:`safe_push` therefore, for every list it writes:

0. refuses (:class:`~companion.errors.InputError`, exit 2) a list with an item the vehicle
   would refuse, naming the item and its command, before anything is read or written;
1. downloads what the vehicle has and saves it as a backup (atomic write in the state
   directory) before anything is written;
2. uploads the new list, downloads it again and compares item by item (allowing only the
   vehicle's documented normalisations, :mod:`companion.autopilot.storage`);
3. on any failure or mismatch reads the list again and, unless it is still exactly the backup,
   uploads the backup, downloads and compares again (up to ``restore_attempts`` times: a
   lossy link must not end with half a mission); then raises a
   :class:`~companion.errors.LinkError` that says exactly what is now on the vehicle;
4. cancelled during 2 (SIGINT/SIGTERM, :mod:`companion.link.signals`) does 3 all the same and
   raises :class:`~companion.errors.Interrupted` saying what the vehicle holds; cancelled again
   during that restore, it stops and says what is known.

Every transfer runs through :func:`retrying`: one that ends for the link's sake (no answer
after the spec's per-message retries) or because the vehicle cancelled, denied or garbled it is
started again from the beginning, up to ``attempts`` times.
"""

from __future__ import annotations

import asyncio
import os
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

from companion.autopilot.storage import (
    Dialect,
    mismatches,
    normalised_items,
    refusal,
    upload_form,
)
from companion.errors import InputError, Interrupted, LinkError
from companion.mission.formats import write_items_json
from companion.mission.model import Mission, MissionSet, MissionType
from companion.mission.protocol import Download, Outcome, Result, Upload, Work

Runner = Callable[[Work], Awaitable[Outcome]]

#: Transfer results worth starting the whole transfer again for. ``VEHICLE_ERROR`` included:
#: ArduPilot answers ``ERROR`` to every item of an upload it no longer runs (it rebooted, or
#: cancelled the upload), so a real reboot mid-upload ends the transfer that way.
RETRYABLE = frozenset({Result.TIMEOUT, Result.CANCELLED, Result.DENIED, Result.PROTOCOL_ERROR,
                       Result.VEHICLE_ERROR, Result.LINK_LOST})


def retrying(run: Runner, attempts: int = 5) -> Runner:
    """``run``, with every transfer that ends in a :data:`RETRYABLE` result started again, up
    to ``attempts`` runs in all. The outcome of the last run is returned."""
    if attempts < 1:
        raise ValueError(f"attempts must be ≥ 1, got {attempts}")

    async def run_with_retries(work: Work) -> Outcome:
        out = await run(work)
        for _ in range(attempts - 1):
            if out.ok or out.result not in RETRYABLE:
                break
            out = await run(work)
        return out

    return run_with_retries


def default_state_dir() -> Path:
    """``$COMPANION_STATE_DIR``, else ``$XDG_STATE_HOME/companion``, else
    ``~/.local/state/companion``."""
    if os.environ.get("COMPANION_STATE_DIR"):
        return Path(os.environ["COMPANION_STATE_DIR"])
    base = os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state"
    return Path(base) / "companion"


@dataclass(frozen=True, slots=True)
class PushReport:
    """A verified push: the backup's path and, per list written, the item count and what the
    vehicle read back (verified against what was sent)."""

    backup: Path
    written: dict[str, int]
    normalised: int  #: items the vehicle stores in its own documented form (not as sent)
    stored: dict[str, Mission]


def _name(t: MissionType) -> str:
    return t.name.lower()


async def _download(run: Runner, t: MissionType, note: str = "") -> Mission:
    out = await run(Download(t))
    if not out.ok or out.mission is None:
        raise LinkError(f"cannot read the vehicle's {_name(t)}{note}: {out}")
    return out.mission


async def _write_and_verify(run: Runner, mission: Mission,
                            dialect: Dialect) -> tuple[list[str], Mission | None]:
    """Upload (in the form the vehicle keeps exactly: a downloaded mission, e.g. the backup,
    comes back as it was) and read back; the problems found (empty: verified) and what was
    read back."""
    sent = upload_form(mission, dialect)
    up = await run(Upload(sent))
    try:
        back = await _download(run, mission.mission_type)
    except LinkError as e:
        return ([f"upload: {up}", str(e)] if not up.ok else [str(e)]), None
    diffs = mismatches(sent, back, dialect)
    if not up.ok:
        return [str(up), *diffs], back
    if diffs:  # it said ACCEPTED
        return [f"the vehicle accepted the upload but holds something else (the vehicle's "
                f"fault): {diffs[0]}", *diffs[1:]], back
    return diffs, back


async def safe_push(run: Runner, new: MissionSet, *, dialect: Dialect,
                    types: tuple[MissionType, ...] = (MissionType.MISSION,),
                    state_dir: Path | None = None, label: str = "vehicle",
                    attempts: int = 5, restore_attempts: int | None = None) -> PushReport:
    """Write the lists ``types`` of ``new`` with backup, read-back and restore (see module).

    ``attempts`` runs of every transfer (see :func:`retrying`); ``restore_attempts`` (default
    ``attempts``) uploads of the backup before the vehicle is declared to hold neither mission.
    """
    restore_attempts = attempts if restore_attempts is None else restore_attempts
    if restore_attempts < 1:
        raise ValueError(f"restore_attempts must be ≥ 1, got {restore_attempts}")
    for t in types:
        refused = refusal(new.by_type(t), dialect)
        if refused is not None:
            raise InputError(f"{refused}; nothing was written to the vehicle",
                             field=f"{_name(t)}[{refused.seq}]")
    state = state_dir or default_state_dir()
    run = retrying(run, attempts)
    old = {t: await _download(run, t, " (nothing was written to it)") for t in types}
    backup_set = MissionSet(*(old.get(t, Mission(mission_type=t)) for t in MissionType))
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
    backup = write_items_json(
        backup_set, state / "backups" / f"{label}-{stamp}-{time.time_ns() % 10**9:09d}.json",
        private=True, saved_utc=stamp, lists=[_name(t) for t in types])
    written: list[MissionType] = []
    stored: dict[str, Mission] = {}
    for t in types:
        written.append(t)
        try:
            problems, back = await _write_and_verify(run, new.by_type(t), dialect)
        except asyncio.CancelledError:
            raise Interrupted(await _restore_interrupted(
                run, old, written, dialect, backup, t, restore_attempts)) from None
        if problems or back is None:
            held = await _restore(run, old, written, dialect, backup, restore_attempts)
            raise LinkError("; ".join([_failure(t, problems), *held]))
        stored[_name(t)] = back
    normalised = sum(len(normalised_items(new.by_type(t), dialect)) for t in types)
    return PushReport(backup, {_name(t): len(new.by_type(t)) for t in types}, normalised,
                      stored)


async def _restore_interrupted(run: Runner, old: dict[MissionType, Mission],
                               written: list[MissionType], dialect: Dialect, backup: Path,
                               failed: MissionType, attempts: int) -> str:
    """The restore after a signal during the write of ``failed``; a second signal stops it."""
    task = asyncio.current_task()
    assert task is not None
    task.uncancel()
    try:
        held = await _restore(run, old, written, dialect, backup, attempts)
    except asyncio.CancelledError:
        task.uncancel()
        return (f"during the write of the {_name(failed)}, and again during the restore, "
                f"which stopped: the vehicle's {_name(failed)} is NOT known to be either "
                f"mission; do not fly it. Backup: {backup} (push it again with: companion "
                f"push {backup} --connect URL)")
    return f"during the write of the {_name(failed)}: " + "; ".join(held)


def _failure(failed: MissionType, problems: list[str]) -> str:
    shown = "; ".join(problems[:5]) + (f"; … {len(problems) - 5} more" if len(problems) > 5
                                        else "")
    return f"writing the {_name(failed)} failed or did not read back exactly: {shown}"


async def _restore(run: Runner, old: dict[MissionType, Mission], written: list[MissionType],
                   dialect: Dialect, backup: Path, attempts: int) -> list[str]:
    """Put back every list of ``written`` that is not still exactly its backup; per list, what
    the vehicle holds now. A list read back equal to its backup is verified, even when the
    vehicle's answer to the restore upload was not an accept."""
    lines = []
    for t in written:
        try:
            unchanged = not mismatches(old[t], await _download(run, t), Dialect.EXACT)
        except LinkError:
            unchanged = False
        if unchanged:  # e.g. NO_SPACE or DENIED before anything was stored
            lines.append(f"the vehicle still has its previous {_name(t)}, unchanged "
                         f"({len(old[t])} items, verified against the backup {backup})")
            continue
        sent = upload_form(old[t], dialect)
        for _ in range(attempts):
            restore_problems, back = await _write_and_verify(run, old[t], dialect)
            if back is not None and not mismatches(sent, back, dialect):
                restore_problems = []
            if not restore_problems:
                break
        if restore_problems:
            lines.append(
                f"RESTORING the previous {_name(t)} FAILED too "
                f"({'; '.join(restore_problems[:3])}): the vehicle's {_name(t)} is now NOT "
                f"known to be either mission; do not fly it. Backup: {backup} "
                f"(push it again with: companion push {backup} --connect URL)")
        else:
            lines.append(f"the vehicle has its previous {_name(t)} back ({len(old[t])} items, "
                         f"verified against the backup {backup})")
    return lines
