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
    #: the roll controller's time constant (ArduPlane RLL2SRV_TCONST); 0, the paper's model:
    #: the bank changes at once, so a γ's two arcs may meet with opposite curvature
    roll_time_const_s: float = 0.0
    #: the roll-rate limit (ArduPlane RLL2SRV_RMAX, °/s); 0: none
    roll_rate_max_deg_s: float = 0.0
    #: the share of the coordinated turn's lateral acceleration the airframe keeps in a
    #: sustained turn (the slip); 1, the paper's model. A γ's long arcs are planned at the
    #: radius divided by it (``Corner.gamma_radius_m``)
    sustained_turn_fraction: float = 1.0
    #: the radius of every turn of a reversal's loop and of a non-planar loop (None, the
    #: paper's: Eq. 2's rv). A plan at a load factor below the airframe's (a flyable plan's
    #: arcs at the guidance's look-ahead) would otherwise loop at a far larger rv than the
    #: aircraft needs
    loop_radius_m: float | None = None

    def __post_init__(self) -> None:
        if self.loop_radius_m is not None and not (math.isfinite(self.loop_radius_m)
                                                   and self.loop_radius_m > 0.0):
            raise ValueError(f"loop radius must be a positive number, got {self.loop_radius_m}")
        if not (math.isfinite(self.sustained_turn_fraction)
                and 0.0 < self.sustained_turn_fraction <= 1.0):
            raise ValueError("sustained turn fraction must be in (0, 1], got "
                             f"{self.sustained_turn_fraction}")
        for name in ("roll_time_const_s", "roll_rate_max_deg_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a number ≥ 0, got {v}")
        if not (math.isfinite(self.airspeed_mps) and self.airspeed_mps > 0.0):
            raise ValueError(f"airspeed must be a positive number, got {self.airspeed_mps}")
        if not (math.isfinite(self.max_load_factor) and self.max_load_factor > 1.0):
            raise ValueError(f"max load factor η must be > 1, got {self.max_load_factor}")

    @classmethod
    def from_bank(cls, airspeed_mps: float, bank_rad: float) -> Vehicle:
        """The vehicle whose level turn is flown at bank angle ``bank_rad`` (η = 1/cos φ)."""
        return cls(airspeed_mps, 1.0 / math.cos(bank_rad))

    @property
    def bank_rad(self) -> float:
        """The bank of a level turn at the load factor limit, acos(1/η)."""
        return math.acos(1.0 / self.max_load_factor)

    @property
    def roll_reversal_s(self) -> float:
        """How long the roll controller takes to reverse the bank from +φ to within 10 % of
        −φ (φ = :attr:`bank_rad`): the rate demanded is the bank error over the time constant
        T, inside the rate limit p, so the error 2φ falls at p until it is p·T, then
        exponentially with T: ``t = (2φ − pT)/p + T·ln(min(2φ, pT)/(0.2φ))``. 0 when T is 0."""
        t_c = self.roll_time_const_s
        if t_c == 0.0:
            return 0.0
        error = 2.0 * self.bank_rad
        p = math.radians(self.roll_rate_max_deg_s) if self.roll_rate_max_deg_s > 0 else math.inf
        limited = max(0.0, (error - p * t_c) / p) if math.isfinite(p) else 0.0
        return limited + t_c * math.log(max(1.0, min(error, p * t_c) / (0.1 * error)))

    @property
    def neck_m(self) -> float:
        """The straight a γ-trajectory flies between its two arcs while the bank reverses:
        :attr:`roll_reversal_s` at the airspeed."""
        return self.airspeed_mps * self.roll_reversal_s

    @property
    def rh_m(self) -> float:
        """Eq. 1: horizontal minimum turn radius ``va²/(g√(η²−1))``."""
        return self.airspeed_mps**2 / (self.g * math.sqrt(self.max_load_factor**2 - 1.0))

    @property
    def rv_m(self) -> float:
        """Eq. 2: vertical minimum turn radius ``va²/(g(η−1))``."""
        return self.airspeed_mps**2 / (self.g * (self.max_load_factor - 1.0))

    @property
    def loop_rv_m(self) -> float:
        """The radius of a loop's turns: :attr:`loop_radius_m` where set, else Eq. 2's rv."""
        return self.rv_m if self.loop_radius_m is None else self.loop_radius_m

    def radius_at_inclination(self, theta_rad: float) -> float:
        """Eq. 5: ``r(θ) = va²/(g(√(η²−1+sin²θ) − sin θ))`` on a plane inclined by θ."""
        s = math.sin(theta_rad)
        return self.airspeed_mps**2 / (
            self.g * (math.sqrt(self.max_load_factor**2 - 1.0 + s * s) - s))

    def radius_for_normal(self, u: Vec3) -> float:
        """Eq. 5 for the plane with unit normal ``u`` (θ = acos|u_z|)."""
        uz = min(1.0, abs(u[2]))
        return self.radius_at_inclination(math.acos(uz))


@dataclass(frozen=True, slots=True)
class Flyable:
    """What a flyable plan respects beyond the paper's vehicle (issue 14 item 1): the roll
    controller (RLL2SRV_TCONST, RLL2SRV_RMAX °/s, 0: no limit), which sizes each γ's neck, and
    the share of the coordinated turn the airframe keeps in a sustained turn, which sizes its
    arcs. The defaults are the paper's: instantaneous roll, coordinated turns."""

    roll_time_const_s: float = 0.0
    roll_rate_max_deg_s: float = 0.0
    sustained_turn_fraction: float = 1.0

    #: the loops' turn radius (:attr:`Vehicle.loop_radius_m`; None: Eq. 2)
    loop_radius_m: float | None = None

    def vehicle(self, airspeed_mps: float, max_load_factor: float) -> Vehicle:
        return Vehicle(airspeed_mps, max_load_factor, roll_time_const_s=self.roll_time_const_s,
                       roll_rate_max_deg_s=self.roll_rate_max_deg_s,
                       sustained_turn_fraction=self.sustained_turn_fraction,
                       loop_radius_m=self.loop_radius_m)


#: the paper's construction (algorithm.md)
PAPER = Flyable()
