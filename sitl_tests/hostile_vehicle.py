"""A misbehaving ArduPilot for the hostile-link scenarios (``test_hostile.py``), as its own
process:

    python -m sitl_tests.hostile_vehicle BEHAVIOUR URL STATEFILE

It serves URL (``udpin:127.0.0.1:PORT`` or ``tcpin:127.0.0.1:PORT``; ``tcp:127.0.0.1:PORT`` to
connect to a companion listening there, tried for 30 s) as system 1 component 1,
an ArduPlane (:class:`~companion.sim.ardupilot_mission.ArduPilotMissionVehicle`: non-atomic
writes, home as item 0) with the demo mission stored at boot, and misbehaves as
:data:`BEHAVIOURS` says. It writes what it stores to STATEFILE (JSON: per item its wire fields)
whenever its mission changes and when it stops (SIGTERM), with a log of what it did: the
scenarios compare the vehicle's own list with the missions, not what companion says.
It prints ``ready PORT`` once it listens (give port 0 in URL: the system picks a free one, and
no other process can take it first).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import select
import signal
import sys
import time
from dataclasses import asdict, replace
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from companion.autopilot.storage import ardupilot_stored_list  # noqa: E402
from companion.link import codec  # noqa: E402
from companion.mission.demo_mission import HOME, demo_mission  # noqa: E402
from companion.mission.messages import (  # noqa: E402
    Ack,
    Count,
    Item,
    ItemRequest,
    Message,
    MissionResult,
    RequestList,
)
from companion.mission.model import Mission, MissionType  # noqa: E402
from companion.sim.ardupilot_mission import ArduPilotMissionVehicle, Outgoing  # noqa: E402

#: What each behaviour does ("the first upload" is the first MISSION_COUNT for the mission).
BEHAVIOURS = {
    "normal": "an ArduPlane that behaves",
    "endless-request": "every upload: after item 0, asks for item 0 again every 0.2 s for ever",
    "trickle": "the first upload: every request 1.4 s late and each item asked for 3 times",
    "stall": "the first upload: after half its items, no more requests (heartbeat goes on)",
    "stall-every": "every upload: after half its items, no more requests (heartbeat goes on)",
    "vanish": "the first upload: after half its items, silent for good, heartbeat too",
    "tcp-close": "the first upload: closes the TCP connection after 4 items and exits",
    "flood": "from the first request on: 400 telemetry messages packed in 10 datagrams and "
             "1.1 kB of garbage every 20 ms (~20,000 messages/s)",
    "wrong-seq": "downloads: answers the request for item k with item k + 1",
    "wrong-list": "downloads: items carry mission_type 1 (fence)",
    "garbled": "downloads: item 2 has latitude 200 deg",
    "nan-float": "downloads: items as float MISSION_ITEM, item 2 with x NaN",
    "inf-z": "downloads: item 3 at altitude +inf",
    "count65535": "downloads: says the mission has 65535 items",
    "alter-on-store": "the first upload: accepted, but item 3 stored 5 m higher",
    "two-autopilots": "a second autopilot, system 2, heartbeats on the same link first",
    "gimbal-first": "a gimbal (component 154) heartbeats first, claiming an autopilot",
}

SYSTEM, COMPONENT = 1, 1
mavlink = codec.mavlink


class HostileVehicle:
    def __init__(self, behaviour: str, url: str, statefile: str):
        if behaviour not in BEHAVIOURS:
            raise SystemExit(f"unknown behaviour {behaviour!r}; one of {', '.join(BEHAVIOURS)}")
        self.behaviour = behaviour
        self.statefile = statefile
        end = time.monotonic() + 30.0
        while True:  # tcp: the companion may not listen yet
            try:
                self.conn = mavutil.mavlink_connection(url, source_system=SYSTEM,
                                                       source_component=COMPONENT,
                                                       autoreconnect=False)
                break
            except OSError:
                if time.monotonic() > end:
                    raise
                time.sleep(0.2)
        self.mav = self.conn.mav
        self.t0 = time.monotonic()
        home = HOME.to_global((0.0, 0.0, 0.0), 0)
        self.vehicle = ArduPilotMissionVehicle.at(round(home[0]), round(home[1]), home[2],
                                                  booted_at_s=-100.0)
        stored = ardupilot_stored_list(demo_mission())
        assert isinstance(stored, Mission)
        self.vehicle.lists[MissionType.MISSION][1:] = list(stored)[1:]
        self.log: list[str] = []
        self.uploads = 0  #: MISSION_COUNTs for the mission seen
        self.alive = True
        self.silent = False  #: nothing at all goes out (vanish)
        self.ignoring = False  #: the current upload is not answered any more (stall)
        self.repeat_at: float | None = None  #: endless-request: when item 0 is asked again
        self.later: list[tuple[float, Message, tuple[int, int]]] = []  #: trickle: delayed
        self.asked: dict[int, int] = {}  #: trickle: requests sent per seq
        self.flooding = False
        self.next_beat = 0.0
        self.last_saved: Any = None

    # --- time, log, state --------------------------------------------------------------------
    def now(self) -> float:
        return time.monotonic() - self.t0

    def note(self, text: str) -> None:
        self.log.append(f"{self.now():8.3f} {text}")
        print(text, flush=True)

    def save(self) -> None:
        items = [asdict(it) for it in self.vehicle.stored()]
        if items == self.last_saved:
            return
        self.last_saved = items
        tmp = f"{self.statefile}.tmp"
        with open(tmp, "w") as f:
            json.dump({"mission": items, "log": self.log, "uploads": self.uploads}, f)
        os.replace(tmp, self.statefile)

    # --- sending -----------------------------------------------------------------------------
    def send(self, msg: Message, to: tuple[int, int]) -> None:
        if self.silent:
            return
        with contextlib.suppress(OSError):
            self.mav.send(codec.encode(self.mav, msg, to))

    def raw(self, data: bytes) -> None:
        with contextlib.suppress(OSError):
            self.conn.write(data)

    def heartbeat(self) -> None:
        if self.behaviour == "two-autopilots":
            other = mavlink.MAVLink(self.conn, srcSystem=2, srcComponent=1)
            self.raw(other.heartbeat_encode(1, 3, 0, 0, 4).pack(other))
        if self.behaviour == "gimbal-first":
            gimbal = mavlink.MAVLink(self.conn, srcSystem=SYSTEM, srcComponent=154)
            self.raw(gimbal.heartbeat_encode(26, 3, 0, 0, 4).pack(gimbal))
        if not self.silent:
            self.mav.heartbeat_send(1, 3, 0, 0, 4)  # fixed wing, ArduPilot, active

    def flood(self) -> None:
        burst = self.mav.attitude_encode(0, 0.1, 0.2, 0.3, 0, 0, 0).pack(self.mav) * 40
        for _ in range(10):
            self.raw(burst)
        self.raw(b"\x00\x13\x37garbage" * 100)

    # --- the mission protocol, misbehaving ----------------------------------------------------
    def out(self, outgoing: list[Outgoing]) -> None:
        for o in outgoing:
            if self.behaviour == "trickle" and self.uploads == 1 and \
                    isinstance(o.message, ItemRequest) and o.message.mission_type == 0:
                self.later.append((self.now() + 1.4, o.message, o.to))
                self.asked[o.message.seq] = 1
                continue
            if self.behaviour == "endless-request" and self.repeat_at is not None and \
                    isinstance(o.message, ItemRequest):
                continue
            self.send(o.message, o.to)

    def download_answer(self, req: ItemRequest, to: tuple[int, int]) -> bool:
        """Answer a download request the hostile way; False: answer it normally."""
        b = self.behaviour
        stored = self.vehicle.stored()
        if req.mission_type != 0 or req.seq >= len(stored) or b not in (
                "wrong-seq", "wrong-list", "garbled", "nan-float", "inf-z"):
            return False
        it = stored.items[req.seq]
        if b == "wrong-seq":
            it = stored.items[min(req.seq + 1, len(stored) - 1)]
        elif b == "wrong-list":
            it = replace(it, mission_type=1)
        elif b == "inf-z" and req.seq == 3:
            it = replace(it, z=math.inf)
        if b == "garbled" and req.seq == 2:
            m = self.mav.mission_item_int_encode(to[0], to[1], **{**it.to_int_kwargs(),
                                                                 "x": 2_000_000_000})
            self.mav.send(m)
            return True
        if b == "nan-float":
            kw = it.to_float_kwargs()
            if req.seq == 2:
                kw["x"] = math.nan
            self.mav.send(self.mav.mission_item_encode(to[0], to[1], **kw))
            return True
        self.send(Item(it), to)
        return True

    def on_message(self, m: Any) -> None:
        t = m.get_type()
        if t in ("BAD_DATA", "HEARTBEAT") or \
                (m.get_srcSystem(), m.get_srcComponent()) == (SYSTEM, COMPONENT):
            return  # (an onboard companion, ``serve``, is system 1 too)
        msg = codec.decode(m)
        if msg is None or self.silent:
            return
        sender = (m.get_srcSystem(), m.get_srcComponent())
        now = self.now()
        mt = getattr(msg, "mission_type", 0)
        if isinstance(msg, RequestList) and mt == 0 and self.behaviour == "count65535":
            self.send(Count(65535), sender)
            return
        if isinstance(msg, ItemRequest) and self.vehicle.upload is None:
            if self.behaviour == "flood":
                self.flooding = True
            if self.download_answer(msg, sender):
                return
        if isinstance(msg, Count) and mt == 0:
            self.uploads += 1
            self.ignoring = False
            self.note(f"upload {self.uploads}: {msg.count} items")
        if isinstance(msg, Ack) and msg.result == MissionResult.OPERATION_CANCELLED:
            self.repeat_at = None
            self.later.clear()
        first = self.uploads == 1 and mt == 0
        if isinstance(msg, Item) and mt == 0:
            if self.ignoring:
                return
            u = self.vehicle.upload
            half = u is not None and msg.item.seq >= (u.end + 1) // 2
            if half and (first and self.behaviour in ("stall", "vanish") or
                         self.behaviour == "stall-every"):
                self.note(f"{self.behaviour}: at item {msg.item.seq} of upload {self.uploads}")
                self.ignoring = True
                self.silent = self.behaviour == "vanish"
                return
            if first and self.behaviour == "tcp-close" and msg.item.seq == 4:
                self.note("tcp-close: closing the connection after 4 items")
                self.save()
                self.conn.port.close()
                self.alive = False
                return
            if first and self.behaviour == "trickle" and u is not None and \
                    msg.item.seq == u.expected and self.asked.get(msg.item.seq, 0) < 3:
                self.asked[msg.item.seq] += 1
                self.later.append((now + 1.4, ItemRequest(msg.item.seq), sender))
                return
        outgoing = self.vehicle.receive(msg, sender, now)
        if isinstance(msg, Item) and self.behaviour == "endless-request" and mt == 0:
            self.repeat_at = now + 0.2
        if first and self.behaviour == "alter-on-store" and self.vehicle.upload is None and \
                any(o.message == Ack(MissionResult.ACCEPTED) for o in outgoing):
            stored = self.vehicle.lists[MissionType.MISSION]
            stored[3] = replace(stored[3], z=stored[3].z + 5.0)
            self.note("alter-on-store: item 3 stored 5 m higher")
        self.out(outgoing)
        self.save()

    def tick(self) -> None:
        now = self.now()
        if now >= self.next_beat:
            self.heartbeat()
            self.next_beat = now + 1.0
        if self.flooding:
            self.flood()
        if self.repeat_at is not None and now >= self.repeat_at and \
                self.vehicle.upload is not None:
            self.send(ItemRequest(0, int_form=False), self.vehicle.upload.sender)
            self.repeat_at = now + 0.2
        due = [x for x in self.later if x[0] <= now]
        self.later = [x for x in self.later if x[0] > now]
        for _, msg, to in due:
            self.send(msg, to)
        deadline = self.vehicle.next_deadline()
        quiet = self.ignoring or self.repeat_at is not None or self.later or (
            self.behaviour == "trickle" and self.uploads == 1 and self.vehicle.upload)
        if deadline is not None and now >= deadline and not quiet:
            self.out(self.vehicle.handle_timeout(now))
            self.save()

    def serve(self) -> None:
        signal.signal(signal.SIGTERM, lambda *_: setattr(self, "alive", False))
        self.save()
        sock = getattr(self.conn, "listen", None) or self.conn.port
        print(f"ready {sock.getsockname()[1]}", flush=True)
        while self.alive:
            self.tick()
            try:
                readable, _, _ = select.select([self.conn.fd], [], [], 0.02)
            except (OSError, ValueError):
                readable = []
            while readable and self.alive:
                try:
                    m = self.conn.recv_msg()
                except OSError:
                    m = None
                if m is None:
                    break
                self.on_message(m)
        self.save()


if __name__ == "__main__":
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    HostileVehicle(*sys.argv[1:]).serve()
