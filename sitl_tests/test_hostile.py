"""Misbehaving vehicles (issue 9; ``hostile_vehicle.py`` plays them, as its own process):
``companion`` (a separate process, default options unless said) must end within 60 s with the
documented exit status, one line on stderr naming the fault, nothing from the transport on
stdout, and a true statement of what the vehicle holds, checked against the vehicle's own
stored list (its state file), never against what companion says."""

from __future__ import annotations

import json
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from companion.autopilot.storage import Dialect, mismatches
from companion.mission.demo_mission import demo_mission
from companion.mission.formats import write_plan
from companion.mission.model import Mission, MissionItem, MissionSet
from tests.ports import free_tcp_port

from .harness import Finished, Proc, run_companion
from .test_faults import circle_mission

#: every scenario's bound on companion's run (issue 9's acceptance: exit 4 within 60 s)
LIMIT_S = 60.0
NEW = circle_mission(points=9)  # 12 items; the vehicle boots with the demo mission
OLD = len(demo_mission())


class Vehicle:
    """``connect_to``: the vehicle connects to companion's ``tcpin:`` on that port."""

    def __init__(self, run, behaviour: str, *, tcp: bool = False,
                 connect_to: int | None = None):
        self.state = run.directory / "vehicle-state.json"
        url = f"tcp:127.0.0.1:{connect_to}" if connect_to is not None else \
            f"{'tcpin' if tcp else 'udpin'}:127.0.0.1:0"
        self.proc = run.add(Proc("vehicle", [
            sys.executable, "-m", "sitl_tests.hostile_vehicle", behaviour, url,
            str(self.state)], run.directory).start())
        assert self.wait_for("ready ", 40.0), self.proc.logs()
        self.port = int(self.said().split("ready ", 1)[1].split()[0])
        self.url = f"tcpin:127.0.0.1:{connect_to}" if connect_to is not None else \
            f"{'tcp' if tcp else 'udpout'}:127.0.0.1:{self.port}"

    def said(self) -> str:
        return self.proc.out_path.read_text() if self.proc.out_path.exists() else ""

    def wait_for(self, text: str, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if text in self.said():
                return True
            time.sleep(0.05)
        return False

    def stored(self) -> Mission:
        self.proc.stop()
        doc = json.loads(self.state.read_text())
        return Mission(tuple(MissionItem(**d) for d in doc["mission"]))


def holds(expected: Mission, got: Mission) -> bool:
    return not mismatches(expected, got, Dialect.ARDUPILOT)


def companion(run, vehicle: Vehicle, command: str, *extra: str) -> tuple[Finished, float]:
    args = [command]
    if command == "push":
        args.append(str(write_plan(MissionSet(NEW), run.directory / "new.plan")))
    args += ["--connect", vehicle.url, "--state-dir", str(run.directory / "state"), *extra]
    t0 = time.monotonic()
    res = run_companion(run.directory, command, args, timeout_s=LIMIT_S + 30)
    took = time.monotonic() - t0
    print(f"companion {command} ended with exit {res.returncode} after {took:.1f} s")
    return res, took


def one_line(res: Finished) -> str:
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    return lines[0]


def failed(run, vehicle: Vehicle, command: str, *extra: str) -> tuple[Finished, str]:
    """``companion command`` (with ``extra`` options) against ``vehicle`` ends in exit 4
    within the limit with one line on stderr: the result and that line."""
    res, took = companion(run, vehicle, command, *extra)
    assert res.returncode == 4 and took < LIMIT_S, (res.returncode, took)
    return res, one_line(res)


def test_a_vehicle_re_requesting_item_0_for_ever(run) -> None:
    v = Vehicle(run, "endless-request")
    res, line = failed(run, v, "push")
    assert "the vehicle broke the mission protocol (the vehicle's fault)" in line
    assert "asked 21 times for items it already had (item 0 last)" in line
    assert f"the vehicle still has its previous mission, unchanged ({OLD} items, verified" \
        in line
    assert res.stdout == ""
    assert holds(demo_mission(), v.stored())


def test_a_vehicle_that_trickles_is_cut_off_at_the_deadline_and_restored(run) -> None:
    v = Vehicle(run, "trickle")
    res, line = failed(run, v, "push")
    assert "the transfer ran past its deadline (the vehicle's fault): not finished within its " \
        "34 s deadline after the vehicle had asked for" in line
    assert f"the vehicle has its previous mission back ({OLD} items, verified" in line
    assert holds(demo_mission(), v.stored())


def test_a_vehicle_that_stalls_once_gets_the_upload_again_and_verified(run) -> None:
    v = Vehicle(run, "stall")
    res, took = companion(run, v, "push")
    assert res.returncode == 0 and took < LIMIT_S, res.stderr
    assert res.stdout.startswith("pushed and verified 12 mission items") and \
        "to system 1 component 1" in res.stdout
    assert holds(NEW, v.stored())


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_the_write_restores_and_says_so(run, signum, code) -> None:
    v = Vehicle(run, "stall")
    plan = write_plan(MissionSet(NEW), run.directory / "new.plan")
    p = Proc("push", [sys.executable, "-m", "companion.cli", "push", str(plan), "--connect",
                      v.url, "--state-dir", str(run.directory / "state")], run.directory)
    run.add(p.start())
    assert v.wait_for("stall: at item", 30.0), v.proc.logs()
    assert p.popen is not None
    p.popen.send_signal(signum)
    p.popen.wait(LIMIT_S)
    p.stop()
    err = p.err_path.read_text()
    assert p.popen.returncode == code, err
    line = one_line(Finished(code, "", err))
    assert line.startswith(f"companion push: interrupted by {signal.Signals(signum).name} "
                           "during the write of the mission: the vehicle has its previous "
                           f"mission back ({OLD} items, verified against the backup"), line
    assert p.out_path.read_text() == ""
    assert holds(demo_mission(), v.stored())


def serve(run, vehicle: Vehicle) -> Proc:
    """``companion serve`` on ``vehicle`` (default options): on start it smooths the mission
    it finds and uploads it."""
    return run.add(Proc("serve", [
        sys.executable, "-m", "companion.cli", "serve", "--connect", vehicle.url,
        "--state-dir", str(run.directory / "state")], run.directory).start())


def stopped(p: Proc, *steps: tuple[int, Callable[[], bool]]) -> float:
    """Send each step's signal to ``p`` once its condition holds; the seconds from the first
    signal to the exit."""
    assert p.popen is not None
    t0: float | None = None
    end = time.monotonic() + LIMIT_S
    for signum, when in steps:
        while not when():
            assert time.monotonic() < end, p.logs()
            time.sleep(0.02)
        p.popen.send_signal(signum)
        t0 = time.monotonic() if t0 is None else t0
    p.popen.wait(LIMIT_S)
    assert t0 is not None
    took = time.monotonic() - t0
    print(f"companion serve: exit {p.popen.returncode} {took:.2f} s after the first signal")
    return took


@pytest.mark.parametrize(("signum", "name"), [(signal.SIGTERM, "SIGTERM"),
                                              (signal.SIGINT, "SIGINT")])
def test_stopping_serve_during_its_write_rolls_back_verified_and_exits_0(run, signum,
                                                                         name) -> None:
    """Issue 9 inside ``companion serve`` and issue 12's systemd stop: a signal while the
    daemon's upload hangs (the vehicle stopped asking half-way) gives it 1.2 s, then the
    previous mission is written back and verified, the log and status say so, exit 0."""
    v = Vehicle(run, "stall")
    d = serve(run, v)
    assert v.wait_for("stall: at item", LIMIT_S), d.logs()
    stopped(d, (signum, lambda: True))
    assert d.popen is not None and d.popen.returncode == 0, d.logs()
    log = d.err_path.read_text()
    assert f"stopped by {name} during the write of the mission: the vehicle has its previous " \
        f"mission back ({OLD} items, verified against the backup" in log, log[-3000:]
    status = json.loads((run.directory / "state" / "status.json").read_text())
    assert status["last_decision"]["action"] == "interrupted", status
    assert status["link_state"] == "stopped"
    assert not (run.directory / "state" / "synced" / "sys1-pending.json").exists()
    assert d.out_path.read_text() == ""
    assert holds(demo_mission(), v.stored())


def test_a_second_signal_stops_serves_rollback_and_says_what_is_known(run) -> None:
    """Every upload hangs half-way, the rollback's too: the second SIGTERM stops it; the log
    says the mission is not known, exit 143, and the pending records stay for the next start
    (true: the vehicle holds neither mission)."""
    v = Vehicle(run, "stall-every")
    d = serve(run, v)
    assert v.wait_for("at item", LIMIT_S), d.logs()
    stopped(d, (signal.SIGTERM, lambda: True),
            (signal.SIGTERM, lambda: "of upload 2" in v.said()))  # the rollback's, hanging
    assert d.popen is not None and d.popen.returncode == 143, d.logs()
    log = d.err_path.read_text()
    assert "stopped by SIGTERM during the write of the mission, and again during the " \
        "restore, which stopped: the vehicle's mission is NOT known to be either mission; " \
        "do not fly it" in log, log[-3000:]
    assert (run.directory / "state" / "synced" / "sys1-pending.json").exists()
    stored = v.stored()
    assert not holds(demo_mission(), stored) and not holds(NEW, stored)


def test_a_vehicle_that_vanishes_mid_upload_is_given_up_on_in_seconds(run) -> None:
    v = Vehicle(run, "vanish")
    _, line = failed(run, v, "push")
    assert "the vehicle's heartbeat stopped (the link's fault)" in line
    assert "NOT known to be either mission; do not fly it" in line
    # true: half the new mission over the old one
    stored = v.stored()
    assert not holds(demo_mission(), stored) and not holds(NEW, stored)


def test_a_tcp_peer_that_closes_mid_upload_is_a_lost_link_not_a_busy_loop(run) -> None:
    v = Vehicle(run, "tcp-close", tcp=True)
    res, took = companion(run, v, "push")
    assert res.returncode == 4 and took < 20.0, (res.returncode, took)  # 3 s on an idle machine
    assert res.stdout == ""  # pymavlink printed "EOF on TCP socket" here 20 million times
    line = one_line(res)
    assert "the TCP peer closed the connection" in line
    assert "NOT known to be either mission; do not fly it" in line
    stored = v.stored()
    assert not holds(demo_mission(), stored) and not holds(NEW, stored)


def test_a_vehicle_that_connects_to_our_tcpin_and_closes_mid_upload_is_a_lost_link(run) -> None:
    """companion listens (``tcpin:``), the vehicle connects and closes after 4 items: pymavlink's
    TCP server read nothing from the closed socket for ever (a busy loop until the heartbeat's
    10 s of silence, and retries); now a lost link at once, nothing on stdout."""
    port = free_tcp_port()
    plan = write_plan(MissionSet(NEW), run.directory / "new.plan")
    p = run.add(Proc("push", [sys.executable, "-m", "companion.cli", "push", str(plan),
                              "--connect", f"tcpin:127.0.0.1:{port}", "--state-dir",
                              str(run.directory / "state")], run.directory).start())
    t0 = time.monotonic()
    v = Vehicle(run, "tcp-close", connect_to=port)
    assert p.popen is not None
    p.popen.wait(LIMIT_S)
    took = time.monotonic() - t0
    print(f"companion push (tcpin) ended with exit {p.popen.returncode} after {took:.1f} s")
    err = p.err_path.read_text()
    assert p.popen.returncode == 4 and took < LIMIT_S, (p.popen.returncode, took, err)
    assert p.out_path.read_text() == ""
    line = one_line(Finished(4, "", err))
    assert "the TCP peer closed the connection" in line, line
    assert "NOT known to be either mission; do not fly it" in line
    stored = v.stored()
    assert not holds(demo_mission(), stored) and not holds(NEW, stored)


def test_a_flood_of_telemetry_and_garbage_does_not_stop_a_verified_push(run) -> None:
    """~20,000 messages/s that the command does not read: skipped undecoded (about 40,000
    frames/s on the loaded machine, benchmarks/flood_bench.py; decoding them all, 12,000/s,
    made the kernel drop the vehicle's answers), so the push ends verified."""
    v = Vehicle(run, "flood")
    res, took = companion(run, v, "push")
    assert res.returncode == 0 and took < LIMIT_S, (res.stderr, took)
    assert res.stdout.startswith("pushed and verified 12 mission items")
    assert holds(NEW, v.stored())


@pytest.mark.parametrize(("behaviour", "fault"), [
    ("wrong-seq", "the vehicle answered the request for item 0 with item 1"),
    ("wrong-list", "the vehicle answered the request for MISSION item 0 with an item of "
                   "mission_type 1"),
    ("garbled", "the vehicle sent an impossible item: MISSION_ITEM_INT 2: latitude 200.0 deg "
                "out of range"),
    ("nan-float", "the vehicle sent an impossible item: MISSION_ITEM 2: MISSION_ITEM x is not "
                  "finite: nan"),
    ("inf-z", "the vehicle sent an impossible item 3 (command 16): z is inf"),
])
def test_nonsense_from_the_vehicle_is_named_and_nothing_is_written(run, behaviour,
                                                                  fault) -> None:
    v = Vehicle(run, behaviour)
    # a wrong answer is asked for again until the retries run out: on a short clock (the
    # vehicle on 127.0.0.1 answers at once), the same exchanges in 5 s instead of 12
    extra = ("--resend-timeout", "0.3") if behaviour.startswith("wrong-") else ()
    _, line = failed(run, v, "push", *extra)
    assert "the vehicle broke the mission protocol (the vehicle's fault)" in line, line
    assert fault in line and "nothing was written to it" in line, line
    assert holds(demo_mission(), v.stored())


def test_a_count_beyond_capacity_stops_sync_before_any_item(run) -> None:
    v = Vehicle(run, "count65535")
    _, line = failed(run, v, "sync")
    assert "the vehicle says its mission has 65535 items, more than its capacity of 655" in line
    assert holds(demo_mission(), v.stored())


def test_a_vehicle_that_stores_something_else_is_caught_and_restored(run) -> None:
    v = Vehicle(run, "alter-on-store")
    res, line = failed(run, v, "push")
    assert "the vehicle accepted the upload but holds something else (the vehicle's fault)" \
        in line, line
    assert "item 3: z 150.0" in line and f"the vehicle has its previous mission back ({OLD} items" \
        in line
    assert holds(demo_mission(), v.stored())


def test_two_autopilots_on_one_link_need_a_target_system(run) -> None:
    v = Vehicle(run, "two-autopilots")
    res, _ = companion(run, v, "push")
    assert res.returncode == 2
    assert one_line(res) == (
        f"companion push: argument: --target-system: several autopilots on {v.url}: system 1 "
        "component 1 (MAV_TYPE 1), system 2 component 1 (MAV_TYPE 1); choose one with "
        "--target-system (and --target-component)")
    res, _ = companion(run, v, "push", "--target-system", "1")
    assert res.returncode == 0, res.stderr
    assert "to system 1 component 1" in res.stdout
    assert holds(NEW, v.stored())


def test_a_gimbal_claiming_an_autopilot_is_never_the_vehicle(run) -> None:
    v = Vehicle(run, "gimbal-first")
    res, _ = companion(run, v, "push")
    assert res.returncode == 0, res.stderr
    assert "to system 1 component 1;" in res.stdout
    assert holds(NEW, v.stored())


def test_the_scenarios_cover_every_behaviour() -> None:
    from .hostile_vehicle import BEHAVIOURS

    tested = Path(__file__).read_text()
    missing = [b for b in BEHAVIOURS if b != "normal" and f'"{b}"' not in tested]
    assert not missing, missing
