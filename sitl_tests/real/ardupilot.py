"""A real ArduPlane SITL for the scenarios of this directory (docs/real-sitl.md).

``ARDUPILOT_SITL`` names an ``arduplane`` SITL binary the user built (nothing of ArduPilot is in
this repository). It runs with the ``plane`` model and that model's defaults file: found at
``Tools/autotest/models/plane.parm`` of the ArduPilot tree the binary was built in
(``build/sitl/bin/arduplane``), or named by ``ARDUPILOT_SITL_DEFAULTS``.

Each instance runs in its own directory (SITL writes ``eeprom.bin`` and logs into its working
directory), on its own ports (``-I N`` adds ``10·N`` to every port), and is killed at the end.
Its serial ports, all MAVLink 2 on 127.0.0.1:

- ``SERIAL0`` TCP ``5760 + 10·N``: ``companion`` (it connects and disconnects per command);
- ``SERIAL1`` TCP ``5762 + 10·N``: the :class:`Station` of the test (ground station and
  observer; it records the tlog);
- ``SERIAL2`` TCP ``5763 + 10·N``, or UDP to a port of the test's choosing (``udp_serial2``):
  the link a proxy sits on.
"""

from __future__ import annotations

import asyncio
import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.mission.model import Mission, MissionItem
from tests.udp_proxy import LossyUdpProxy

from ..harness import Observer, Proc

SITL_ENV = "ARDUPILOT_SITL"
DEFAULTS_ENV = "ARDUPILOT_SITL_DEFAULTS"
#: Where the real flights of the team's data were flown (Canberra, CMAC), heading north.
HOME = "-35.3632622,149.1652374,584,0"
SPEEDUP = 10
MODEL_DEFAULTS = Path("Tools") / "autotest" / "models" / "plane.parm"
AUTO, RTL = 10, 11
#: What the SITL prints on every start, the first and each after a reboot (it re-executes).
BOOT_BANNER = "Starting sketch 'ArduPlane'"
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
HOME_POSITION_ID = 242


def sitl_binary() -> Path | None:
    """The binary ``ARDUPILOT_SITL`` names, or None when it is unset."""
    value = os.environ.get(SITL_ENV)
    return Path(value) if value else None


def defaults_file(binary: Path) -> Path:
    """The ``plane`` model's defaults: ``ARDUPILOT_SITL_DEFAULTS``, else found in the ArduPilot
    tree above the binary."""
    named = os.environ.get(DEFAULTS_ENV)
    if named:
        return Path(named)
    for parent in binary.resolve().parents:
        if (parent / MODEL_DEFAULTS).is_file():
            return parent / MODEL_DEFAULTS
    raise FileNotFoundError(f"no {MODEL_DEFAULTS} in any directory above {binary}; set "
                            f"{DEFAULTS_ENV} to the plane model's defaults file")


def _free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def free_instance(first: int = 20, last: int = 200) -> int:
    """An instance number whose TCP serial ports and RC-input UDP port are free."""
    for n in range(first, last):
        base = 5760 + 10 * n
        if all(_free(base + k, socket.SOCK_STREAM) for k in (0, 2, 3)) and \
                _free(5501 + 10 * n, socket.SOCK_DGRAM):
            return n
    raise RuntimeError(f"no free SITL instance in {first}..{last - 1}")


def wait_listening(url: str, timeout_s: float = 30.0) -> None:
    """Until the TCP port of ``tcp:HOST:PORT`` accepts connections (SITL opens its ports
    a moment after it starts, and again after a reboot)."""
    _, host, port = url.split(":")
    end = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection((host, int(port)), timeout=1.0).close()
            return
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


@dataclass
class ArduPlaneSitl(Proc):
    """The SITL process; its directory is its working directory."""

    instance: int = 0

    def port(self, serial: int) -> int:
        return 5760 + 10 * self.instance + {0: 0, 1: 2, 2: 3}[serial]

    def url(self, serial: int = 0) -> str:
        return f"tcp:127.0.0.1:{self.port(serial)}"


def start_sitl(directory: Path, *, speedup: int = SPEEDUP,
               udp_serial2: int | None = None) -> ArduPlaneSitl:
    """ArduPlane SITL, ``plane`` model, its defaults, at :data:`HOME`, in ``directory``."""
    binary = sitl_binary()
    assert binary is not None, f"{SITL_ENV} is not set"
    assert binary.is_file() and os.access(binary, os.X_OK), \
        f"{SITL_ENV}={binary} is not an executable file (an arduplane SITL binary)"
    n = free_instance()
    serial2 = f"udpclient:127.0.0.1:{udp_serial2}" if udp_serial2 else "tcp:3"
    argv = [str(binary), "--model", "plane", "--speedup", str(speedup),
            "--defaults", str(defaults_file(binary)), "-I", str(n), "--home", HOME,
            "--serial0", "tcp:0", "--serial1", "tcp:2", "--serial2", serial2]
    proc = ArduPlaneSitl("arduplane", argv, directory / "sitl", cwd=directory / "sitl",
                         instance=n)
    proc.start()
    return proc


class Station(Observer):
    """A pymavlink ground station on one of the SITL's TCP ports: requests telemetry, records
    everything it receives into ``tlog``, uploads and downloads missions itself (an
    implementation independent of ``companion``'s), sets parameters, arms and flies."""

    def __init__(self, url: str, tlog: Path | None = None):
        wait_listening(url)
        super().__init__(url)
        self.url = url
        self.params: dict[str, float] = {}
        if tlog is not None:
            self.conn.setup_logfile(str(tlog))

    def close(self) -> None:
        """Close the link and the tlog (pymavlink leaves the log open, its tail unwritten)."""
        super().close()
        if self.conn.logfile is not None:
            self.conn.logfile.close()

    def _note(self, m: Any) -> None:
        super()._note(m)
        if m.get_type() == "PARAM_VALUE":
            self.params[m.param_id] = m.param_value

    def connect(self, timeout_s: float = 60.0) -> None:
        """Heartbeat, telemetry streams (position 20 Hz, attitude, status), home known."""
        assert self.wait_heartbeat(timeout_s), f"no heartbeat on {self.url}"
        for stream, hz in ((6, 20), (10, 20), (2, 4), (1, 2)):  # POSITION, EXTRA1, EXT_STATUS
            self.conn.mav.request_data_stream_send(1, 1, stream, hz, 1)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.conn.mav.command_long_send(1, 1, MAV_CMD_REQUEST_MESSAGE, 0,
                                            HOME_POSITION_ID, 0, 0, 0, 0, 0, 0)
            if self.poll(1.0, lambda o: o.conn.messages.get("HOME_POSITION") is not None):
                return
        raise AssertionError(f"the vehicle on {self.url} has no home after {timeout_s} s")

    def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        end = time.monotonic() + timeout_s
        self.params.pop(name, None)
        while time.monotonic() < end:
            self.conn.mav.param_set_send(1, 1, name.encode(), value, 9)  # REAL32
            if self.poll(1.0, lambda o: o.params.get(name) == value):
                return
        raise AssertionError(f"{name} = {value} not confirmed (last {self.params.get(name)})")

    def set_message_rates(self, rates_hz: dict[int, float]) -> dict[int, int | None]:
        """MAV_CMD_SET_MESSAGE_INTERVAL per message id (``{id: Hz}``); the vehicle's
        COMMAND_ACK result per id (0 accepted, None if it did not answer). ArduPlane sends no
        faster than its main loop (50 Hz) whatever is asked."""
        return {mid: self.command(MAV_CMD_SET_MESSAGE_INTERVAL, float(mid), 1e6 / hz)
                for mid, hz in rates_hz.items()}

    def read_all_params(self, timeout_s: float = 120.0) -> dict[str, float]:
        """Every parameter of the vehicle (PARAM_REQUEST_LIST, then the indices that did not
        arrive asked for one by one), as the vehicle reports them (float32 values)."""
        mav = self.conn.mav
        got: dict[int, tuple[str, float]] = {}
        count: int | None = None
        end = time.monotonic() + timeout_s
        mav.param_request_list_send(1, 1)
        quiet_since = time.monotonic()
        while time.monotonic() < end:
            m = self.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if m is not None:
                self._note(m)
                count = m.param_count
                if 0 <= m.param_index < count:
                    got[m.param_index] = (m.param_id, float(m.param_value))
                quiet_since = time.monotonic()
            if count is not None and len(got) >= count:
                break
            if time.monotonic() - quiet_since > 1.0:  # the list's stream ended: ask for holes
                missing = [i for i in range(count or 0) if i not in got] if count else []
                if not missing:
                    mav.param_request_list_send(1, 1)
                for i in missing[:20]:
                    mav.param_request_read_send(1, 1, b"", i)
                quiet_since = time.monotonic()
        assert count is not None and len(got) >= count, \
            f"{len(got)} of {count} parameters read in {timeout_s} s"
        return dict(got.values())

    def _exchange(self, send: Callable[[], None], types: list[str], timeout_s: float,
                  wanted: Callable[[Any], bool] = lambda m: True) -> Any:
        """``send``, then the next message of ``types`` that is ``wanted`` (sending again every
        second; on a loaded machine an answer can take longer than that, and the answer to
        the repeat then arrives later, e.g. item 0 again while item 1 is asked for: skipped)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            send()
            stop = time.monotonic() + 1.0
            while time.monotonic() < stop:
                m = self.conn.recv_match(type=types, blocking=True, timeout=0.2)
                if m is not None:
                    self._note(m)
                    if wanted(m):
                        return m
        raise AssertionError(f"no {types} from the vehicle in {timeout_s} s")

    def download(self, mission_type: int = 0, timeout_s: float = 30.0) -> Mission:
        mav = self.conn.mav
        count = self._exchange(lambda: mav.mission_request_list_send(1, 1, mission_type),
                               ["MISSION_COUNT"], timeout_s).count
        items = []
        for seq in range(count):
            m = self._exchange(lambda s=seq: mav.mission_request_int_send(1, 1, s, mission_type),
                               ["MISSION_ITEM_INT"], timeout_s,
                               lambda m, s=seq: m.seq == s and m.mission_type == mission_type)
            items.append(MissionItem.from_int_message(m))
        mav.mission_ack_send(1, 1, 0, mission_type)
        return Mission(tuple(items), mission_type)

    def upload(self, mission: Mission, timeout_s: float = 30.0) -> int:
        """Upload ``mission``; the vehicle's final MISSION_ACK type (0 accepted)."""
        mav = self.conn.mav
        t = int(mission.mission_type)
        m = self._exchange(lambda: mav.mission_count_send(1, 1, len(mission), t),
                           ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], timeout_s)
        end = time.monotonic() + timeout_s
        while m.get_type() != "MISSION_ACK":
            kw = mission[m.seq].to_int_kwargs()
            mav.mission_item_int_send(1, 1, *(kw[f] for f in (
                "seq", "frame", "command", "current", "autocontinue", "param1", "param2",
                "param3", "param4", "x", "y", "z")), t)
            m = self.conn.recv_match(type=["MISSION_REQUEST", "MISSION_REQUEST_INT",
                                           "MISSION_ACK"], blocking=True, timeout=5.0)
            assert m is not None and time.monotonic() < end, "the upload stalled"
            self._note(m)
        return int(m.type)

    def arm_and_auto(self, timeout_s: float = 120.0) -> None:
        """Arm (retried until the pre-arm checks pass), then AUTO: the plane takes off."""
        end = time.monotonic() + timeout_s
        while self.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0) != 0:
            assert time.monotonic() < end, f"arming refused for {timeout_s} s: {self.texts[-5:]}"
            self.poll(1.0, lambda o: False)
        assert self.command(MAV_CMD_DO_SET_MODE, 1.0, AUTO) == 0, "AUTO refused"


@dataclass
class RebootMidUpload(LossyUdpProxy):
    """Forwards everything (no loss) and, once ``after_items`` MISSION_ITEM_INTs of an upload
    have gone to the vehicle, sends it MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN on the same link."""

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    after_items: int = 10
    items_seen: int = 0
    rebooted_at_item: int | None = None

    def __post_init__(self) -> None:
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._sender = mavlink.MAVLink(None, srcSystem=250, srcComponent=190)

    def _forward(self, data: bytes, transport: asyncio.DatagramTransport,
                 addr: tuple[str, int]) -> None:
        super()._forward(data, transport, addr)
        if transport is not self._front or self.rebooted_at_item is not None:
            return  # only what goes to the vehicle, until the reboot
        for m in self._parser.parse_buffer(data) or []:
            if m.get_type() == "MISSION_ITEM_INT" and m.mission_type == 0:
                self.items_seen += 1
                if self.items_seen == self.after_items:
                    self.rebooted_at_item = m.seq
                    cmd = self._sender.command_long_encode(
                        1, 1, MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, 1, 0, 0, 0, 0, 0, 0)
                    transport.sendto(cmd.pack(self._sender), addr)
