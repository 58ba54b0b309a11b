"""Processes and ground stations for the SITL-style scenarios: the simulated vehicle
(``python -m companion.sim``) and ``companion`` run as separate processes on 127.0.0.1; MAVSDK
(an independent MAVLink implementation) plays the ground station; a pymavlink observer watches.

Every process writes its stdout/stderr to files in the test's artefact directory, and the
vehicle records a tlog there (kept after the run: ``sitl_tests/artifacts/<test>/``).
"""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from tests.ports import free_udp_port  # noqa: E402, F401  (the one helper, for the scenarios)
from tests.udp_proxy import LossyUdpProxy  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
SCENARIOS = Path(__file__).resolve().parent / "scenarios"
SPEEDUP = 25.0
#: Wall seconds a scenario waits for a step that is only slow when the machine is (a process
#: starting, a daemon's first check or plan, a simulated flight: the vehicle's process is
#: starved too): a guard against a hang, never a speed check
#: (tests time nothing; benchmarks/ do). On the shared 2-core machine at a load of 5–12, with
#: CI at nice 19, a fresh Python process took over 30 s to import.
HANG_S = 120.0
#: The same for what a running process does at once (a heartbeat, a home position): one
#: message each way, at the simulated vehicle's 25× clock.
PROMPT_S = 30.0


def _env(directory: Path) -> dict[str, str]:
    """A child's environment: this checkout first on the path, and the scenario's own state
    directory (``DIR/state``, where the scenarios' ``--state-dir`` points too) for a companion
    not told one, never the user's (``~/.local/state/companion``), which two scenarios or a
    developer's own runs would share."""
    return {**os.environ, "PYTHONPATH": str(REPO), "MAVLINK20": "1",
            "COMPANION_STATE_DIR": str(directory / "state")}


@dataclass
class Proc:
    """A child process whose output goes to ``<dir>/<name>.out`` and ``.err``."""

    name: str
    argv: list[str]
    directory: Path
    popen: subprocess.Popen | None = None
    files: list[Any] = field(default_factory=list)
    cwd: Path = REPO

    @property
    def out_path(self) -> Path:
        return self.directory / f"{self.name}.out"

    @property
    def err_path(self) -> Path:
        return self.directory / f"{self.name}.err"

    def start(self) -> Proc:
        self.directory.mkdir(parents=True, exist_ok=True)
        out, err = open(self.out_path, "w"), open(self.err_path, "w")  # noqa: SIM115
        self.files = [out, err]
        self.popen = subprocess.Popen(self.argv, stdout=out, stderr=err, env=_env(self.directory),
                                      cwd=self.cwd)
        return self

    def stop(self, timeout_s: float = 10.0) -> int | None:
        p = self.popen
        if p is None:
            return None
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout_s)
        for f in self.files:
            f.close()
        return p.returncode

    def logs(self) -> str:
        parts = []
        for path in (self.out_path, self.err_path):
            if path.exists():
                parts.append(f"--- {path} ---\n{path.read_text()[-4000:]}")
        return "\n".join(parts)


@dataclass
class SimVehicleProc(Proc):
    ports: list[int] = field(default_factory=list)  #: its udpin ports, in --connect order
    tcp_port: int | None = None

    @property
    def tlog(self) -> Path:
        return self.directory / "vehicle.tlog"

    def wait_serving(self, timeout_s: float = HANG_S) -> None:
        """Read the ports the vehicle was given from its 'vehicle: serving' line. A vehicle
        that exits fails at once; ``timeout_s`` only guards against a hang (a starved process,
        ``nice 19`` on a loaded machine, took over 30 s to import)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for line in self.out_path.read_text().splitlines():
                if line.startswith("vehicle: serving "):
                    urls = line.removeprefix("vehicle: serving ").split(" at speedup")[0]
                    for url in urls.split(", "):
                        kind, port = url.split(":")[0], int(url.rsplit(":", 1)[1])
                        if kind == "udpin":
                            self.ports.append(port)
                        else:
                            self.tcp_port = port
                    return
            assert self.popen is not None
            if self.popen.poll() is not None:
                break
            time.sleep(0.02)
        raise AssertionError(f"the vehicle did not start serving:\n{self.logs()}")


def start_vehicle(directory: Path, *, links: int = 3, scenario: Path | None = None,
                  speedup: float = SPEEDUP, tcp: bool = False,
                  protocol_speedup: float = 1.0) -> SimVehicleProc:
    """The vehicle serving ``links`` UDP ports (``udpin``), and a TCP port (``tcpin``) with
    ``tcp``; the system picks each port (no other test or process can take it first).
    ``protocol_speedup``: ``companion sim --protocol-speedup`` (default 1: ArduPilot's
    re-request and stall intervals in real time)."""
    argv = [sys.executable, "-m", "companion.sim", "--speedup", f"{speedup:g}",
            "--protocol-speedup", f"{protocol_speedup:g}",
            "--tlog", str(directory / "vehicle.tlog")]
    argv += ["--connect", "udpin:127.0.0.1:0"] * links
    if tcp:
        argv += ["--connect", "tcpin:127.0.0.1:0"]
    if scenario is not None:
        argv += ["--scenario", str(scenario)]
    v = SimVehicleProc("vehicle", argv, directory)
    v.start()
    try:
        v.wait_serving()
    except BaseException:
        v.stop()
        raise
    return v


@dataclass(frozen=True)
class Finished:
    returncode: int
    stdout: str
    stderr: str


def run_companion(directory: Path, name: str, args: Sequence[str],
                  timeout_s: float = HANG_S) -> Finished:
    """``python -m companion.cli ARGS`` to completion (outputs kept as ``<name>.out/.err``)."""
    p = Proc(name, [sys.executable, "-m", "companion.cli", *args], directory).start()
    assert p.popen is not None
    try:
        p.popen.wait(timeout_s)
    finally:
        p.stop()
    return Finished(p.popen.returncode, p.out_path.read_text(), p.err_path.read_text())


class Observer:
    """A pymavlink ground station on one of the vehicle's links: commands and watching."""

    def __init__(self, port: int | str, system: int = 250):
        """``port``: the vehicle's UDP port on 127.0.0.1, or a pymavlink connection string."""
        url = port if isinstance(port, str) else f"udpout:127.0.0.1:{port}"
        self.conn = mavutil.mavlink_connection(url, source_system=system, source_component=190)
        self.reached: list[int] = []
        self.texts: list[str] = []
        self.mode: int | None = None
        self.armed = False

    def close(self) -> None:
        self.conn.close()

    def _note(self, m: Any) -> None:
        t = m.get_type()
        if t == "MISSION_ITEM_REACHED":
            self.reached.append(m.seq)
        elif t == "STATUSTEXT":
            self.texts.append(m.text)
        elif t == "HEARTBEAT" and m.get_srcSystem() == 1:
            self.mode = m.custom_mode
            self.armed = bool(m.base_mode & 128)

    def poll(self, timeout_s: float, until: Any) -> bool:
        """Read messages until ``until(self)`` holds or ``timeout_s`` wall seconds pass."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            while m is not None:
                self._note(m)
                if until(self):
                    return True
                m = self.conn.recv_match(blocking=False)
            if until(self):
                return True
        return False

    def wait_heartbeat(self, timeout_s: float = PROMPT_S) -> bool:
        return self.poll(timeout_s, lambda o: o.mode is not None)

    def command(self, command: int, *params: float, timeout_s: float = 5.0) -> int | None:
        """COMMAND_LONG to the vehicle; its COMMAND_ACK result (None if none came)."""
        p = list(params) + [0.0] * (7 - len(params))
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.conn.mav.command_long_send(1, 1, command, 0, *p)
            m = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if m is not None and m.command == command:
                return m.result
        return None


def mavsdk_gcs(port: int, scheme: str = "udpout") -> tuple[Any, Any]:
    """A MAVSDK ground station on ``port``: (Mavsdk, MissionRaw of the first autopilot)."""
    from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
    from mavsdk.plugins.mission_raw import MissionRaw

    global _QUIET
    if _QUIET is None:
        _QUIET = log_subscribe(lambda *a: True)  # MAVSDK logs every discovery to stdout
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    result = m.add_any_connection(f"{scheme}://127.0.0.1:{port}")
    if int(result) != 0:
        m.destroy()
        raise RuntimeError(f"MAVSDK cannot connect to 127.0.0.1:{port}: {result!r}")
    system = m.first_autopilot(HANG_S)  # a new MAVSDK instance: its threads start first
    if system is None:
        m.destroy()
        raise RuntimeError(f"MAVSDK heard no autopilot on 127.0.0.1:{port}")
    return m, MissionRaw(system)


_QUIET = None


def mavsdk_items(mission: Any) -> list[Any]:
    """Our :class:`~companion.mission.model.Mission` as MAVSDK MissionRaw items (MAVSDK wants
    exactly one item marked current: item 0)."""
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    return [RawItem(it.seq, it.frame, it.command, 1 if it.seq == 0 else 0, it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                    it.mission_type) for it in mission]


def from_mavsdk(items: Sequence[Any]) -> Any:
    from companion.mission.model import FIELDS, Mission, MissionItem

    return Mission(tuple(MissionItem(**{f: getattr(it, f) for f in FIELDS}) for it in items))


class ProxyThread:
    """A :class:`~tests.udp_proxy.LossyUdpProxy` running on its own event loop in a thread,
    between a UDP peer sending to ``listen_port`` (the real SITL's ``SERIAL2``, a daemon's
    ``udpout``) and a ``udpin`` on ``server_port``."""

    def __init__(self, proxy: LossyUdpProxy):
        self.proxy = proxy
        self.loop = asyncio.new_event_loop()
        self._up = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self) -> None:
        self.loop.run_until_complete(self.proxy.__aenter__())
        self._up.set()
        self.loop.run_forever()
        self.loop.run_until_complete(self.proxy.__aexit__(None, None, None))
        self.loop.close()

    def __enter__(self) -> ProxyThread:
        self.thread.start()
        assert self._up.wait(10.0), "the proxy did not start"
        return self

    def __exit__(self, *exc: object) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10.0)
