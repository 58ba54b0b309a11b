"""Serial links (issue 9 item 5): ``companion push``/``pull --connect /dev/pts/N,57600`` against
``companion sim --connect /dev/pts/M,57600``, the two pseudo-terminals joined as a null-modem
cable (each pty's master copied to the other's), so both sides open a real tty through pyserial.
Signed, with a forger on the line (issue 9 item 4): a wrong-key packet a year ahead, in each
direction every 0.05 s, in the other side's name, does not stop the link."""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import sys
import threading
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from benchmarks.pymavlink_signing_poison import heartbeat, signer
from companion.autopilot.storage import Dialect, mismatches
from companion.cli import main
from companion.link import signing
from companion.link.connection import signing_key
from companion.mission.formats import read_file, read_plan
from companion.sim.ardupilot_mission import ArduPilotMissionConfig

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"),
                                reason="this platform has no pseudo-terminals (os.openpty)")

ROOT = Path(__file__).resolve().parents[1]
SURVEY = ROOT / "missions" / "survey.plan"


def _pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line discipline before the far side opens it
    return master, slave, os.ttyname(slave)


#: (to us, to the vehicle), sent every 0.05 s once we have opened our end (pyserial flushes
#: what came before)
Forgeries = Callable[[], tuple[bytes, bytes]]


@contextlib.contextmanager
def null_modem(forge: Forgeries | None = None) -> Iterator[tuple[str, str, list[int]]]:
    """Two tty paths joined back to back; yields them and the bytes copied each way."""
    (ma, sa, a), (mb, sb, b) = _pty(), _pty()
    stop = threading.Event()
    copied = [0, 0]

    def relay() -> None:
        peer = {ma: mb, mb: ma}
        forged_at = time.monotonic()
        while not stop.is_set():
            if forge is not None and copied[0] > 0 and time.monotonic() > forged_at + 0.05:
                forged_at = time.monotonic()
                to_us, to_vehicle = forge()
                os.write(ma, to_us)
                os.write(mb, to_vehicle)
            ready, _, _ = select.select([ma, mb], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:  # the far side is not open (EIO): nothing to copy
                    continue
                os.write(peer[fd], data)
                copied[fd == mb] += len(data)

    t = threading.Thread(target=relay, daemon=True)
    t.start()
    try:
        yield a, b, copied
    finally:
        stop.set()
        t.join(2.0)
        for fd in (ma, sa, mb, sb):
            os.close(fd)


PASSPHRASE = "correct horse battery staple"
SPEEDUP = 10.0
BOOT_BUSY_S = ArduPilotMissionConfig().boot_busy_s
YEAR_TICKS = 365 * 86400 * 100_000  # signing timestamps are in 10 µs since 2015-01-01


def forger() -> Forgeries:
    """Heartbeats signed with a wrong key, a year ahead, claiming the vehicle's streams (system
    1, component 1, link 0: the sim's only link) and ours (255/190, the link ids this process
    gives its next links)."""
    from pymavlink import mavutil

    ours = range(mavutil.global_link_id, mavutil.global_link_id + 4)

    def packets(system: int, component: int, link_ids: range) -> bytes:
        now = int((time.time() - 1420070400) * 100_000)
        return b"".join(heartbeat(signer(signing_key("a guess"), now + YEAR_TICKS, system,
                                         component, link_id)) for link_id in link_ids)

    return lambda: (packets(1, 1, range(1)), packets(255, 190, ours))


def serve_and_run(tmp_path: Path, commands: list[list[str]], *, signed: bool,
                  forge: Forgeries | None = None) -> tuple[list[int], list[int], str]:
    """``companion sim`` on one end of a null modem, ``commands`` (``{url}`` replaced by the
    other end) run in turn; the exit codes, the bytes copied each way, the sim's stderr."""
    with null_modem(forge) as (ours, vehicles, copied):
        env = {**os.environ, "PYTHONPATH": str(ROOT), "PASS": PASSPHRASE}
        sign = ["--signing-passphrase-env", "PASS"] if signed else []
        sim = subprocess.Popen([sys.executable, "-m", "companion.sim", "--connect",
                                f"{vehicles},57600", "--speedup", str(SPEEDUP), *sign], cwd=ROOT,
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
        codes = []
        try:
            assert sim.stdout is not None
            assert "serving" in sim.stdout.readline()  # the sim opened the tty
            time.sleep(BOOT_BUSY_S / SPEEDUP + 0.2)  # its storage refuses uploads until then
            os.environ["PASS"] = PASSPHRASE
            for c in commands:
                t0 = time.monotonic()
                codes.append(main([a.replace("{url}", f"{ours},57600") for a in c] + sign))
                print(f"{c[0]} over serial: exit {codes[-1]} in {time.monotonic() - t0:.2f} s")
        finally:
            os.environ.pop("PASS", None)
            sim.terminate()
            _, err = sim.communicate(timeout=10)
        return codes, list(copied), err


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed-forged"])
def test_push_and_pull_over_a_serial_line_to_the_sim(tmp_path: Path, capsys,
                                                      signed: bool) -> None:
    out = tmp_path / "back.plan"
    codes, copied, err = serve_and_run(
        tmp_path, [["push", str(SURVEY), "--connect", "{url}", "--heartbeat-timeout", "10",
                    "--state-dir", str(tmp_path / "state")],
                   ["pull", "--connect", "{url}", "-o", str(out)]],
        signed=signed, forge=forger() if signed else None)
    said = capsys.readouterr()
    assert codes == [0, 0], said.err + err
    assert "pushed and verified 16 mission items" in said.out
    assert mismatches(read_plan(SURVEY).mission, read_file(out).mission,
                      Dialect.ARDUPILOT) == []
    assert copied[0] > 0 and copied[1] > 0  # it went through the ttys, both ways


def test_the_forger_on_the_line_stops_an_unguarded_link(tmp_path: Path, capsys,
                                                         monkeypatch) -> None:
    """The same forger, our end without the guard (the sim keeps its own): the push fails."""
    monkeypatch.setattr(signing, "guard_replay_window", lambda mav: None)
    codes, _, _ = serve_and_run(
        tmp_path, [["push", str(SURVEY), "--connect", "{url}", "--heartbeat-timeout", "3",
                    "--attempts", "1", "--state-dir", str(tmp_path / "state")]],
        signed=True, forge=forger())
    assert codes == [4], capsys.readouterr().err
