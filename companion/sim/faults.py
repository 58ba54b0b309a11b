"""The scenario's faults in the simulated vehicle: link drops, duplicates and outages, and
reboots (the transfer in flight is forgotten, the stored mission is what the non-atomic writes
left) (part of :class:`~companion.sim.vehicle.SimVehicle`)."""

from __future__ import annotations

from companion.sim.modes import Mode

REBOOT_DOWN_S = 2.0  #: how long a commanded reboot keeps the vehicle silent (simulated s)


class FaultsMixin:
    """Link faults and reboots of :class:`~companion.sim.vehicle.SimVehicle`."""

    def link_up(self) -> bool:
        if self.down_until is not None:
            return False
        return not any(o.covers(self.now_s) for o in self.scenario.outages)

    def _copies(self) -> int:
        """How many copies of a message get through (0 lost, 2 duplicated)."""
        if not self.link_up():
            return 0
        f = self.scenario.link
        if f.drop and self.rng.random() < f.drop:
            return 0
        return 2 if f.duplicate and self.rng.random() < f.duplicate else 1

    def _maybe_reboot_in_upload(self) -> None:
        u = self.mission.upload
        assert u is not None
        stored_in_upload = u.expected - u.start
        for r in self.reboots_left:
            if r.after_upload_items is not None and r.upload == self.uploads_started and \
                    stored_in_upload >= r.after_upload_items:
                self.reboots_left.remove(r)
                self.reboot(r.down_s)
                return

    def reboot(self, down_s: float) -> None:
        """Power cycle now: silent for ``down_s``, then a fresh boot (storage busy a while)."""
        self.events.append(f"{self.now_s:.2f} reboot for {down_s:g} s")
        self.down_until = self.now_s + down_s
        self.mission.reboot(self.down_until)
        self.armed = False
        self.mode = Mode.MANUAL
        self.mode_since_s = self.now_s
        self.flight = None
        self.takeoffs = {}
