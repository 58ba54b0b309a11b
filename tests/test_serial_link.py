"""Serial links (issue 9 item 5): ``companion push``/``pull --connect /dev/pts/N,57600`` against
``companion sim --connect /dev/pts/M,57600``, the two pseudo-terminals joined as a null-modem
cable (each pty's master copied to the other's), so both sides open a real tty through pyserial.
"""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import sys
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest

from companion.autopilot.storage import Dialect, mismatches
from companion.cli import main
from companion.mission.formats import read_file, read_plan

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"),
                                reason="this platform has no pseudo-terminals (os.openpty)")

ROOT = Path(__file__).resolve().parents[1]
SURVEY = ROOT / "missions" / "survey.plan"


def _pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line discipline before the far side opens it
    return master, slave, os.ttyname(slave)


@contextlib.contextmanager
def null_modem() -> Iterator[tuple[str, str, list[int]]]:
    """Two tty paths joined back to back; yields them and the bytes copied each way."""
    (ma, sa, a), (mb, sb, b) = _pty(), _pty()
    stop = threading.Event()
    copied = [0, 0]

    def relay() -> None:
        peer = {ma: mb, mb: ma}
        while not stop.is_set():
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


def test_push_and_pull_over_a_serial_line_to_the_sim(tmp_path: Path, capsys) -> None:
    with null_modem() as (ours, vehicles, copied):
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        sim = subprocess.Popen([sys.executable, "-m", "companion.sim", "--connect",
                                f"{vehicles},57600", "--speedup", "5"], cwd=ROOT, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert sim.stdout is not None
            assert "serving" in sim.stdout.readline()  # the sim opened the tty
            url = f"{ours},57600"
            t0 = time.monotonic()
            pushed = main(["push", str(SURVEY), "--connect", url, "--heartbeat-timeout", "10",
                           "--state-dir", str(tmp_path / "state")])
            t1 = time.monotonic()
            out = tmp_path / "back.plan"
            pulled = main(["pull", "--connect", url, "-o", str(out)])
            t2 = time.monotonic()
        finally:
            sim.terminate()
            _, err = sim.communicate(timeout=10)
        said = capsys.readouterr()
        assert pushed == 0 and pulled == 0, said.err + err
        assert "pushed and verified 16 mission items" in said.out
        assert mismatches(read_plan(SURVEY).mission, read_file(out).mission,
                          Dialect.ARDUPILOT) == []
        assert copied[0] > 0 and copied[1] > 0  # it went through the ttys, both ways
        print(f"serial push {t1 - t0:.2f} s, pull {t2 - t1:.2f} s; bytes to the vehicle "
              f"{copied[0]}, from it {copied[1]}")
