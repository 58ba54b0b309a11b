"""The autopilots' parameter names and their firmware defaults, in one place.

``ARDUPLANE_DEFAULTS`` are what ArduPlane (V4.7.0-dev; ``ArduPlane/config.h``,
``ArduPlane/Parameters.cpp``, ``AP_L1_Control``, ``AP_RollController``, ``AP_TECS``) uses when a
parameter was never set. ``SITL_PLANE`` is what ArduPilot's SITL ``plane`` model reports (its
``plane.parm`` over those defaults): the values the real SITL flights behind the calibration
recorded, and what the simulated vehicle ships. ``PX4_DEFAULTS`` likewise for PX4's fixed-wing
guidance. ``GUIDANCE_PARAMETERS`` names what ``sync`` reads to plan and to predict the flight.

:func:`resolve` fills what a vehicle did not answer with the firmware default and says which,
so that no default is ever used silently.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

ARDUPLANE_DEFAULTS: Mapping[str, float] = MappingProxyType({
    "AIRSPEED_CRUISE": 12.0,  # config.h AIRSPEED_CRUISE
    "AIRSPEED_MIN": 9.0,  # AIRSPEED_FBW_MIN
    "AIRSPEED_MAX": 22.0,  # AIRSPEED_FBW_MAX
    "ROLL_LIMIT_DEG": 45.0,
    "PTCH_LIM_MAX_DEG": 20.0,
    "PTCH_LIM_MIN_DEG": -25.0,
    "NAVL1_PERIOD": 17.0,
    "NAVL1_DAMPING": 0.75,
    "NAVL1_XTRACK_I": 0.02,
    "NAVL1_LIM_BANK": 0.0,
    "WP_RADIUS": 90.0,
    "WP_MAX_RADIUS": 0.0,
    "WP_LOITER_RAD": 60.0,
    "RLL2SRV_TCONST": 0.5,
    "RLL2SRV_RMAX": 0.0,  # 0: no roll-rate limit
    "TECS_CLMB_MAX": 5.0,
    "TECS_SINK_MAX": 5.0,
    "TECS_TIME_CONST": 5.0,
    "ALT_SLOPE_MIN": 15.0,
    "ALT_SLOPE_MAXHGT": 5.0,
    "ALT_HOLD_RTL": 10000.0,  # cm
})

#: ``Tools/autotest/models/plane.parm`` over the firmware defaults
SITL_PLANE: Mapping[str, float] = MappingProxyType({
    **ARDUPLANE_DEFAULTS,
    "AIRSPEED_CRUISE": 22.0, "AIRSPEED_MIN": 10.0, "AIRSPEED_MAX": 30.0,
    "ROLL_LIMIT_DEG": 65.0, "PTCH_LIM_MAX_DEG": 25.0, "PTCH_LIM_MIN_DEG": -20.0,
    "NAVL1_PERIOD": 15.0, "WP_RADIUS": 50.0, "WP_LOITER_RAD": 80.0,
    "RLL2SRV_TCONST": 0.25, "RLL2SRV_RMAX": 90.0,
})

PX4_DEFAULTS: Mapping[str, float] = MappingProxyType({
    "FW_AIRSPD_TRIM": 15.0, "FW_R_LIM": 50.0, "NPFG_PERIOD": 10.0, "NPFG_DAMPING": 0.7,
})

#: the pre-4.5 names ArduPlane still answers to: (old name, new name, scale old → new)
ARDUPLANE_RENAMED: tuple[tuple[str, str, float], ...] = (
    ("TRIM_ARSPD_CM", "AIRSPEED_CRUISE", 0.01), ("ARSPD_FBW_MIN", "AIRSPEED_MIN", 1.0),
    ("ARSPD_FBW_MAX", "AIRSPEED_MAX", 1.0), ("LIM_ROLL_CD", "ROLL_LIMIT_DEG", 0.01),
    ("GLIDE_SLOPE_MIN", "ALT_SLOPE_MIN", 1.0), ("GLIDE_SLOPE_THR", "ALT_SLOPE_MAXHGT", 1.0),
)

#: what ``sync`` reads: planning (radius, param2) and the predicted flight
GUIDANCE_PARAMETERS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "ardupilot": ("AIRSPEED_CRUISE", "AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG",
                  "NAVL1_PERIOD", "NAVL1_DAMPING", "NAVL1_XTRACK_I", "NAVL1_LIM_BANK", "WP_RADIUS",
                  "WP_MAX_RADIUS", "WP_LOITER_RAD", "RLL2SRV_TCONST", "RLL2SRV_RMAX",
                  "TECS_CLMB_MAX", "TECS_SINK_MAX", "TECS_TIME_CONST", "ALT_SLOPE_MIN",
                  "ALT_SLOPE_MAXHGT"),
    "px4": tuple(PX4_DEFAULTS),
})

DEFAULTS: Mapping[str, Mapping[str, float]] = MappingProxyType({
    "ardupilot": ARDUPLANE_DEFAULTS, "px4": PX4_DEFAULTS})


#: Values a vehicle can mean for the parameters planning rests on (the autopilots' documented
#: ranges, loosened); anything else it answers, or a value that is not finite, is its fault.
PLAUSIBLE: Mapping[str, tuple[float, float]] = MappingProxyType({
    "AIRSPEED_CRUISE": (1.0, 150.0), "ROLL_LIMIT_DEG": (1.0, 89.0),
    "NAVL1_PERIOD": (1.0, 60.0), "NAVL1_DAMPING": (0.1, 2.0), "WP_RADIUS": (0.0, 32767.0),
    "FW_AIRSPD_TRIM": (1.0, 150.0), "FW_R_LIM": (1.0, 89.0), "NPFG_PERIOD": (1.0, 100.0),
    "NPFG_DAMPING": (0.1, 2.0),
})


#: Relative slack at a bound: parameters travel as float32 (24-bit mantissa), so a vehicle set
#: to a bound may answer it a few ulps off (10.000001 for 10).
F32_SLACK = 4 * 2.0 ** -23


def within(v: float, lo: float, hi: float) -> bool:
    """``lo ≤ v ≤ hi`` for a finite ``v``, with float32 noise at either bound accepted."""
    return math.isfinite(v) and lo - abs(lo) * F32_SLACK <= v <= hi + abs(hi) * F32_SLACK


def implausible(read: Mapping[str, float | None]) -> str | None:
    """What is wrong with the parameters a vehicle answered (None: nothing), naming the first
    parameter at fault: a value that is not finite, or one outside :data:`PLAUSIBLE` (float32
    noise at a bound is not outside, :func:`within`)."""
    for name, v in read.items():
        if v is None:
            continue
        lo, hi = PLAUSIBLE.get(name, (-math.inf, math.inf))
        if not within(v, lo, hi):
            where = f", outside [{lo:g}, {hi:g}]" if math.isfinite(v) else ""
            return f"the vehicle's parameter {name} is {v:g}{where}"
    return None


@dataclass(frozen=True, slots=True)
class ResolvedParameters:
    """Parameter values with every gap filled, and the names that were filled."""

    values: Mapping[str, float]
    assumed: tuple[str, ...]  #: names the vehicle did not answer: firmware default used

    def warnings(self) -> list[str]:
        """One sentence per assumed parameter, naming the value used."""
        return [f"parameter {name} did not answer; assumed the firmware default "
                f"{self.values[name]:g}" for name in self.assumed]


def with_renamed(params: Mapping[str, float | None]) -> dict[str, float]:
    """``params`` without ``None``s, pre-4.5 ArduPlane names translated where the new name is
    missing."""
    out = {k: float(v) for k, v in params.items() if v is not None}
    for old, new, scale in ARDUPLANE_RENAMED:
        if new not in out and old in out:
            out[new] = out[old] * scale
    return out


def resolve(autopilot: str, read: Mapping[str, float | None],
            names: tuple[str, ...] | None = None) -> ResolvedParameters:
    """``names`` (default: ``GUIDANCE_PARAMETERS[autopilot]``) from what was ``read``, the
    firmware default for each that is missing or ``None``."""
    if autopilot not in DEFAULTS:
        raise ValueError(f"unknown autopilot {autopilot!r}")
    defaults = DEFAULTS[autopilot]
    have = with_renamed(read)
    wanted = GUIDANCE_PARAMETERS[autopilot] if names is None else names
    values = dict(have)
    assumed = []
    for name in wanted:
        if name not in have:
            values[name] = defaults[name]
            assumed.append(name)
    return ResolvedParameters(MappingProxyType(values), tuple(assumed))
