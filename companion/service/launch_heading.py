"""Where the vehicle will launch: its heading on the ground, read before a sync plans.

``sync``'s forecast and the encoder's approach to the first corner fly the mission from a hand
launch at home (:func:`companion.autopilot.predict.launch`); ArduPlane holds the launch course
until the takeoff's altitude, so the direction the aircraft points decides the climb-out.
ArduPlane streams ``GLOBAL_POSITION_INT`` (and ``ATTITUDE``, ``VFR_HUD``) at 1 Hz on every
port by default (``SRn_POSITION``) and sends one at once on ``MAV_CMD_REQUEST_MESSAGE``; its
``hdg`` is the AHRS yaw (``ahrs.yaw_sensor``, centidegrees), what the aircraft points at, even
standing still. :func:`read_launch_heading` asks for it and :func:`launch_heading` decides:

- disarmed, or armed and still on the ground at home: its heading is the launch heading;
- armed and in the air (above home or moving): the heading now is not the one it launched
  along, and the forecast from the launch is not the flight in progress: the heading is not
  used; the forecast assumes a launch facing the first waypoint and says so;
- no answer within the wait, ``hdg`` unknown (65535), or the attitude not settled yet: the
  same assumption, in a warning. Until its EKF has aligned (the first ~10 s after boot of an
  ArduPlane SITL) ArduPlane's yaw wanders: 115–135° for one standing at 135° (its location
  0°, 0° for the first 7 s, then 121–134° for 2 s more with a position and home set), and
  135.0 ± 0.4° once ``EKF_STATUS_REPORT`` (streamed at 1 Hz by default, ``SRn_EXTRA3``)
  says the attitude is valid and the filter initialised. Such a heading is not used: the
  wait goes on, asking again, for a settled one (a vehicle that sends no EKF status is taken
  at its word once it has a position).
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass
from typing import Any

from companion.link.connection import MavlinkLink

#: How long a sync waits for the vehicle's heading (it comes at once on request, and 1 Hz
#: streamed by default).
LAUNCH_HEADING_WAIT_S = 2.0
#: Above home by more than this, or moving faster: in the air, not on the ground at home.
ON_GROUND_UP_M, ON_GROUND_SPEED_MPS = 5.0, 3.0
#: What the forecast assumes when the vehicle's heading is not used.
ASSUMED = "facing the first waypoint"
#: ``GLOBAL_POSITION_INT.hdg`` of a vehicle that does not know it.
UNKNOWN_HDG = 65535
#: ``lat``/``lon`` (1e-7°) this near 0°, 0°: no position yet (ArduPilot's unset location).
NO_POSITION_E7 = 100_000

#: A launch turned by more than this from the heading an upload was planned for makes the
#: plan stale: ``serve`` re-plans it (``heading_replan_deg``), and so does ``sync`` of its own
#: upload. Flown by the models (``benchmarks/heading_threshold.py``: the demo mission planned
#: for 225° and for 135°, launched δ off): at δ = ±10° the corners fly up to 2.9 m off plan
#: (re-planned for the launch: 2.1 m), at ±20° 4.6 m (1.5 m), at 90° 13.8 m (1.6 m); at ±5°
#: re-planning gains nothing (1.9 m stale, 1.5 m re-planned but cross-track RMS 3.1 m against
#: 2.2 m). The settled yaw of a vehicle standing still wanders ±0.4° (ArduPlane SITL); a real
#: compass near motors more (a few degrees, not measured here).
REPLAN_HEADING_DEG = 10.0
#: ``serve`` re-plans once the heading has held this long (the vehicle's clock) within
#: :data:`HOLD_BAND_DEG`: a plane being carried swings about, and is set down to launch.
HOLD_S = 5.0
HOLD_BAND_DEG = 5.0


def heading_difference_deg(a_deg: float, b_deg: float) -> float:
    """The angle between two compass headings, 0–180°."""
    return abs((a_deg - b_deg + 180.0) % 360.0 - 180.0)


def heading_change(planned: dict | None, now: LaunchHeading, threshold_deg: float | None
                   ) -> str | None:
    """``"launch heading 135° → 225°"`` when the vehicle's heading ``now`` differs from the one
    an upload was ``planned`` for (its record's ``launch_heading``, None: the plan does not
    depend on it) by more than ``threshold_deg`` (None: never); else None."""
    if threshold_deg is None or planned is None or planned.get("deg") is None \
            or now.rad is None:
        return None
    now_deg = math.degrees(now.rad) % 360.0
    if heading_difference_deg(now_deg, planned["deg"]) <= threshold_deg:
        return None
    return f"launch heading {round(planned['deg']) % 360}° → {round(now_deg) % 360}°"


@dataclass(frozen=True, slots=True)
class LaunchHeading:
    """The launch heading a sync plans and forecasts with."""

    rad: float | None  #: compass radians; None: assumed facing the first waypoint
    why: str  #: where it came from (text), or why it is assumed
    warning: str | None = None  #: said when it is assumed for a reason

    @property
    def source(self) -> str:
        return "vehicle" if self.rad is not None else "assumed"

    def to_dict(self, used_rad: float | None) -> dict:
        """``guidance.launch_heading`` of ``sync --json``: the heading flown from
        (``used_rad``: this one, or the assumed one), where it came from and why."""
        return {"deg": None if used_rad is None
                else round(math.degrees(used_rad) % 360.0, 1) % 360.0,  # 359.96° is 0.0
                "source": self.source, "why": self.why}

    def line(self, used_rad: float | None) -> str:
        """The summary line (:func:`heading_line`)."""
        return heading_line(self.to_dict(used_rad))


def heading_line(d: dict) -> str:
    """What ``sync`` and ``demo`` print of ``guidance.launch_heading`` ``d``: ``launch heading
    90° (the vehicle's, on the ground: GLOBAL_POSITION_INT.hdg)``; the forecast and the
    encoder's approach to the first corner fly from that launch."""
    deg = "unknown" if d["deg"] is None else f"{round(d['deg']) % 360}°"
    if d["source"] == "vehicle":
        return f"launch heading {deg} ({d['why']})"
    return f"launch heading {deg} (assumed {ASSUMED}: {d['why']})"


#: No vehicle to ask (planning without a link, e.g. the benchmarks).
NOT_ASKED = LaunchHeading(None, "no vehicle was asked")


def launch_heading(position: Any | None, armed: bool | None,
                   waited_s: float = LAUNCH_HEADING_WAIT_S, ekf: Any | None = None
                   ) -> LaunchHeading:
    """The decision of the module docstring from the vehicle's ``GLOBAL_POSITION_INT``
    (None: none came within ``waited_s``), its heartbeat's armed flag and its
    ``EKF_STATUS_REPORT`` (None: it sent none)."""
    if position is None:
        why = f"no GLOBAL_POSITION_INT from the vehicle within {waited_s:g} s"
        return LaunchHeading(None, why, f"{why}: the forecast assumes the launch is {ASSUMED}")
    if position.hdg == UNKNOWN_HDG:
        why = "the vehicle reports its heading unknown (GLOBAL_POSITION_INT.hdg 65535)"
        return LaunchHeading(None, why, f"{why}: the forecast assumes the launch is {ASSUMED}")
    if not settled(position, ekf):
        why = (f"the vehicle's heading did not settle within {waited_s:g} s ("
               + ("GLOBAL_POSITION_INT at 0°, 0°: no position" if not has_position(position)
                  else f"EKF_STATUS_REPORT flags {ekf.flags}: attitude not aligned") + ")")
        return LaunchHeading(None, why, f"{why}: the forecast assumes the launch is {ASSUMED}")
    up_m = position.relative_alt / 1000.0
    speed_mps = math.hypot(position.vx, position.vy) / 100.0
    if armed and (up_m > ON_GROUND_UP_M or speed_mps > ON_GROUND_SPEED_MPS):
        why = (f"the vehicle is in the air (armed, {up_m:.0f} m above home, {speed_mps:.0f} "
               "m/s): its heading now is not its launch heading")
        return LaunchHeading(None, why, f"{why}; the forecast flies the mission from a launch "
                                        f"at home {ASSUMED}, not the flight in progress")
    where = "armed on the ground" if armed else "on the ground"
    return LaunchHeading(math.radians(position.hdg / 100.0),
                         f"the vehicle's, {where}: GLOBAL_POSITION_INT.hdg")


def has_position(position: Any) -> bool:
    """``GLOBAL_POSITION_INT`` of a vehicle that knows where it is (not at 0°, 0°)."""
    return abs(position.lat) >= NO_POSITION_E7 or abs(position.lon) >= NO_POSITION_E7


#: EKF_STATUS_REPORT flags (ArduPilot's EKF_STATUS_FLAGS): attitude valid; not initialised.
EKF_ATTITUDE, EKF_UNINITIALIZED = 1, 1024


def settled(position: Any, ekf: Any | None) -> bool:
    """The heading of ``position`` is the vehicle's settled one: it has a position and its EKF
    (when it reports one) has a valid attitude and is initialised."""
    return has_position(position) and (
        ekf is None or bool(ekf.flags & EKF_ATTITUDE) and not ekf.flags & EKF_UNINITIALIZED)


async def read_launch_heading(link: MavlinkLink, wait_s: float = LAUNCH_HEADING_WAIT_S
                              ) -> LaunchHeading:
    """Ask the vehicle for its position, heading and EKF status, again until the heading is
    :func:`settled` or ``wait_s`` is over, and decide (:func:`launch_heading`) on the last
    answers."""
    loop = asyncio.get_running_loop()
    end = loop.time() + wait_s
    position = ekf = None
    reports_ekf = True
    while (left := end - loop.time()) > 0:
        position, status = await asyncio.gather(
            link.next_message("GLOBAL_POSITION_INT", left),
            link.next_message("EKF_STATUS_REPORT", left) if reports_ekf else _none())
        reports_ekf = status is not None
        ekf = status
        if position is None or settled(position, ekf):
            break
        await asyncio.sleep(min(0.25, max(0.0, end - loop.time())))
    return launch_heading(position, link.armed, wait_s, ekf)


async def _none() -> None:
    return None
