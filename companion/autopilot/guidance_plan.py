"""Planning settings from the autopilot's guidance parameters (issue 5, item 7).

An L1-type path follower (ArduPlane's AP_L1_Control; PX4's NPFG treated as its L1 equivalent)
looks ``L1 = ζ·T·V/π`` ahead and can command at most ``4ζ²V²/L1`` of lateral acceleration
(Park, Deyst & How 2004; docs/autopilots.md). A planned arc of radius R needs V²/R,
so the planning radius comes from the smaller of that authority and the bank limit (flown
with a bank margin). Along a densified arc the look-ahead decides the rest:

* each point's acceptance radius (NAV_WAYPOINT param2) is half the L1 distance, which turns
  the acceptance into a look-ahead and puts the flown closest approach within a few metres of
  the planned one even at the default period (measured on SITL: 3.5 m with param2 = 40 at
  NAVL1_PERIOD 15, L1 ≈ 84 m);
* the cross-track error along arcs stays small only while the look-ahead is no longer than
  the arc radius (L1 ≤ R): measured RMS 2.5 m at L1/R ≈ 1, 6.7 m at 1.4, 16 m at 2.1;
* points are spaced so that the chord sagitta stays within ``sagitta_m`` and, with param2 in
  use, no farther apart than the acceptance radius.

All of this is pure arithmetic; how well the result will be flown is not guessed here but
predicted by flying it (:mod:`companion.autopilot.predict`, which ``sync`` reports).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from companion.autopilot.parameters import (
    ARDUPLANE_DEFAULTS,
    PX4_DEFAULTS,
    with_renamed,
    within,
)
from companion.errors import InputError
from companion.geometry.pieces import Piece
from companion.geometry.vec import Vec3
from companion.planning.atmosphere import G_MPS2, eas2tas
from companion.planning.densify import densify as geometry_densify

#: the L1 law's capture limit: the L1 point sits at most 45° off the track
CAPTURE_SIN = math.sin(math.radians(45.0))
#: ArduPlane stores param2 as a whole number of metres, 0–255
PARAM2_MAX_M = 255


@dataclass(frozen=True, slots=True)
class GuidanceSettings:
    """The guidance parameters that decide how tight a path can be flown.

    ``autopilot`` is ``"ardupilot"`` or ``"px4"``; ``airspeed_mps`` is the cruise/trim
    airspeed (EAS), ``period_s`` and ``damping`` the L1 (NPFG) period and damping.
    ``wp_radius_m`` is ArduPlane's WP_RADIUS (None for PX4).
    """

    autopilot: str
    airspeed_mps: float
    roll_limit_deg: float
    period_s: float
    damping: float
    wp_radius_m: float | None = None

    def __post_init__(self) -> None:
        if self.autopilot not in ("ardupilot", "px4"):
            raise InputError(f"unknown autopilot {self.autopilot!r}", field="autopilot")
        for name, lo, hi in (("airspeed_mps", 0.0, math.inf), ("roll_limit_deg", 0.0, 89.0),
                             ("period_s", 0.0, math.inf), ("damping", 0.0, 2.0)):
            v = getattr(self, name)
            if not (v > lo and within(v, lo, hi)):
                raise InputError(f"must be in ({lo}, {hi}], got {v}", field=name)

    @classmethod
    def from_ardupilot(cls, params: Mapping[str, float]) -> GuidanceSettings:
        """From AIRSPEED_CRUISE, ROLL_LIMIT_DEG, NAVL1_PERIOD, NAVL1_DAMPING, WP_RADIUS
        (ArduPlane's firmware defaults, ``parameters.ARDUPLANE_DEFAULTS``, for any that are
        missing: ``parameters.resolve`` names them)."""
        p = {**ARDUPLANE_DEFAULTS, **with_renamed(params)}
        return cls("ardupilot", p["AIRSPEED_CRUISE"], p["ROLL_LIMIT_DEG"], p["NAVL1_PERIOD"],
                   p["NAVL1_DAMPING"], p["WP_RADIUS"])

    @classmethod
    def from_px4(cls, params: Mapping[str, float]) -> GuidanceSettings:
        """From FW_AIRSPD_TRIM, FW_R_LIM, NPFG_PERIOD, NPFG_DAMPING (PX4's defaults,
        ``parameters.PX4_DEFAULTS``, for any that are missing)."""
        p = {**PX4_DEFAULTS, **{k: float(v) for k, v in params.items() if v is not None}}
        return cls("px4", p["FW_AIRSPD_TRIM"], p["FW_R_LIM"], p["NPFG_PERIOD"],
                   p["NPFG_DAMPING"])

    @property
    def period_name(self) -> str:
        return "NAVL1_PERIOD" if self.autopilot == "ardupilot" else "NPFG_PERIOD"

    @property
    def roll_name(self) -> str:
        return "ROLL_LIMIT_DEG" if self.autopilot == "ardupilot" else "FW_R_LIM"


@dataclass(frozen=True, slots=True)
class GuidancePlan:
    """What to plan and upload for these guidance settings, and whether it will fly."""

    groundspeed_mps: float  #: true airspeed at the planning altitude, no wind
    l1_distance_m: float
    l1_accel_mps2: float  #: 4ζ²V²/L1, the most the L1 law commands
    capture_accel_mps2: float  #: the same at the 45° capture limit
    bank_accel_mps2: float  #: g·tan(planning bank)
    turn_radius_m: float  #: the planning turn radius (horizontal)
    limited_by: str  #: "bank limit" or "L1 authority"
    acceptance_m: int  #: NAV_WAYPOINT param2 for every densified point (0: leave it)
    point_spacing_m: float  #: the longest chord between densified points
    crosstrack_ok: bool  #: L1 ≤ R: arcs are followed within a few metres
    verdict: str
    fixes: tuple[str, ...]

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def bank_for_radius(radius_m: float, speed_mps: float) -> float:
    """The level-turn bank (rad) that flies ``radius_m`` at ``speed_mps``."""
    return math.atan(speed_mps * speed_mps / (G_MPS2 * radius_m))


def chord_for_sagitta(radius_m: float, sagitta_m: float) -> float:
    """The chord of a circle of ``radius_m`` whose sagitta is ``sagitta_m``."""
    s = min(sagitta_m, radius_m)
    return 2.0 * math.sqrt(2.0 * radius_m * s - s * s)


def derive(settings: GuidanceSettings, altitude_amsl_m: float = 0.0,
           bank_margin_deg: float = 10.0, sagitta_m: float = 2.0) -> GuidancePlan:
    """Planning radius, param2, point spacing and a verdict for ``settings``.

    The planning bank is the roll limit less ``bank_margin_deg`` (room for the guidance to
    correct), less only half the roll limit when it is below twice the margin (a 10° roll
    limit plans at 5°, not at nothing: no cliff where float32 noise puts the limit a few ulps
    either side of the margin); the radius is ``V²/min(g·tan(bank), 4ζ²V²/L1)``.
    """
    if not (math.isfinite(bank_margin_deg) and 0.0 <= bank_margin_deg < 90.0):
        raise InputError("must be in [0, 90) degrees", field="bank_margin_deg")
    if not (math.isfinite(sagitta_m) and sagitta_m > 0.0):
        raise InputError("must be a positive number", field="sagitta_m")
    v = settings.airspeed_mps * eas2tas(altitude_amsl_m)
    zeta, period = settings.damping, settings.period_s
    l1 = zeta * period * v / math.pi
    a_l1 = 4.0 * zeta * zeta * v * v / l1
    limit = min(settings.roll_limit_deg, 89.0)  # float32 noise above 89 (within) is 89
    bank = math.radians(limit - min(bank_margin_deg, limit / 2.0))
    a_bank = G_MPS2 * math.tan(bank)
    limited_by = "bank limit" if a_bank <= a_l1 else "L1 authority"
    radius = v * v / min(a_bank, a_l1)
    if settings.autopilot == "ardupilot":
        acceptance = max(1, min(PARAM2_MAX_M, round(l1 / 2.0)))
        spacing = min(chord_for_sagitta(radius, sagitta_m), float(acceptance))
    else:  # PX4 switches legs at its own look-ahead; param2 would only shrink it
        acceptance = 0
        spacing = chord_for_sagitta(radius, sagitta_m)
    crosstrack_ok = l1 <= radius
    fixes: list[str] = []
    p = settings.period_name
    if not crosstrack_ok:
        period_max = math.pi * radius / (zeta * v)
        fixes.append(f"set {p} to {math.floor(period_max)} s or less (look-ahead "
                     f"{zeta * math.floor(period_max) * v / math.pi:.0f} m ≤ radius "
                     f"{radius:.0f} m)")
    if limited_by == "L1 authority":
        fixes.append(f"{p} {period:g} s limits the turn to {a_l1:.1f} m/s² "
                     f"(radius {radius:.0f} m); lowering it lets the bank limit decide")
    if crosstrack_ok:
        verdict = f"{p} {period:g} s: look-ahead {l1:.0f} m ≤ turn radius {radius:.0f} m"
    else:
        verdict = (f"{p} {period:g} s: look-ahead {l1:.0f} m is longer than the turn radius "
                   f"{radius:.0f} m, so the aircraft swings outside the arcs")
    return GuidancePlan(v, l1, a_l1, a_l1 * CAPTURE_SIN, a_bank, radius, limited_by,
                        acceptance, spacing, crosstrack_ok, verdict, tuple(fixes))


def densify(pieces: Sequence[Piece], max_chord_m: float,
            max_sagitta_m: float | None = None) -> list[Vec3]:
    """Navigation points along ``pieces``: the start, every line's end, and each arc split
    into equal angles with chords of at most ``max_chord_m`` (and sagitta at most
    ``max_sagitta_m`` on the arc's own radius, if given)."""
    if not (math.isfinite(max_chord_m) and max_chord_m > 0.0):
        raise InputError("must be a positive number", field="max_chord_m")
    if max_sagitta_m is not None and not (math.isfinite(max_sagitta_m) and max_sagitta_m > 0.0):
        raise InputError("must be a positive number", field="max_sagitta_m")
    if not pieces:
        raise InputError("no pieces to densify", field="pieces")
    dense = geometry_densify(pieces, math.inf if max_sagitta_m is None else max_sagitta_m,
                             max_chord_m=max_chord_m)
    return [pieces[0].start] + [p.point for p in dense.points]
