"""What the simulated vehicle streams: HEARTBEAT, MISSION_CURRENT, HOME_POSITION,
EKF_STATUS_REPORT, AUTOPILOT_VERSION, GLOBAL_POSITION_INT, ATTITUDE and VFR_HUD (part of
:class:`~companion.sim.vehicle.SimVehicle`)."""

from __future__ import annotations

import math
from typing import Any

from companion.autopilot.flight_model import AircraftState
from companion.link import codec
from companion.sim.modes import Mode

mavlink = codec.mavlink

#: The vehicle's MAVLink identity (what it sends as).
SYSTEM_ID, COMPONENT_ID = 1, 1
#: The position/attitude messages streamed at ``telemetry_hz``.
TELEMETRY = ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD")
#: EKF_STATUS_REPORT.flags of a settled ArduPlane EKF3 on the ground (167, a real SITL's from
#: about 10 s after boot): attitude, horizontal and vertical velocity, absolute height, in
#: constant-position mode (standing still).
EKF_SETTLED = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
               | mavlink.EKF_POS_VERT_ABS | mavlink.EKF_CONST_POS_MODE)


class TelemetryMixin:
    """The streams of :class:`~companion.sim.vehicle.SimVehicle`."""

    def time_boot_ms(self) -> int:
        return max(0, round((self.now_s - self.boot_s) * 1000.0))

    def heartbeat(self) -> Any:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode in (Mode.AUTO, Mode.RTL, Mode.LOITER):
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED \
                | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return self._enc.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING,
                                          mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode,
                                          status)

    def _home_position(self) -> Any:
        h = self.home
        return self._enc.home_position_encode(round(h.lat_deg * 1e7), round(h.lon_deg * 1e7),
                                              round(h.alt_amsl_m * 1000.0), 0.0, 0.0, 0.0,
                                              [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)

    def _autopilot_version(self) -> Any:
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        return self._enc.autopilot_version_encode(caps, 0x04070000, 0, 0, 0, [0] * 8, [0] * 8,
                                                  [0] * 8, 0, 0, 0)

    def position(self) -> tuple[AircraftState | None, tuple[float, float, float]]:
        """The flight state (None on the ground) and the (east, north, up) position."""
        if self.flight is None:
            return None, (0.0, 0.0, 0.0)
        s = self.flight.state
        return s, s.position

    def _periodic(self, name: str) -> list[Any]:
        if name == "HEARTBEAT":
            return [self.heartbeat()]
        if name == "MISSION_CURRENT":
            return [codec.encode(self._enc, self.mission.current_message(), (0, 0))]
        if name == "HOME_POSITION":
            return [self._home_position()] if self.home_set() else []
        if name == "EKF_STATUS_REPORT":
            flags = EKF_SETTLED if self.home_set() else mavlink.EKF_UNINITIALIZED
            return [self._enc.ekf_status_report_encode(flags, 0.0, 0.0, 0.0, 0.0, 0.0)]
        if name == "ADSB_VEHICLE":
            return [self._adsb(i, t) for i in self.scenario.traffic
                    if (t := self.traffic_time(i)) is not None and i.active(t)]
        state, (e, n, u) = self.position()
        lat, lon, alt_amsl_m = self.home.frame.to_geodetic((e, n, u))
        ms = self.time_boot_ms()
        if state is None:  # on the ground: still, level, where it points
            ve = vn = vu = 0.0
            roll = pitch = 0.0
            heading = self.ground_heading_rad()
            eas = 0.0
        else:
            p = self.flight_params()
            assert self.flight is not None
            ve, vn, vu = state.ground_velocity(p.home_amsl_m, self.flight.airframe)
            heading, roll, eas = state.heading_rad, state.roll_rad, state.eas_mps
            tas = max(1.0, state.tas_mps(p.home_amsl_m, self.flight.airframe))
            pitch = math.asin(max(-1.0, min(1.0, vu / tas)))
        hdg_deg = math.degrees(heading) % 360.0
        if name == "GLOBAL_POSITION_INT":
            return [self._enc.global_position_int_encode(
                ms, round(lat * 1e7), round(lon * 1e7),
                round(alt_amsl_m * 1000.0), round((alt_amsl_m - self.home.alt_amsl_m) * 1000.0),
                round(vn * 100.0), round(ve * 100.0), round(-vu * 100.0),
                round(hdg_deg * 100.0) % 36000)]
        if name == "ATTITUDE":
            return [self._enc.attitude_encode(ms, roll, pitch, math.remainder(heading, 2 * math.pi),
                                              0.0, 0.0, 0.0)]
        return [self._enc.vfr_hud_encode(eas, math.hypot(ve, vn), round(hdg_deg) % 360,
                                         50 if state is not None else 0,
                                         alt_amsl_m, vu)]
