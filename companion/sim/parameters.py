"""The simulated vehicle's parameter server: the ArduPlane parameters it serves and
PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET (part of
:class:`~companion.sim.vehicle.SimVehicle`)."""

from __future__ import annotations

import math
from typing import Any

from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.parameters import SITL_PLANE
from companion.link import codec
from companion.mission.model import f32
from companion.sim.ardupilot_mission import Address

mavlink = codec.mavlink

#: The ArduPlane parameters the vehicle serves, at SITL ``plane`` values (docs/autopilots.md).
DEFAULT_PARAMS: dict[str, float] = {
    **SITL_PLANE, "BRD_SD_MISSION": 0.0, "SYSID_THISMAV": 1.0, "Q_ENABLE": 0.0,
}


class ParametersMixin:
    """The parameter protocol of :class:`~companion.sim.vehicle.SimVehicle`."""

    def _param_value(self, name: str, index: int) -> Any:
        return self._enc.param_value_encode(name.encode(), self.params[name],
                                            mavlink.MAV_PARAM_TYPE_REAL32, len(self.params), index)

    def _param_read(self, m: Any, sender: Address) -> None:
        names = sorted(self.params)
        pid = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else \
            m.param_id.decode().rstrip("\x00")
        if m.param_index >= 0:
            if m.param_index < len(names):
                self.send(self._param_value(names[m.param_index], m.param_index), sender)
        elif pid in self.params:
            self.send(self._param_value(pid, names.index(pid)), sender)

    def _param_set(self, m: Any, sender: Address) -> None:
        pid = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else \
            m.param_id.decode().rstrip("\x00")
        if pid not in self.params or not math.isfinite(m.param_value):
            return
        self.params[pid] = f32(m.param_value)
        if self.flight is not None:
            self.flight.params = self.flight_params()
        self.send(self._param_value(pid, sorted(self.params).index(pid)), None)

    def flight_params(self) -> ArduPlaneParams:
        return ArduPlaneParams.from_autopilot(self.params, home_amsl_m=self.home.alt_amsl_m)
