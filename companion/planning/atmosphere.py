"""Standard gravity and the ISA troposphere's EAS→TAS ratio (what airspeed parameters mean at
altitude)."""

from __future__ import annotations

import math

G_MPS2 = 9.80665  #: standard gravity, as ArduPilot's GRAVITY_MSS

ISA_T0_K = 288.15
ISA_LAPSE_K_PER_M = 0.0065
ISA_EXPONENT = 4.2558797  # g/(R·L) − 1 for the density ratio


#: the last altitude asked and its ratio (a flight model asks for the same altitude several
#: times a step: the physics, then the navigation; one tuple, replaced whole)
_LAST: tuple[float, float] = (math.nan, math.nan)


def eas2tas(altitude_amsl_m: float) -> float:
    """EAS→TAS ratio √(ρ0/ρ) of the ISA troposphere at ``altitude_amsl_m``."""
    global _LAST
    last = _LAST
    if last[0] == altitude_amsl_m:
        return last[1]
    theta = 1.0 - ISA_LAPSE_K_PER_M * altitude_amsl_m / ISA_T0_K
    ratio = 1.0 / math.sqrt(theta**ISA_EXPONENT)
    _LAST = (altitude_amsl_m, ratio)
    return ratio
