"""ADSB_VEHICLE reports of the scenario's scripted intruders (part of
:class:`~companion.sim.vehicle.SimVehicle`)."""

from __future__ import annotations

import math
from typing import Any

from companion.link import codec

mavlink = codec.mavlink


class AdsbMixin:
    """ADS-B traffic of :class:`~companion.sim.vehicle.SimVehicle`."""

    def traffic_time(self, intruder: Any) -> float | None:
        """Now on ``intruder``'s clock (None: not started, an ``armed`` clock before arming)."""
        if intruder.clock == "boot":
            return self.now_s
        return None if self.armed_at_s is None else self.now_s - self.armed_at_s

    def _adsb(self, intruder: Any, t_s: float) -> Any:
        if intruder.echo:  # own ship's transponder heard back
            state, position = self.position()
            velocity = (0.0, 0.0, 0.0) if state is None else state.ground_velocity(
                self.flight_params().home_amsl_m, self.flight.airframe)
        else:
            position, velocity = intruder.position(t_s), intruder.velocity
        lat, lon, alt_amsl_m = self.home.frame.to_geodetic(position)
        ve, vn, vu = velocity
        flags = (mavlink.ADSB_FLAGS_VALID_COORDS | mavlink.ADSB_FLAGS_VALID_ALTITUDE
                 | mavlink.ADSB_FLAGS_VALID_HEADING | mavlink.ADSB_FLAGS_VALID_VELOCITY
                 | mavlink.ADSB_FLAGS_VALID_CALLSIGN)
        return self._enc.adsb_vehicle_encode(
            intruder.icao, round(lat * 1e7), round(lon * 1e7),
            mavlink.ADSB_ALTITUDE_TYPE_GEOMETRIC, round(alt_amsl_m * 1000.0),
            round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000,
            round(math.hypot(ve, vn) * 100.0), round(vu * 100.0), intruder.callsign.encode(),
            mavlink.ADSB_EMITTER_TYPE_LIGHT, 1, flags, 1200)
