"""Safe writes against the scripted ArduPilot vehicle: backup, verify, restore, tell."""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from companion.autopilot.storage import (
    LOCATION_COMMANDS,
    Dialect,
    mismatches,
    stored_z,
    upload_form,
)
from companion.errors import Interrupted, LinkError
from companion.link.safe_write import safe_push
from companion.mission.formats import read_file, read_plan
from companion.mission.messages import Ack, Count, Item, MissionResult
from companion.mission.model import Mission, MissionSet, MissionType, f32
from companion.mission.protocol import Outcome, Result, Transfer, Upload, Work
from companion.sim.ardupilot_mission import ArduPilotMissionVehicle
from companion.sim.channel import SimulatedChannel

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
SURVEY = read_plan(MISSIONS / "survey.plan")


class CutVehicle(ArduPilotMissionVehicle):
    """An ArduPilot whose link dies after ``cut_at`` items of the next upload and comes back
    once the vehicle has given up on that upload (8 s without items)."""

    cut_at: int | None = None

    def receive(self, msg, sender, now):
        if self.cut_at is not None and isinstance(msg, Item) and msg.item.seq >= self.cut_at:
            return []
        return super().receive(msg, sender, now)

    def handle_timeout(self, now):
        out = super().handle_timeout(now)
        if any(o.message == Ack(MissionResult.OPERATION_CANCELLED) for o in out):
            self.cut_at = None
        return out


def setup(old: Mission) -> tuple[CutVehicle, SimulatedChannel]:
    home = old[0]
    v = CutVehicle(home)
    v.booted_at_s = -100.0
    ch = SimulatedChannel(v)
    assert ch.run(Transfer(Upload(old))).ok
    return v, ch


def runner(ch: SimulatedChannel):
    async def run(work: Work) -> Outcome:
        return ch.run(Transfer(work))
    return run


def old_mission() -> Mission:
    m = SURVEY.mission
    return Mission(m.items[:6])


def test_push_verifies_and_keeps_a_backup(tmp_path: Path) -> None:
    v, ch = setup(old_mission())
    before = v.stored()
    report = asyncio.run(safe_push(runner(ch), SURVEY, dialect=Dialect.ARDUPILOT,
                                   types=tuple(MissionType), state_dir=tmp_path))
    assert report.written == {"mission": 16, "fence": 5, "rally": 2}
    backup = read_file(report.backup)
    assert backup.mission == before
    assert report.backup.parent == tmp_path / "backups"
    stored = v.stored()
    assert stored != before and len(stored) == 16
    fence = v.stored(MissionType.FENCE)
    assert len(fence) == len(SURVEY.fence) and fence.items != SURVEY.fence.items  # frame 0, …
    assert mismatches(SURVEY.fence, fence, Dialect.ARDUPILOT) == []
    assert report.normalised > 0  # NAV_WAYPOINT yaw NaN is stored as 0 by ArduPilot


def test_upload_interrupted_half_way_ends_with_the_backup_verified(tmp_path: Path) -> None:
    old = old_mission()
    v, ch = setup(old)
    before = v.stored()
    v.cut_at = 8
    with pytest.raises(LinkError) as e:  # one attempt: the failed upload is not retried
        asyncio.run(safe_push(runner(ch), SURVEY, dialect=Dialect.ARDUPILOT, state_dir=tmp_path,
                              attempts=1))
    msg = str(e.value)
    assert "the vehicle has its previous mission back (6 items, verified" in msg
    assert e.value.exit_code != 0
    assert v.stored() == before


def test_a_restore_puts_back_every_centimetre(tmp_path: Path) -> None:
    """ArduPlane keeps whole centimetres, and about one in five does not survive being uploaded
    again as downloaded (float32(cm) * 0.01f * 100.0f truncates to cm − 1): the restore sends
    the backup so that the vehicle keeps it exactly."""
    v, ch = setup(old_mission())
    cm = next(c for c in range(10000, 20000) if stored_z(f32(c * f32(0.01))) != f32(c * f32(0.01)))
    stored = v.lists[MissionType.MISSION]
    k = next(i for i, it in enumerate(stored) if i and it.command in LOCATION_COMMANDS)
    stored[k] = replace(stored[k], z=f32(cm * f32(0.01)))  # as some ground station left it
    before = v.stored()
    v.cut_at = 8
    with pytest.raises(LinkError, match="previous mission back"):
        asyncio.run(safe_push(runner(ch), SURVEY, dialect=Dialect.ARDUPILOT, state_dir=tmp_path,
                              attempts=1))
    assert v.stored() == before


def test_an_interrupted_upload_is_started_again_and_verified(tmp_path: Path) -> None:
    v, ch = setup(old_mission())
    v.cut_at = 8  # the link comes back once the vehicle has cancelled the stalled upload
    report = asyncio.run(safe_push(runner(ch), SURVEY, dialect=Dialect.ARDUPILOT,
                                   state_dir=tmp_path))
    assert report.written["mission"] == len(SURVEY.mission)
    assert mismatches(SURVEY.mission, v.stored(), Dialect.ARDUPILOT) == []


def test_a_reboot_mid_upload_is_answered_with_error_and_the_upload_started_again(
        tmp_path: Path) -> None:
    """As ArduPlane SITL does (sitl_tests/real): the vehicle reboots after item 8 of the
    upload, is up again at once and answers the next item with MISSION_ACK ERROR."""
    v, ch = setup(old_mission())
    real = v.receive
    answers = []

    def rebooting(msg, sender, now):
        if isinstance(msg, Item) and msg.item.seq == 8 and not answers:
            v.reboot(now - 100.0)  # booted long enough ago that storage is ready
            answers.append(real(msg, sender, now))
            return answers[-1]
        return real(msg, sender, now)

    v.receive = rebooting
    report = asyncio.run(safe_push(runner(ch), MissionSet(SURVEY.mission),
                                   dialect=Dialect.ARDUPILOT, state_dir=tmp_path))
    assert [o.message for o in answers[0]] == [Ack(MissionResult.ERROR)]
    assert report.written["mission"] == len(SURVEY.mission)
    assert mismatches(SURVEY.mission, v.stored(), Dialect.ARDUPILOT) == []


def test_restore_failure_says_the_mission_is_unknown(tmp_path: Path) -> None:
    # not a prefix of the new mission: what the truncating COUNT leaves is not the backup
    v, ch = setup(Mission(tuple(replace(it, z=it.z + 10.0) if it.seq else it
                                for it in old_mission())))
    before = v.stored()

    async def run(work: Work) -> Outcome:
        if isinstance(work, Upload) and work.mission == before:
            v.cut_at = 1  # the restore is cut too, after home
        return ch.run(Transfer(work))

    v.cut_at = 8
    with pytest.raises(LinkError) as e:
        asyncio.run(safe_push(run, SURVEY, dialect=Dialect.ARDUPILOT, state_dir=tmp_path,
                              attempts=1))
    assert "RESTORING the previous mission FAILED" in str(e.value)
    assert "do not fly it" in str(e.value) and "companion push" in str(e.value)
    assert v.stored() != before  # what it says is true


def test_a_restore_cut_short_that_reads_back_as_the_backup_is_verified(tmp_path: Path) -> None:
    """fuzz-repro ``ack-mid``: the restore upload ends without an accept, but what the vehicle
    then holds is exactly the backup: that is verified, not a false "restore FAILED"."""
    v, ch = setup(old_mission())
    before = v.stored()

    async def run(work: Work) -> Outcome:
        if isinstance(work, Upload) and work.mission == before:
            v.cut_at = 2  # the restore is cut after item 1: the rest still reads as before
        return ch.run(Transfer(work))

    v.cut_at = 8
    with pytest.raises(LinkError) as e:
        asyncio.run(safe_push(run, SURVEY, dialect=Dialect.ARDUPILOT, state_dir=tmp_path,
                              attempts=1))
    assert v.stored() == before
    assert "the vehicle has its previous mission back (6 items, verified" in str(e.value)
    assert "FAILED" not in str(e.value)


def corrupt_first_write(v: ArduPilotMissionVehicle, starts: type, seq: int) -> None:
    """``v`` stores item ``seq`` of its first write (begun by a ``starts`` message: Count for
    an upload, WritePartialList for a partial write) 1 m higher than it was sent (a bit
    flipped in storage); the later writes (the restore) as sent."""
    real = v.receive
    writes = []

    def corrupting(msg, sender, now):
        if isinstance(msg, starts):
            writes.append(msg)
        if isinstance(msg, Item) and msg.item.seq == seq and len(writes) == 1:
            msg = Item(replace(msg.item, z=msg.item.z + 1.0))
        return real(msg, sender, now)

    v.receive = corrupting


def test_a_vehicle_that_changes_an_item_is_caught_and_restored(tmp_path: Path) -> None:
    v, ch = setup(old_mission())
    corrupt_first_write(v, Count, 3)
    before = v.stored()
    with pytest.raises(LinkError, match=r"item 3: z .* != .*previous mission back"):
        asyncio.run(safe_push(runner(ch), MissionSet(SURVEY.mission), dialect=Dialect.ARDUPILOT,
                              state_dir=tmp_path))
    assert v.stored() == before


def test_cannot_read_the_vehicle_means_nothing_is_written(tmp_path: Path) -> None:
    async def dead(work: Work) -> Outcome:
        return Outcome(work, Result.TIMEOUT, "no answer")

    with pytest.raises(LinkError, match="cannot read the vehicle's mission"):
        asyncio.run(safe_push(dead, SURVEY, dialect=Dialect.ARDUPILOT, state_dir=tmp_path))
    assert not (tmp_path / "backups").exists()


def interrupted(write: Coroutine[Any, Any, Any], signals: int) -> Interrupted:
    """Run ``write`` and cancel it ``signals`` times, 50 ms apart (a SIGINT, then a second
    one): the Interrupted it ends with."""

    async def go() -> Interrupted:
        task = asyncio.create_task(write)
        for _ in range(signals):
            await asyncio.sleep(0.05)
            task.cancel()
        with pytest.raises(Interrupted) as e:
            await task
        return e.value

    return asyncio.run(go())


def _interrupting(ch: SimulatedChannel, new: Mission, hang_restore: bool):
    """A runner whose upload of ``new`` hangs half-way (what a signal interrupts), and whose
    upload of anything else hangs too when ``hang_restore``."""
    async def run(work: Work) -> Outcome:
        if isinstance(work, Upload) and (work.mission == new or hang_restore):
            half = Upload(Mission(work.mission.items[:len(work.mission) // 2]))
            ch.run(Transfer(half))  # half of it is stored, as ArduPilot does
            await asyncio.sleep(3600)
        return ch.run(Transfer(work))
    return run


@pytest.mark.parametrize("signals", [1, 2])
def test_a_signal_during_the_write_restores_and_a_second_stops_the_restore(
        tmp_path: Path, signals: int) -> None:
    v, ch = setup(old_mission())
    before = v.stored()
    new = upload_form(SURVEY.mission, Dialect.ARDUPILOT)

    e = interrupted(safe_push(_interrupting(ch, new, signals == 2), SURVEY,
                              dialect=Dialect.ARDUPILOT, state_dir=tmp_path), signals)
    said = str(e)
    assert e.verified is (signals == 1)
    if signals == 1:
        assert said.startswith("during the write of the mission: the vehicle has its previous "
                               "mission back (6 items, verified against the backup")
        assert v.stored() == before
    else:
        assert said.startswith("during the write of the mission, and again during the "
                               "restore, which stopped: the vehicle's mission is NOT known")
        assert v.stored() != before  # true: half of the restore, over half of the new one


def test_a_mission_that_changed_since_it_was_planned_is_not_overwritten(tmp_path: Path) -> None:
    """``planned_from``: the backup shows another mission (a same-length upload by someone
    else): ``Changed``, nothing written; the same mission goes through."""
    from companion.link.safe_write import Changed

    v, ch = setup(old_mission())
    planned_from = v.stored()
    stored = v.lists[MissionType.MISSION]
    stored[3] = replace(stored[3], x=stored[3].x + 500)  # someone else's upload meanwhile
    now = v.stored()
    with pytest.raises(Changed, match="item 3: x"):
        asyncio.run(safe_push(runner(ch), SURVEY, dialect=Dialect.ARDUPILOT,
                              state_dir=tmp_path, planned_from=planned_from))
    assert v.stored() == now
    report = asyncio.run(safe_push(runner(ch), SURVEY, dialect=Dialect.ARDUPILOT,
                                   state_dir=tmp_path, planned_from=now))
    assert report.written == {"mission": 16}
