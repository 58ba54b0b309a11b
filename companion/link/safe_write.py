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
   writes the backup again, downloads and compares again (up to ``restore_attempts`` times: a
   lossy link must not end with half a mission); then raises a
   :class:`~companion.errors.LinkError` that says exactly what is now on the vehicle (a
   read-back equal to the backup is verified, whatever the vehicle answered to the write);
4. cancelled during 2 (SIGINT/SIGTERM, :mod:`companion.link.signals`; ``companion serve``'s
   stop) does 3 all the same and raises :class:`~companion.errors.Interrupted` saying what the
   vehicle holds (``verified``: its previous lists, read back); cancelled again during that
   restore, it stops and says what is known.

:func:`safe_write_ahead` is the same safe write for the items *ahead of the current one* of a
mission being flown (in-flight smoothing, the replanner): it never writes the items before
``start``, refuses (:class:`NotAhead`, nothing written) when the vehicle's current item is at or
past ``start`` or its items before ``start`` are not the ones the new mission keeps, and writes

- on ArduPilot with ``MISSION_WRITE_PARTIAL_LIST``: a partial write replaces items in place and
  can append one item (``end`` = count), so a longer mission first gets its extra items
  appended one at a time at their final seqs (each a one-item partial write; until the last
  write the vehicle holds its old mission followed by the new mission's last items, which it
  reaches only after flying all of the old rest), then one partial write of ``start`` to the
  end, and read back *ranged*: the count, then only the items from ``start`` on (a partial
  write reaches no item before ``start``; those were read, and checked against the new
  mission, in the backup download just before the write). A shorter mission cannot be
  written partially: it is uploaded whole (the items before ``start`` as they are; ArduPilot
  keeps the current index through a whole upload) and read back whole;
- where partial writes are missing (PX4): uploaded whole, then ``MISSION_SET_CURRENT`` to the
  item that was current, which such an autopilot does not keep through an upload.

If the vehicle moved onto a rewritten item while the write went on (it may have loaded the old
item from storage), that item is made current again (``MISSION_SET_CURRENT``), which makes
ArduPilot load what is stored now (autopilot-facts.md, "Rewriting a mission in flight"). The
restore after a failure, or after a cancellation during the write (as in 4), is the same kind
of write of the backup's items.

Every transfer runs through :func:`retrying`: one that ends for the link's sake (no answer
after the spec's per-message retries) or because the vehicle cancelled, denied or garbled it is
started again, up to ``attempts`` times (a download from the items it had read).
"""

from __future__ import annotations

import asyncio
import os
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, replace
from pathlib import Path

from companion.autopilot.storage import (
    Dialect,
    mismatches,
    normalised_items,
    refusal,
    upload_form,
)
from companion.errors import InputError, Interrupted, LinkError
from companion.link.signals import handled
from companion.mission.formats import write_items_json
from companion.mission.model import Mission, MissionItem, MissionSet, MissionType
from companion.mission.protocol import (
    Download,
    Outcome,
    PartialWrite,
    Result,
    SetCurrentItem,
    Upload,
    Work,
)

Runner = Callable[[Work], Awaitable[Outcome]]

#: Transfer results worth starting the whole transfer again for. ``VEHICLE_ERROR`` included:
#: ArduPilot answers ``ERROR`` to every item of an upload it no longer runs (it rebooted, or
#: cancelled the upload), so a real reboot mid-upload ends the transfer that way.
RETRYABLE = frozenset({Result.TIMEOUT, Result.CANCELLED, Result.DENIED, Result.PROTOCOL_ERROR,
                       Result.VEHICLE_ERROR, Result.LINK_LOST})


#: ranged runs in a row that read nothing new before :func:`retrying` reads whole lists
NOWHERE_RUNS = 2


def retrying(run: Runner, attempts: int = 5) -> Runner:
    """``run``, with every transfer that ends in a :data:`RETRYABLE` result started again, up
    to ``attempts`` runs in all. The outcome of the last run is returned.

    A download started again goes on from the items the runs before it read (a ranged read:
    the count is asked again, then only the items after those), so on a lossy link every run
    adds to the mission instead of each one needing a clean pass over all of it. A vehicle
    that does not answer a request out of order (MAVSDK's mission server, in
    tests/test_protocol_mavsdk.py; ArduPilot answers any) shows as ranged runs that read
    nothing new: after :data:`NOWHERE_RUNS` of them in a row the runs read the whole list as
    asked. (After one: at 30 % loss a ranged run's count or first item is lost six times over
    in ~3.5 % of runs, and every run after it then needed a clean pass over a 194-item upload,
    ~3 % of runs: the read-back of sitl_tests' lossy sync failed that way.)"""
    if attempts < 1:
        raise ValueError(f"attempts must be ≥ 1, got {attempts}")

    async def run_with_retries(work: Work) -> Outcome:
        asked, resume, nowhere = work, isinstance(work, Download), 0
        out = await run(work)
        for _ in range(attempts - 1):
            if out.ok or out.result not in RETRYABLE:
                break
            if resume:
                assert isinstance(work, Download)
                if len(out.read) > len(work.known):
                    work, nowhere = replace(work, known=out.read), 0
                elif work is not asked:  # a ranged run that got nowhere
                    nowhere += 1
                    if nowhere >= NOWHERE_RUNS:
                        resume, work = False, asked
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


async def _download(run: Runner, t: MissionType, note: str = "",
                    known: tuple[MissionItem, ...] = ()) -> Mission:
    out = await run(Download(t, known=known))
    if not out.ok or out.mission is None:
        raise LinkError(f"cannot read the vehicle's {_name(t)}{note}: {out}")
    return out.mission


@dataclass(frozen=True, slots=True)
class Written:
    """One write and its read-back: the problems found (empty: verified), what was read back,
    and how it was written."""

    problems: tuple[str, ...]
    back: Mission | None
    method: str = "whole"          #: "whole" (MISSION_COUNT) or "partial"
    sent: int = 0                  #: items sent
    reloaded: int | None = None    #: the item made current again after the write
    exact: bool = False            #: what was read back is what was sent (whatever the answer)


#: Writes ``target`` (the vehicle has ``have`` items now, ``None``: not known) and reads back.
Writer = Callable[[Mission, int | None], Awaitable[Written]]


async def _read_back(run: Runner, sent: Mission, dialect: Dialect, problems: list[str],
                     how: Written, kept: tuple[MissionItem, ...] = ()) -> Written:
    """Download and compare with ``sent``: ``how`` with the problems (the write's first) and
    what was read back. ``kept``: the vehicle's items before the first one written, as read
    just before the write (the write left them as they were): a ranged read of the count and
    the items from there on."""
    try:
        back = await _download(run, sent.mission_type, known=kept)
    except LinkError as e:
        return replace(how, problems=(*problems, str(e)))
    diffs = mismatches(sent, back, dialect)
    if diffs and not problems:  # it said ACCEPTED
        diffs[0] = (f"the vehicle accepted the upload but holds something else (the vehicle's "
                    f"fault): {diffs[0]}")
    return replace(how, problems=(*problems, *diffs), back=back, exact=not diffs)


def _whole_writer(run: Runner, dialect: Dialect) -> Writer:
    """Upload (in the form the vehicle keeps exactly: a downloaded mission, e.g. the backup,
    comes back as it was) and read back."""
    async def write(mission: Mission, have: int | None) -> Written:
        sent = upload_form(mission, dialect)
        up = await run(Upload(sent))
        return await _read_back(run, sent, dialect, [] if up.ok else [f"upload: {up}"],
                                Written((), None, "whole", len(sent)))
    return write


def _refuse_early(missions: list[Mission], dialect: Dialect) -> None:
    for m in missions:
        refused = refusal(m, dialect)
        if refused is not None:
            raise InputError(f"{refused}; nothing was written to the vehicle",
                             field=f"{_name(m.mission_type)}[{refused.seq}]")


async def _backup(run: Runner, types: tuple[MissionType, ...], state: Path,
                  label: str) -> tuple[dict[MissionType, Mission], Path]:
    """Download ``types`` and save them (atomically) in ``state/backups``."""
    old = {t: await _download(run, t, " (nothing was written to it)") for t in types}
    backup_set = MissionSet(*(old.get(t, Mission(mission_type=t)) for t in MissionType))
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
    path = write_items_json(
        backup_set, state / "backups" / f"{label}-{stamp}-{time.time_ns() % 10**9:09d}.json",
        private=True, saved_utc=stamp, lists=[_name(t) for t in types])
    return old, path


class Changed(LinkError):
    """The vehicle's mission is no longer the one the new one was planned from (another system
    wrote it meanwhile, e.g. a ground station's upload on another link, which a same-length
    upload would not show): refused before anything was written. Plan again from what it has
    now."""


def _check_unchanged(planned_from: Mission | None, now: Mission, dialect: Dialect) -> None:
    """Raise :class:`Changed` unless the backup just read (``now``) is ``planned_from``, a
    download itself (compared as it is, home aside: the vehicle's own)."""
    if planned_from is None:
        return
    diffs = mismatches(planned_from, now, dialect, stored=True)
    if diffs:
        raise Changed(f"the vehicle's mission changed after it was read for planning "
                      f"({'; '.join(diffs[:3])}); nothing was written")


async def safe_push(run: Runner, new: MissionSet, *, dialect: Dialect,
                    types: tuple[MissionType, ...] = (MissionType.MISSION,),
                    state_dir: Path | None = None, label: str = "vehicle",
                    attempts: int = 5, restore_attempts: int | None = None,
                    planned_from: Mission | None = None) -> PushReport:
    """Write the lists ``types`` of ``new`` with backup, read-back and restore (see module).

    ``attempts`` runs of every transfer (see :func:`retrying`); ``restore_attempts`` (default
    ``attempts``) uploads of the backup before the vehicle is declared to hold neither mission.
    ``planned_from``: the mission (a download) ``new`` was made from; if the backup shows the
    vehicle holds another one now, :class:`Changed` is raised and nothing is written.
    """
    restore_attempts = attempts if restore_attempts is None else restore_attempts
    if restore_attempts < 1:
        raise ValueError(f"restore_attempts must be ≥ 1, got {restore_attempts}")
    _refuse_early([new.by_type(t) for t in types], dialect)
    run = retrying(run, attempts)
    old, backup = await _backup(run, types, state_dir or default_state_dir(), label)
    if MissionType.MISSION in old:
        _check_unchanged(planned_from, old[MissionType.MISSION], dialect)
    write = _whole_writer(run, dialect)
    written: list[MissionType] = []
    stored: dict[str, Mission] = {}
    for t in types:
        written.append(t)

        def restore() -> Awaitable[Restored]:
            return _restore(run, old, written, write, backup, restore_attempts)

        w = await _write_or_roll_back(write, new.by_type(t), len(old[t]), restore, t, backup)
        if w.problems or w.back is None:
            held = await restore()
            raise LinkError("; ".join([_failure(t, w.problems), *held.lines]))
        stored[_name(t)] = w.back
    normalised = sum(len(normalised_items(new.by_type(t), dialect)) for t in types)
    return PushReport(backup, {_name(t): len(new.by_type(t)) for t in types}, normalised,
                      stored)


# --- the items ahead of the current one ------------------------------------------------------
class NotAhead(LinkError):
    """A write ahead refused before anything was written: the vehicle is at or past its first
    item, or does not have the items before it that the new mission keeps. Plan again from
    what the vehicle has now."""


@dataclass(frozen=True, slots=True)
class AheadReport:
    """A verified write of the items from ``start`` on."""

    backup: Path
    start: int
    method: str                  #: "partial" (MISSION_WRITE_PARTIAL_LIST) or "whole"
    sent: int                    #: items sent (appends included)
    reloaded: int | None         #: the item made current again (MISSION_SET_CURRENT), if any
    current_before: int          #: the vehicle's current item when the write began
    stored: Mission              #: what the vehicle read back (verified)


def _ahead_writer(run: Runner, start: int, current: Callable[[], int | None],
                  dialect: Dialect, partial: bool, flown: int,
                  kept: tuple[MissionItem, ...]) -> Writer:
    """Write the items from ``start`` on (see the module docstring) and read back. An
    autopilot with partial writes (ArduPilot) keeps the current index through a whole upload;
    one without (PX4) is told it again: the furthest item it was seen at, from ``flown`` (the
    current item when the write began) on, since an upload may have reset it meanwhile.

    After partial writes the read-back is ranged: the count, and the items from ``start`` on
    (``kept``, the vehicle's items before ``start`` as its backup read them, stand for the
    rest: no partial write reaches them). After a whole upload every item is read back."""
    assert len(kept) == start
    keeps_current = partial
    furthest = [flown]

    def seen() -> int | None:
        now = current()
        if now is not None:
            furthest[0] = max(furthest[0], now)
        return now

    async def write(target: Mission, have: int | None) -> Written:
        sent = upload_form(target, dialect)
        seen()
        works: list[Work]
        if partial and have is not None and start <= have <= len(sent) and start < len(sent):
            method = "partial"
            works = [PartialWrite(seq, (sent[seq],)) for seq in range(have, len(sent) - 1)]
            works.append(PartialWrite(start, sent.items[start:]))
        else:
            method, works = "whole", [Upload(sent)]
        problems: list[str] = []
        for work in works:
            out = await run(work)
            if not out.ok:
                problems.append(str(out))
                break
        now = seen()
        reload = furthest[0] if method == "whole" and not keeps_current else \
            now if now is not None and now >= start else None
        if not problems and reload is not None:
            out = await run(SetCurrentItem(reload))
            if not out.ok:
                problems.append(f"making item {reload} current again: {out}")
        count = sum(len(w.items) if isinstance(w, PartialWrite) else len(sent) for w in works)
        return await _read_back(run, sent, dialect, problems,
                                Written((), None, method, count, reload),
                                kept if method == "partial" else ())
    return write


def _check_ahead(old: Mission, new: Mission, start: int, current: int | None,
                 dialect: Dialect) -> None:
    if current is None:
        raise NotAhead("the vehicle's current item is not known (no MISSION_CURRENT heard); "
                       "nothing was written")
    if current >= start:
        raise NotAhead(f"the vehicle is at item {current}, not before item {start} (the first "
                       "to rewrite); nothing was written")
    if len(old) < start:
        raise NotAhead(f"the vehicle has {len(old)} items, fewer than the {start} the new "
                       "mission keeps; nothing was written")
    diffs = mismatches(upload_form(Mission(new.items[:start]), dialect),
                       Mission(old.items[:start]), dialect)
    if diffs:
        raise NotAhead(f"the vehicle's items before item {start} are not those the new mission "
                       f"keeps ({'; '.join(diffs[:3])}); nothing was written")


async def safe_write_ahead(run: Runner, new: Mission, *, start: int,
                           current: Callable[[], int | None], dialect: Dialect,
                           partial: bool | None = None, state_dir: Path | None = None,
                           label: str = "vehicle", attempts: int = 5,
                           restore_attempts: int | None = None,
                           planned_from: Mission | None = None) -> AheadReport:
    """Make the vehicle's mission ``new`` by writing only its items from ``start`` on, safely
    (see the module docstring): ``new``'s items before ``start`` must be the vehicle's, and the
    vehicle's current item (``current()``, e.g. the latest ``MISSION_CURRENT.seq``) before
    ``start``. ``partial``: use ``MISSION_WRITE_PARTIAL_LIST`` (default: on ArduPilot).

    Raises :class:`NotAhead` or :class:`Changed` (``planned_from`` given, and the vehicle
    holds another mission now: as in :func:`safe_push`; nothing written),
    :class:`~companion.errors.InputError` for an item the vehicle would refuse (nothing read
    or written), or
    :class:`~companion.errors.LinkError` saying what the vehicle has after a failed write and
    its restore.
    """
    restore_attempts = attempts if restore_attempts is None else restore_attempts
    if restore_attempts < 1:
        raise ValueError(f"restore_attempts must be ≥ 1, got {restore_attempts}")
    if not 1 <= start < len(new):
        raise ValueError(f"start must be in 1..{len(new) - 1} (items to write), got {start}")
    if new.mission_type != MissionType.MISSION:
        raise ValueError("only a mission has a current item")
    _refuse_early([new], dialect)
    run = retrying(run, attempts)
    old_lists, backup = await _backup(run, (MissionType.MISSION,),
                                      state_dir or default_state_dir(), label)
    old = old_lists[MissionType.MISSION]
    _check_unchanged(planned_from, old, dialect)
    current_before = current()
    _check_ahead(old, new, start, current_before, dialect)
    assert current_before is not None
    write = _ahead_writer(run, start, current, dialect,
                          dialect is Dialect.ARDUPILOT if partial is None else partial,
                          current_before, old.items[:start])

    def restore() -> Awaitable[Restored]:
        return _restore(run, old_lists, [MissionType.MISSION], write, backup, restore_attempts)

    w = await _write_or_roll_back(write, new, len(old), restore, MissionType.MISSION, backup)
    if w.problems or w.back is None:
        held = await restore()
        raise LinkError("; ".join([_failure(MissionType.MISSION, w.problems), *held.lines]))
    return AheadReport(backup, start, w.method, w.sent, w.reloaded, current_before, w.back)


async def _write_or_roll_back(write: Writer, target: Mission, have: int | None,
                             restore: Callable[[], Awaitable[Restored]], t: MissionType,
                             backup: Path) -> Written:
    """``write(target, have)``; cancelled during it (a signal), the backup is restored and
    verified all the same and :class:`~companion.errors.Interrupted` says what the vehicle
    holds. Cancelled again during that restore, it stops and says what is known."""
    try:
        return await write(target, have)
    except asyncio.CancelledError:
        pass
    task = asyncio.current_task()
    assert task is not None
    handled(task)
    try:
        held = await restore()
    except asyncio.CancelledError:
        handled(task)
        raise Interrupted(
            f"during the write of the {_name(t)}, and again during the restore, which "
            f"stopped: the vehicle's {_name(t)} is NOT known to be either mission; do not "
            f"fly it. Backup: {backup} (push it again with: companion push {backup} "
            "--connect URL)", verified=False) from None
    raise Interrupted(f"during the write of the {_name(t)}: " + "; ".join(held.lines),
                      verified=held.verified) from None


def _failure(failed: MissionType, problems: tuple[str, ...]) -> str:
    shown = "; ".join(problems[:5]) + (f"; … {len(problems) - 5} more" if len(problems) > 5
                                        else "")
    return f"writing the {_name(failed)} failed or did not read back exactly: {shown}"


@dataclass(frozen=True, slots=True)
class Restored:
    """What a restore found: per list, what the vehicle holds now; whether every list is
    verified (its previous contents, read back)."""

    lines: list[str]
    verified: bool


async def _restore(run: Runner, old: dict[MissionType, Mission], written: list[MissionType],
                   write: Writer, backup: Path, attempts: int) -> Restored:
    """Put back every list of ``written`` that is not still exactly its backup (see
    :class:`Restored`)."""
    lines = []
    verified = True
    for t in written:
        try:
            now: Mission | None = await _download(run, t)
        except LinkError:
            now = None
        if now is not None and not mismatches(old[t], now, Dialect.EXACT):
            # e.g. NO_SPACE or DENIED before anything was stored
            lines.append(f"the vehicle still has its previous {_name(t)}, unchanged "
                         f"({len(old[t])} items, verified against the backup {backup})")
            continue
        have = None if now is None else len(now)
        for _ in range(attempts):
            w = await write(old[t], have)
            if not w.problems or w.exact:
                break
            have = None if w.back is None else len(w.back)
        if w.problems and not w.exact:
            verified = False
            lines.append(
                f"RESTORING the previous {_name(t)} FAILED too "
                f"({'; '.join(w.problems[:3])}): the vehicle's {_name(t)} is now NOT "
                f"known to be either mission; do not fly it. Backup: {backup} "
                f"(push it again with: companion push {backup} --connect URL)")
        else:
            lines.append(f"the vehicle has its previous {_name(t)} back ({len(old[t])} items, "
                         f"verified against the backup {backup})")
    return Restored(lines, verified)
