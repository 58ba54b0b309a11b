"""The vehicle model of Sec. 2: minimum turn radius from airspeed and load factor.

Eq. 1 (horizontal), Eq. 2 (vertical) and Eq. 5 (a plane inclined by θ to the horizontal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.geometry.vec import Vec3
from companion.planning.atmosphere import G_MPS2


@dataclass(frozen=True, slots=True)
class Vehicle:
    """A fixed-wing MAV flying at constant airspeed ``airspeed_mps`` with load factor limit η."""

    airspeed_mps: float
    max_load_factor: float
    g: float = G_MPS2  #: the one g (the paper's tables used 9.81: README "The paper's numbers")

    def __post_init__(self) -> None:
        if not (math.isfinite(self.airspeed_mps) and self.airspeed_mps > 0.0):
            raise ValueError(f"airspeed must be a positive number, got {self.airspeed_mps}")
        if not (math.isfinite(self.max_load_factor) and self.max_load_factor > 1.0):
            raise ValueError(f"max load factor η must be > 1, got {self.max_load_factor}")

    @classmethod
    def from_bank(cls, airspeed_mps: float, bank_rad: float) -> Vehicle:
        """The vehicle whose level turn is flown at bank angle ``bank_rad`` (η = 1/cos φ)."""
        return cls(airspeed_mps, 1.0 / math.cos(bank_rad))

    @property
    def rh_m(self) -> float:
        """Eq. 1: horizontal minimum turn radius ``va²/(g√(η²−1))``."""
        return self.airspeed_mps**2 / (self.g * math.sqrt(self.max_load_factor**2 - 1.0))

    @property
    def rv_m(self) -> float:
        """Eq. 2: vertical minimum turn radius ``va²/(g(η−1))``."""
        return self.airspeed_mps**2 / (self.g * (self.max_load_factor - 1.0))

    def radius_at_inclination(self, theta_rad: float) -> float:
        """Eq. 5: ``r(θ) = va²/(g(√(η²−1+sin²θ) − sin θ))`` on a plane inclined by θ."""
        s = math.sin(theta_rad)
        return self.airspeed_mps**2 / (
            self.g * (math.sqrt(self.max_load_factor**2 - 1.0 + s * s) - s))

    def radius_for_normal(self, u: Vec3) -> float:
        """Eq. 5 for the plane with unit normal ``u`` (θ = acos|u_z|)."""
        uz = min(1.0, abs(u[2]))
        return self.radius_at_inclination(math.acos(uz))
