"""COMMAND_LONG in the simulated vehicle: arm/disarm, DO_SET_MODE, DO_SET_MISSION_CURRENT,
SET_MESSAGE_INTERVAL, REQUEST_MESSAGE (HOME_POSITION, AUTOPILOT_VERSION and the streamed
messages) and the reboot; arming refused until home is set (part of
:class:`~companion.sim.vehicle.SimVehicle`)."""

from __future__ import annotations

import math
from typing import Any

from companion.link import codec
from companion.sim.ardupilot_mission import Address
from companion.sim.faults import REBOOT_DOWN_S
from companion.sim.flight import PHYSICS_HZ
from companion.sim.modes import Mode

MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 3, 4
#: The messages SET_MESSAGE_INTERVAL and REQUEST_MESSAGE know, by name.
_MSG_IDS = {"GLOBAL_POSITION_INT": 33, "ATTITUDE": 30, "VFR_HUD": 74, "HOME_POSITION": 242,
            "AUTOPILOT_VERSION": 148, "MISSION_CURRENT": 42, "EKF_STATUS_REPORT": 193}


class CommandsMixin:
    """COMMAND_LONG handling and arming of :class:`~companion.sim.vehicle.SimVehicle`."""

    def _ack(self, command: int, result: int, to: Address) -> None:
        self.send(self._enc.command_ack_encode(command, result), to)

    def _command(self, m: Any, sender: Address) -> None:
        cmd = int(m.command)
        if cmd == 400:  # MAV_CMD_COMPONENT_ARM_DISARM
            self._ack(cmd, self._arm(m.param1 >= 0.5, int(m.param2) == 21196), sender)
        elif cmd == 176:  # MAV_CMD_DO_SET_MODE
            ok = self._set_mode(int(m.param2))
            self._ack(cmd, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_FAILED, sender)
        elif cmd == 224:  # MAV_CMD_DO_SET_MISSION_CURRENT
            seq = int(m.param1)
            if not 0 <= seq < len(self.mission.lists[0]):
                self._ack(cmd, MAV_RESULT_DENIED, sender)
                return
            self.mission.current_seq = seq
            if self.flight is not None and self.mode == Mode.AUTO:
                self._goto_seq(seq)
            self._ack(cmd, MAV_RESULT_ACCEPTED, sender)
            self.send(codec.encode(self._enc, self.mission.current_message(), sender))
        elif cmd == 511:  # MAV_CMD_SET_MESSAGE_INTERVAL
            name = next((n for n, i in _MSG_IDS.items() if i == int(m.param1)), None)
            if name is None or name not in self.intervals_s:
                self._ack(cmd, MAV_RESULT_UNSUPPORTED, sender)
                return
            us = m.param2  # −1 stops the message, 0 restores its default rate
            self.intervals_s[name] = math.inf if us < 0 else \
                self._default_intervals_s[name] if us == 0 else max(us * 1e-6, 1.0 / PHYSICS_HZ)
            self.due_s[name] = self.now_s + (0.0 if math.isfinite(self.intervals_s[name])
                                             else math.inf)
            self._ack(cmd, MAV_RESULT_ACCEPTED, sender)
        elif cmd == 246 and int(m.param1) == 1:  # MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
            self._ack(cmd, MAV_RESULT_FAILED if self.armed else MAV_RESULT_ACCEPTED, sender)
            if not self.armed:
                self.reboot(REBOOT_DOWN_S)
        elif cmd in (512, 520):  # MAV_CMD_REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES
            wanted = 148 if cmd == 520 else int(m.param1)
            if wanted == 242:
                self._ack(cmd, MAV_RESULT_ACCEPTED, sender)
                self.send(self._home_position(), sender)
            elif wanted == 148:
                self._ack(cmd, MAV_RESULT_ACCEPTED, sender)
                self.send(self._autopilot_version(), sender)
            elif (name := next((n for n, i in _MSG_IDS.items() if i == wanted), None)) \
                    in ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "MISSION_CURRENT",
                        "EKF_STATUS_REPORT"):
                self._ack(cmd, MAV_RESULT_ACCEPTED, sender)  # once, now, as ArduPilot does
                for msg in self._periodic(name):
                    self.send(msg, sender)
            else:
                self._ack(cmd, MAV_RESULT_UNSUPPORTED, sender)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED, sender)

    def home_set(self) -> bool:
        """Home (and the mission storage) is ready once the boot has settled."""
        return self.now_s >= self.mission.booted_at_s + self.mission.config.boot_busy_s

    def _arm(self, arm: bool, force: bool) -> int:
        if arm:
            if not self.home_set():
                self._status("PreArm: Waiting for home", 2)
                return MAV_RESULT_TEMPORARILY_REJECTED
            if not self.armed:
                self.armed = True
                if self.armed_at_s is None:
                    self.armed_at_s = self.now_s
                self._status("Arming motors")
                self._maybe_launch()
            return MAV_RESULT_ACCEPTED
        if self.flight is not None and not force:
            self._status("Arm: Disarm refused in flight", 4)
            return MAV_RESULT_FAILED
        self.armed = False
        self.flight = None
        return MAV_RESULT_ACCEPTED
