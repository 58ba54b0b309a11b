"""ArduPlane's flight modes in the simulated vehicle: the mode numbers and mode changes
(part of :class:`~companion.sim.vehicle.SimVehicle`)."""


class Mode:
    """ArduPlane's custom modes (``Plane::Mode::Number``)."""

    MANUAL = 0
    CIRCLE = 1
    FBWA = 5
    AUTO = 10
    RTL = 11
    LOITER = 12
    TAKEOFF = 13
    GUIDED = 15
    NAMES = {0: "MANUAL", 10: "AUTO", 11: "RTL", 12: "LOITER"}


class ModesMixin:
    """Mode changes of :class:`~companion.sim.vehicle.SimVehicle`."""

    def _set_mode(self, mode: int) -> bool:
        if mode not in Mode.NAMES:
            return False
        if mode == self.mode:
            return True
        self.mode = mode
        self.mode_since_s = self.now_s
        self.events.append(f"{self.now_s:.2f} mode {Mode.NAMES[mode]}")
        if self.flight is not None:
            self._fly_mode()
        else:
            self._maybe_launch()
        return True
