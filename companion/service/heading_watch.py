"""``serve``'s watch of the launch heading, sans I/O: the heading our upload was planned for
against the one the vehicle points at now, on the ground.

``sync`` (and ``serve``'s check) plan a takeoff at home to climb out along the heading the
vehicle reports on the ground (:mod:`companion.service.launch_heading`). A vehicle carried or
turned after that (a hand launch turned into the wind, a runway change) launches along
another heading than the upload was planned for. :class:`HeadingWatch` is fed every
:class:`~companion.service.state.VehicleState` with a new ``GLOBAL_POSITION_INT`` and says
when to plan again: the vehicle is disarmed and on the ground, its EKF attitude settled, the
mission it holds is our upload of a mission with a takeoff at home (``planned_deg`` is the
heading recorded with it), and its heading has held within ``band_deg`` for ``hold_s``
seconds of the vehicle's own clock (``time_boot_ms``: a plane being carried swings about) at
more than ``threshold_deg`` from ``planned_deg``. It says so once per hold: a re-plan that
found nothing to do, or failed, is not asked again until the heading moves on.
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.service.launch_heading import (
    EKF_ATTITUDE,
    EKF_UNINITIALIZED,
    HOLD_BAND_DEG,
    HOLD_S,
    ON_GROUND_SPEED_MPS,
    ON_GROUND_UP_M,
    heading_difference_deg,
)
from companion.service.state import VehicleState


def unwatched(state: VehicleState, planned_deg: float | None) -> str | None:
    """Why the heading of ``state`` is not watched (None: it is)."""
    if planned_deg is None:
        return "the vehicle's mission is not our upload of a mission with a takeoff at home"
    if state.armed:
        return "armed"
    if state.heading_deg is None or state.time_boot_ms is None:
        return "heading unknown"
    if (state.up_m or 0.0) > ON_GROUND_UP_M or (state.ground_speed_mps or 0.0) > \
            ON_GROUND_SPEED_MPS:
        return "not on the ground at home"
    f = state.ekf_flags
    if f is not None and (not f & EKF_ATTITUDE or f & EKF_UNINITIALIZED):
        return "EKF attitude not settled"
    return None


@dataclass
class HeadingWatch:
    """The watch of the module docstring."""

    threshold_deg: float
    hold_s: float = HOLD_S
    band_deg: float = HOLD_BAND_DEG
    held_deg: float | None = None   #: the heading of the hold in progress (its first sample)
    since_s: float | None = None    #: when that hold began (vehicle seconds)
    now_s: float | None = None      #: the latest sample's time
    now_deg: float | None = None    #: the latest heading
    asked: bool = False             #: this hold has asked for a re-plan already
    why_not: str | None = "nothing heard yet"

    def observe(self, state: VehicleState, planned_deg: float | None) -> float | None:
        """Feed one state; the heading to plan again for when it has just settled away from
        ``planned_deg`` (once per hold), else None."""
        self.now_deg = state.heading_deg
        self.why_not = unwatched(state, planned_deg)
        if self.why_not is not None:
            self._reset()
            return None
        assert state.time_boot_ms is not None and state.heading_deg is not None
        t, h = state.time_boot_ms / 1000.0, state.heading_deg
        if self.now_s is not None and t < self.now_s:  # rebooted: its clock went back
            self._reset()
        self.now_s = t
        if self.held_deg is None or heading_difference_deg(h, self.held_deg) > self.band_deg:
            self.held_deg, self.since_s, self.asked = h, t, False
        assert planned_deg is not None and self.since_s is not None
        if heading_difference_deg(h, planned_deg) <= self.threshold_deg or self.asked or \
                t - self.since_s < self.hold_s:
            return None
        self.asked = True
        return h

    def _reset(self) -> None:
        self.held_deg = self.since_s = self.now_s = None
        self.asked = False

    @property
    def held_s(self) -> float:
        """How long the heading has held so far (0 when not watched)."""
        return 0.0 if self.since_s is None or self.now_s is None else self.now_s - self.since_s

    def describe(self, planned_deg: float | None) -> dict:
        """What ``status.json`` keeps of the watch (``launch_heading``), against the heading
        now ``planned_deg`` (a re-plan may have changed it since the last sample)."""
        out: dict = {"threshold_deg": self.threshold_deg, "hold_s": self.hold_s}
        if self.now_deg is not None:
            out["now_deg"] = round(self.now_deg, 1)
        if self.why_not is not None:
            out["watch"] = f"not watched: {self.why_not}"
        elif planned_deg is not None and self.now_deg is not None and \
                heading_difference_deg(self.now_deg, planned_deg) <= self.threshold_deg:
            out["watch"] = "at the planned heading"
        elif self.asked:
            out["watch"] = f"re-plan asked (held {self.held_s:.1f} s)"
        else:
            out["watch"] = f"turned: holding {self.held_s:.1f} of {self.hold_s:g} s"
        return out
