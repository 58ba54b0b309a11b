"""Point-mass fixed-wing flight model.

State: position (ENU metres about home), compass heading ψ (radians clockwise from north),
equivalent airspeed, climb rate, roll angle φ and roll rate, and the energy TECS's bank
compensation has put in. A turn at bank φ gives ``ψ̇ = ((k + h)·x − d) / V`` (V the true
airspeed), where x is the coordinated turn's ``(g + a_up)·tanφ`` as the airframe answers it
(following it with a lag, ``turn_response_lag_s``; the lift carries the weight and the vertical
acceleration ``a_up``, its horizontal share turns) and the deficit d follows ``h·x`` with the
slip's lag: sustained, the turn takes ``k·g·tanφ`` (k = 1 for a coordinated turn); as the bank
changes it takes more, ``h`` more of the change, fading with the slip's lag (the rudder mix
yawing the nose into a roll-in). ``h = 1 − k`` with no response lag is a turn coordinated at
the roll-in whose slip builds.

In a bank ArduPlane's TECS adds throttle for the turn's induced drag (TECS_RLL2THR); on the
SITL ``plane`` model (SIM_Plane: thrust ``g/0.7`` per unit throttle, little induced drag) that
is several times what the turn needs, so the plane gains speed, then height, as it rolls into
a steep turn, and TECS's loops take it back over seconds (:func:`energy_step`,
:func:`balance_rate`; with ``Airframe.throttle_limits`` its throttle stops at THR_MAX and
moves at most THR_SLEWRATE, and with ``Airframe.induced_drag`` the turn's load factor adds
SIM_Plane's induced drag): this is why the real plane turns wider in
long steep turns (faster: ``V`` in ``ψ̇``) and harder while it climbs out of the roll-in
(``a_up``).

That energy goes into height as ArduPlane's pitch loop flies it (:func:`tecs_pitch_demand`,
:func:`pitch_step`): TECS demands a pitch from its energy balance, its rate and its
integrator (TECS_PTCH_DAMP, TECS_INTEG_GAIN); the pitch controller (AP_PitchController) follows
the demand over PTCH2SRV_TCONST and adds the body pitch rate of a coordinated turn
(PTCH2SRV_RLL), which the slipping SITL plane does not turn at, so its nose rises ~4° above
the demand in a 55° bank; the flight path follows the nose (SIM_Plane's lift, ~0.05 s) less
the nose rise a level turn needs.

Roll follows ArduPlane's roll controller (``AP_RollController``): the rate demanded is the bank
error over RLL2SRV_TCONST, inside ±RLL2SRV_RMAX, the bank read one control loop late (50 Hz);
its rate PID filters that target at 3 Hz, and the airframe's roll rate follows the filtered
target with a first-order lag (its rate loop and inertia), so a steep roll-in overshoots the
demand by a few degrees as the real plane's does; climb rate follows its command with
a first-order lag inside the climb/sink limits; true airspeed is the equivalent airspeed times
EAS2TAS of the ISA atmosphere at the current altitude, and the energy's kinetic part. A
constant wind adds to the air-relative velocity. Fixed time step, semi-implicit Euler,
deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

from companion.planning.atmosphere import G_MPS2, eas2tas
from companion.planning.vehicle import PAPER, Flyable


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a positive number, got {value}")


@dataclass(frozen=True, slots=True)
class Airframe:
    """How the airframe answers its commands.

    The defaults are the values fitted to real ArduPlane SITL flights of its ``plane`` model:
    the turn (efficiency, roll-in gain, slip and response lags) on the instrumented flights
    ``loiters`` and ``zigzag`` of ``tests/data/real-instrumented/`` (``benchmarks/
    fit_airframe.py``: the course the model turns through at the logged roll and speed, over
    4 s windows, with the lift carrying the climb of the energy the bank puts in as the pitch
    loop flies it), held to the flights left out of it by ``tests/test_real_instrumented.py``;
    the energy's and the pitch loop's constants are SIM_Plane's and ArduPlane's firmware
    defaults (not fitted; the nose held to the logged pitch less the logged TECS demand on
    flights left out of every fit, ``tests/test_real_instrumented.py``);
    the lag of the roll rate behind the roll controller's filtered rate target by
    ``benchmarks/fit_airframe.py`` on the same two flights (the model's roll driven by the
    logged nav_roll, against the logged roll; the filter and the loop's latency are
    ArduPlane's); the airspeed ratio by ``benchmarks/calibrate_sim.py`` on whole flights
    (``tests/test_sim_calibration.py``).
    """

    #: the lag of the roll rate behind the roll controller's (filtered) rate target: the rate
    #: loop and the airframe's roll inertia together
    roll_rate_lag_s: float = 0.121
    #: AP_RollController's rate PID filters its target (AC_PID ``filt_T_hz``: 3 Hz, the
    #: roll controller's default; 0: no filter)
    roll_rate_target_hz: float = 3.0
    #: how old the roll is that the rate demand is computed from: one control loop of
    #: ArduPlane's (SCHED_LOOP_RATE 50 Hz), the attitude read before the servos it sets act
    #: (0: none)
    roll_loop_delay_s: float = 0.02
    climb_time_constant_s: float = 1.0
    speed_time_constant_s: float = 3.0
    #: flown over commanded airspeed (measured: the SITL plane holds its target 3.3 % high)
    airspeed_ratio: float = 1.033
    #: the lateral acceleration of a sustained turn at bank φ as a fraction of the
    #: coordinated turn's ``g·tanφ`` (the SITL plane slips: 0.74 in its loiters and turns; its
    #: side force at the sideslip its yaw damping leaves, SIM_Plane's ``c_y_b``)
    turn_efficiency: float = 0.7475
    #: how long the slip takes to build after a change of bank (the deficit follows
    #: ``rollin_gain·g·tanφ`` with this lag)
    slip_time_constant_s: float = 0.1352
    #: the share of a change of ``g·tanφ`` the turn takes beyond ``turn_efficiency`` while the
    #: slip builds (None: ``1 − turn_efficiency``, a turn coordinated at the roll-in). The SITL
    #: plane's is 1.75: as it rolls in, its rudder mix (KFF_RDDRMIX) yaws it into the turn
    #: harder than the bank alone would, for a few tenths of a second
    rollin_gain: float | None = 1.7538
    #: the lag of the turn behind the bank (0: none)
    turn_response_lag_s: float = 0.1352
    #: the flight-path angle of a NAV_TAKEOFF's climb at full throttle (not a parameter:
    #: measured on the SITL plane's takeoffs, 9.9 m/s up at 26.5 m/s over the ground, the same
    #: on every flight of the team's data; TECS_CLMB_MAX does not limit it)
    takeoff_climb_angle_deg: float = 20.5
    #: SIM_Plane's thrust at full throttle over the weight (``thrust_scale``: the weight over
    #: ``hover_throttle`` 0.7)
    thrust_to_weight: float = 1.0 / 0.7
    #: the throttle that holds the cruise airspeed level (TRIM_THROTTLE of the ``plane``
    #: model, 50 %; its real flights hold 48–50 %): the drag at cruise over the full thrust
    trim_throttle: float = 0.5
    #: TECS's gains as the SITL plane flies them (ArduPlane's firmware defaults; not read from
    #: the vehicle): TECS_RLL2THR (the throttle it adds in a bank, 0: none), TECS_THR_DAMP,
    #: TECS_INTEG_GAIN, TECS_SINK_MIN
    tecs_roll_comp: float = 10.0
    tecs_thr_damp: float = 0.5
    tecs_integ_gain: float = 0.3
    tecs_sink_min_mps: float = 2.0
    #: the throttle TECS can command (ArduPlane's firmware defaults: THR_MAX 100 %, THR_MIN
    #: 0 %) and how fast its demand may move (THR_SLEWRATE, 100 % of that range a second:
    #: AP_TECS limits the rate of its PD and feed-forward throttle by it), on top of the
    #: throttle the commanded climb holds (measured on the instrumented flights: the real
    #: throttle stops at 100 % in 62–68° roll-ins and never moves more than 10 % in 0.1 s);
    #: False: a throttle without either limit
    throttle_limits: bool = True
    throttle_max: float = 1.0
    throttle_min: float = 0.0
    throttle_slew_per_s: float = 1.0
    #: SIM_Plane's ``plane``: its induced drag ``c_lift²/(π·oswald·AR)`` at the load factor
    #: of a turn (mass 2.0 kg, wing area ``s`` 0.45 m², span ``b`` 1.88 m, ``oswald`` 0.9);
    #: the drag of level flight is the trim throttle's (measured: 0.092 ± 0.008 m/s² more drag
    #: on the loiters' steady 45–55° circles, where it gives 0.091; False: no more drag in a
    #: turn)
    induced_drag: bool = True
    wing_loading_kg_m2: float = 2.0 / 0.45
    aspect_ratio: float = 1.88 ** 2 / 0.45
    oswald: float = 0.9
    #: whether the lift carries the vertical acceleration as well as the weight, its horizontal
    #: share turning (``(g + a_up)·tanφ``; False: ``g·tanφ``, the airframe of before)
    lift_carries_climb: bool = True
    #: ArduPlane's pitch controller (``AP_PitchController``): PTCH2SRV_RLL, the share of a
    #: coordinated turn's body pitch rate it adds to its rate demand (firmware default 1.0; 0:
    #: the nose holds TECS's pitch demand, the airframe of before), and PTCH2SRV_TCONST, the
    #: pitch error's time constant (0.5 s, the firmware default; the SITL ``plane`` model's
    #: parameter file sets 0.25, not read back in the recorded flights, and at 0.25 this
    #: model's nose leaves the logged pitch's tolerance on both held-out pitch flights and the
    #: calibration loses two held-out flights: 0.5 stands as the model's effective value, a
    #: sign that its nose in a roll-in is not yet the real one's, README). The SITL plane turns
    #: at ``turn_efficiency`` of the coordinated rate, so the feed-forward raises the nose
    #: (:func:`pitch_step`)
    pitch_roll_ff: float = 1.0
    pitch_time_const_s: float = 0.5
    #: SIM_Plane's ``plane``: lift coefficient at zero angle of attack and its slope per
    #: radian (``c_lift_0``, ``c_lift_a``), the wing loading (``mass / s``, kg/m²): the nose
    #: rise a level turn needs and how fast the flight path follows the nose
    lift_0: float = 0.56
    lift_slope_per_rad: float = 6.9
    #: TECS's pitch loop on the rate of its energy balance: its damping TECS_PTCH_DAMP
    #: (firmware default 0.3) and its integrator at TECS_INTEG_GAIN (``tecs_integ_gain``),
    #: :func:`height_rate_step` (False: the balance error over TECS_TIME_CONST alone, the
    #: airframe of before)
    tecs_pitch_loop: bool = True
    tecs_ptch_damp: float = 0.3

    def __post_init__(self) -> None:
        for name in ("roll_rate_lag_s", "climb_time_constant_s", "speed_time_constant_s",
                     "airspeed_ratio", "turn_efficiency", "slip_time_constant_s",
                     "takeoff_climb_angle_deg", "thrust_to_weight", "trim_throttle",
                     "tecs_sink_min_mps", "pitch_time_const_s", "lift_slope_per_rad",
                     "wing_loading_kg_m2", "aspect_ratio", "oswald"):
            _positive(name, getattr(self, name))
        if self.rollin_gain is not None and not (math.isfinite(self.rollin_gain)
                                                 and self.rollin_gain >= 0.0):
            raise ValueError(f"rollin_gain must be a number ≥ 0, got {self.rollin_gain}")
        for name in ("turn_response_lag_s", "tecs_roll_comp", "tecs_thr_damp",
                     "tecs_integ_gain", "pitch_roll_ff", "tecs_ptch_damp", "lift_0",
                     "throttle_slew_per_s", "roll_rate_target_hz", "roll_loop_delay_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a number ≥ 0, got {v}")
        if not (0.0 <= self.throttle_min < self.trim_throttle < self.throttle_max <= 1.0):
            raise ValueError("throttle limits must hold 0 ≤ throttle_min < trim_throttle < "
                             "throttle_max ≤ 1")
        if self.takeoff_climb_angle_deg >= 90.0:
            raise ValueError("takeoff_climb_angle_deg must be below 90°")

    @property
    def excess_gain(self) -> float:
        """h: :attr:`rollin_gain`, or ``1 − turn_efficiency`` when it is None."""
        return 1.0 - self.turn_efficiency if self.rollin_gain is None else self.rollin_gain


@dataclass(frozen=True, slots=True)
class Wind:
    """A constant wind, the velocity of the air over the ground (m/s, east and north)."""

    east_mps: float = 0.0
    north_mps: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.east_mps) and math.isfinite(self.north_mps)):
            raise ValueError("wind components must be finite")


CALM = Wind()


@dataclass(frozen=True, slots=True)
class Command:
    """What the autopilot asks of the airframe: roll (rad, right wing down positive), climb
    rate (m/s, already inside the climb/sink limits) and equivalent airspeed (m/s); and the
    roll controller's time constant (RLL2SRV_TCONST) and rate limit (RLL2SRV_RMAX, ``inf``
    for none) that turn the roll command into a rate demand."""

    roll_rad: float
    climb_rate_mps: float
    eas_mps: float
    roll_time_const_s: float = 0.25
    roll_rate_max_rad_s: float = math.radians(90.0)
    #: TECS_TIME_CONST and TECS_CLMB_MAX: how TECS's throttle answers an energy error
    tecs_time_const_s: float = 5.0
    climb_max_mps: float = 5.0


_STATE_FINITE = ("t_s", "east_m", "north_m", "up_m", "heading_rad", "climb_rate_mps",
                 "roll_rate_target_rad_s", "throttle_pdff",
                 "roll_rad", "roll_rate_rad_s", "turn_deficit_mps2", "energy_m2s2",
                 "energy_rate_error_m2s3", "energy_integrator_m2s3", "energy_height_m2s2",
                 "energy_height_rate_m2s3", "pitch_rad", "path_rad", "pitch_demand_rad",
                 "pitch_integrator_m2s3")


@dataclass(frozen=True, slots=True)
class AircraftState:
    """Aircraft state. ``heading_rad`` is the compass heading of the air-relative velocity;
    ``turn_deficit_mps2`` how much of the coordinated turn's lateral acceleration the slip
    takes away; ``bank_accel_mps2`` the coordinated turn's ``g·tanφ`` as the turn follows it
    (None: the bank's own, as in a steady turn)."""

    t_s: float
    east_m: float
    north_m: float
    up_m: float
    heading_rad: float
    eas_mps: float
    climb_rate_mps: float = 0.0
    roll_rad: float = 0.0
    roll_rate_rad_s: float = 0.0
    #: the roll controller's rate target after its filter (Airframe.roll_rate_target_hz)
    roll_rate_target_rad_s: float = 0.0
    turn_deficit_mps2: float = 0.0
    bank_accel_mps2: float | None = None
    #: the specific energy (m²/s²) TECS's throttle has put in beyond its demand (its bank
    #: compensation, :func:`energy_step`); the energy rate error as TECS filters it and
    #: TECS's throttle integrator (m²/s³); the part of it TECS's pitch loop has put into
    #: height (the rest is in speed) and the rate it does so
    energy_m2s2: float = 0.0
    energy_rate_error_m2s3: float = 0.0
    energy_integrator_m2s3: float = 0.0
    #: TECS's PD and feed-forward throttle beyond the trim throttle (the part THR_SLEWRATE
    #: limits the rate of: :func:`energy_step`; without the limits, as demanded)
    throttle_pdff: float = 0.0
    energy_height_m2s2: float = 0.0
    energy_height_rate_m2s3: float = 0.0
    #: the nose and the flight path beyond where they hold the commanded climb (the energy
    #: beyond TECS's demand goes into height at ``g·V·sin(path)``, :func:`pitch_step`), TECS's
    #: pitch demand for that energy and its pitch integrator (m²/s³, :func:`tecs_pitch_demand`)
    pitch_rad: float = 0.0
    path_rad: float = 0.0
    pitch_demand_rad: float = 0.0
    pitch_integrator_m2s3: float = 0.0

    def __post_init__(self) -> None:
        # one sum is finite when every term is (NaN and ±inf carry through it); it runs at
        # every physics step, so the field by field check is left for when it is not
        if not math.isfinite(self.t_s + self.east_m + self.north_m + self.up_m
                             + self.heading_rad + self.climb_rate_mps + self.roll_rad
                             + self.roll_rate_target_rad_s + self.throttle_pdff
                             + self.roll_rate_rad_s + self.turn_deficit_mps2 + self.energy_m2s2
                             + self.energy_rate_error_m2s3 + self.energy_integrator_m2s3
                             + self.energy_height_m2s2 + self.energy_height_rate_m2s3
                             + self.pitch_rad + self.path_rad + self.pitch_demand_rad
                             + self.pitch_integrator_m2s3):
            for name in _STATE_FINITE:
                if not math.isfinite(getattr(self, name)):
                    raise ValueError(f"aircraft state {name} must be finite")
        if self.bank_accel_mps2 is not None and not math.isfinite(self.bank_accel_mps2):
            raise ValueError("aircraft state bank_accel_mps2 must be finite")
        if not (math.isfinite(self.eas_mps) and self.eas_mps > 0.0):
            _positive("eas_mps", self.eas_mps)

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.east_m, self.north_m, self.up_m)

    @property
    def energy_height_m(self) -> float:
        """The height the energy beyond TECS's demand holds."""
        return self.energy_height_m2s2 / G_MPS2

    @property
    def vertical_speed_mps(self) -> float:
        """The climb rate flown: the commanded one's and the energy's."""
        return self.climb_rate_mps + self.energy_climb_rate_mps

    @property
    def energy_climb_rate_mps(self) -> float:
        """The climb rate of TECS's pitch loop moving the energy into height."""
        return self.energy_height_rate_m2s3 / G_MPS2

    def tas_mps(self, home_amsl_m: float, airframe: Airframe) -> float:
        tas = self.eas_mps * airframe.airspeed_ratio * eas2tas(home_amsl_m + self.up_m)
        if self.energy_m2s2 == 0.0 and self.energy_height_m2s2 == 0.0:
            return tas
        return with_kinetic(tas, self.energy_m2s2 - self.energy_height_m2s2)

    def ground_velocity(self, home_amsl_m: float, airframe: Airframe,
                        wind: Wind = CALM) -> tuple[float, float, float]:
        """Velocity over the ground (east, north, up) in m/s."""
        return self.velocity_at(self.tas_mps(home_amsl_m, airframe), wind)

    def velocity_at(self, tas: float, wind: Wind = CALM) -> tuple[float, float, float]:
        """Velocity over the ground (east, north, up) in m/s at the true airspeed ``tas``
        (:meth:`tas_mps`)."""
        vu = self.vertical_speed_mps
        vh = math.sqrt(max(tas * tas - vu * vu, 0.0))
        return (vh * math.sin(self.heading_rad) + wind.east_mps,
                vh * math.cos(self.heading_rad) + wind.north_mps, vu)


def with_kinetic(tas_mps: float, kinetic_m2s2: float) -> float:
    """The true airspeed with ``kinetic_m2s2`` of specific kinetic energy more than at
    ``tas_mps`` (the energy the bank's throttle has put into speed), at least 1 m/s."""
    v2 = tas_mps * tas_mps + 2.0 * kinetic_m2s2
    return math.sqrt(1.0 if v2 < 1.0 else v2)  # max(v2, 1.0) written out (step's note)


_TWO_PI = 2.0 * math.pi

def slot_writer(cls: type, recheck: str = "True") -> Callable[[tuple], Any]:
    """A function ``new(values)`` giving ``cls(*values)`` for a frozen slots dataclass (every
    field, in order), checked as its constructor checks it (``__post_init__``), the fields
    written straight into their slots: the frozen dataclass's ``__init__`` goes through
    ``object.__setattr__`` field by field (half of a physics step's time; 7 of a TECS update's
    9 µs), here one written-out call per slot (generated from the fields, as dataclasses
    writes its ``__init__``: a loop over them costs a quarter more). ``recheck``: when
    ``__post_init__`` runs, an expression of ``values`` (with ``isfinite`` and ``sum``) that
    is false only where the check is known to pass; by default always (a class without one:
    never)."""
    names = [f.name for f in fields(cls)]
    check = (f"    if {recheck}:\n        obj.__post_init__()\n"
             if hasattr(cls, "__post_init__") else "")
    src = ("def new(values):\n    obj = new_object(cls)\n"
           + "".join(f"    set_{k}(obj, values[{k}])\n" for k in range(len(names)))
           + check + "    return obj\n")
    namespace: dict = {"new_object": object.__new__, "cls": cls, "isfinite": math.isfinite,
                       "sum": sum, **{f"set_{k}": getattr(cls, name).__set__
                                      for k, name in enumerate(names)}}
    exec(compile(src, f"<slot_writer {cls.__name__}>", "exec"), namespace)  # noqa: S102
    return namespace["new"]


def _state_recheck() -> str:
    """``_new_state``'s shortcut of the check: every value a number whose sum is finite (so
    is each) and a positive ``eas_mps`` is what ``AircraftState.__post_init__`` accepts;
    anything else goes through it, which raises as the constructor does."""
    names = [f.name for f in fields(AircraftState)]
    bank, eas = names.index("bank_accel_mps2"), names.index("eas_mps")
    return f"values[{bank}] is None or not (isfinite(sum(values)) and values[{eas}] > 0.0)"


#: ``AircraftState(*values)``, written into its slots (:func:`slot_writer`)
_new_state = slot_writer(AircraftState, _state_recheck())

#: ISA sea-level air density (kg/m³)
AIR_DENSITY_SL_KG_M3 = 1.225

#: TECS's filter on the energy rate error (AP_TECS: a first-order filter of 0.5 s)
ENERGY_RATE_FILTER_S = 0.5


def energy_step(state: AircraftState, roll_rad: float, tas_mps: float, cmd: Command,
                dt_s: float, airframe: Airframe) -> tuple[float, float, float, float]:
    """The energy TECS's throttle puts in beyond its demand, one step on: (energy, the
    filtered rate error, the integrator, the PD and feed-forward throttle beyond trim).

    AP_TECS adds ``TECS_RLL2THR·(1/cos²φ − 1)`` to its energy-rate demand in a bank (for the
    induced drag of the turn) and turns an energy-rate demand into throttle at
    ``(TECS_CLMB_MAX + TECS_SINK_MIN)·g`` per unit of throttle, with feedback on the energy
    error (over TECS_TIME_CONST, the rate error damped by TECS_THR_DAMP after a 0.5 s filter,
    an integrator at TECS_INTEG_GAIN) and on the height half of it (``SPEdot_dem``). SIM_Plane's
    throttle gives ``thrust_to_weight·g·V`` of specific power per unit, several times what
    TECS assumes, and its induced drag is small, so a bank puts energy in (the real plane
    climbs and gains 1–2 m/s as it rolls into a steep turn; TECS takes it back over a few
    seconds); the drag, quadratic in speed, takes back some of what is in speed. The throttle
    puts it into speed; TECS's pitch loop moves it into height (:func:`balance_rate`).

    The throttle is ArduPlane's, inside its limits (``Airframe.throttle_limits``): AP_TECS
    moves its PD and feed-forward throttle by at most THR_SLEWRATE (100 % a second), adds its
    integrator (kept within 10 % of saturating the throttle and half its range) and clamps
    the sum to THR_MIN..THR_MAX, so rolling into a steep turn (the feed-forward alone asks
    for 117 % at 65°) the throttle ramps up in half a second and stops at full: the real
    plane's logged throttle rises ~10 % a tenth of a second and stops at 100 % there."""
    energy = state.energy_m2s2
    t = cmd.tecs_time_const_s
    cos2 = math.cos(roll_rad) ** 2
    cos2 = 0.1 if cos2 < 0.1 else cos2  # max(cos², 0.1) written out (step's note)
    height = state.energy_height_m2s2
    demand = airframe.tecs_roll_comp * (1.0 / cos2 - 1.0) - height / t
    tecs_gain = (cmd.climb_max_mps + airframe.tecs_sink_min_mps) * G_MPS2
    power_per_throttle = airframe.thrust_to_weight * G_MPS2 * tas_mps
    integrator = state.energy_integrator_m2s3 - airframe.tecs_integ_gain * energy / t * dt_s
    # the PD and feed-forward energy-rate demand (m²/s³)
    pd_ff = demand + (airframe.tecs_thr_damp * state.energy_rate_error_m2s3 - energy) / t
    if airframe.throttle_limits:
        pdff, throttle, integrator = _throttle(
            state, pd_ff / tecs_gain, integrator, tecs_gain, dt_s, airframe,
            climb_throttle(state.climb_rate_mps, tas_mps, airframe))
        rate = power_per_throttle * throttle
    else:
        pdff = pd_ff / tecs_gain
        rate = power_per_throttle / tecs_gain * (pd_ff + state.energy_integrator_m2s3)
    kinetic = energy - height
    speed = tas_mps
    if kinetic != 0.0:
        speed = with_kinetic(tas_mps, kinetic)
        rate -= 2.0 * airframe.trim_throttle * airframe.thrust_to_weight * G_MPS2 * (
            speed - tas_mps)
    if airframe.induced_drag:
        rate -= induced_drag_power(1.0 / cos2 - 1.0, speed, state.eas_mps
                                   * airframe.airspeed_ratio * speed / tas_mps, airframe)
    # the rate error against the height half's demand (the bank's share is feed-forward only)
    share = dt_s / ENERGY_RATE_FILTER_S
    error = state.energy_rate_error_m2s3 + (-height / t - rate
                                            - state.energy_rate_error_m2s3) \
        * (share if share < 1.0 else 1.0)  # min(1.0, share) written out (step's note)
    return energy + rate * dt_s, error, integrator, pdff


def induced_drag_power(excess_n2: float, tas_mps: float, eas_mps: float,
                       airframe: Airframe) -> float:
    """The specific power (m²/s³) SIM_Plane's induced drag takes beyond level flight's at a
    load factor n (``excess_n2`` = n² − 1): the drag coefficient's ``c_lift²/(π·oswald·AR)``
    at the lift ``n·m·g``, ``(n² − 1)·(m/S)·g²/(q̄·π·oswald·AR)`` per unit mass, times V
    (q̄ from the equivalent airspeed ``eas_mps``)."""
    qbar = 0.5 * AIR_DENSITY_SL_KG_M3 * eas_mps * eas_mps
    return (excess_n2 * airframe.wing_loading_kg_m2 * G_MPS2 * G_MPS2 * tas_mps
            / (qbar * math.pi * airframe.oswald * airframe.aspect_ratio))


def climb_throttle(climb_rate_mps: float, tas_mps: float, airframe: Airframe) -> float:
    """The throttle beyond trim that holds a commanded climb on SIM_Plane's ``plane``
    (climbing at w takes ``w·g`` of specific power; a unit of throttle gives
    ``thrust_to_weight·g·V``): 0.13 at 4 m/s, where the real plane's logged throttle holds
    60–63 % against 48–50 % level."""
    return climb_rate_mps / (airframe.thrust_to_weight * max(tas_mps, 1.0))


def _throttle(state: AircraftState, pdff: float, integrator: float, tecs_gain: float,
              dt_s: float, airframe: Airframe, climb: float = 0.0
              ) -> tuple[float, float, float]:
    """AP_TECS's throttle inside its limits, beyond the trim throttle and the commanded
    climb's (``climb``, :func:`climb_throttle`): (the PD and feed-forward part after
    THR_SLEWRATE, the throttle flown, the integrator next step, m²/s³). ``pdff`` is the PD
    and feed-forward demand; the integrator flown is the state's."""
    trim, lo, hi = airframe.trim_throttle + climb, airframe.throttle_min, airframe.throttle_max
    # the integrator's limits: within 0.1 of saturating the throttle, and half the range
    amp = 0.5 * (hi - lo)
    integ_hi = max(-amp, min(amp, hi - (trim + pdff) + 0.1)) * tecs_gain
    integ_lo = max(-amp, min(amp, lo - (trim + pdff) - 0.1)) * tecs_gain
    integrator = max(integ_lo, min(integ_hi, integrator))
    if airframe.throttle_slew_per_s > 0.0:
        slew = airframe.throttle_slew_per_s * (hi - lo) * dt_s
        pdff = max(state.throttle_pdff - slew, min(state.throttle_pdff + slew, pdff))
    flown = throttle_flown(pdff, state.energy_integrator_m2s3, tecs_gain, airframe,
                           climb) - trim
    return pdff, flown, integrator


def throttle_flown(pdff: float, integrator_m2s3: float, tecs_gain: float,
                   airframe: Airframe, climb: float = 0.0) -> float:
    """The throttle (0..1) AP_TECS commands from its PD and feed-forward part beyond trim and
    its integrator (m²/s³; ``tecs_gain`` the energy rate per unit of throttle,
    ``(TECS_CLMB_MAX + TECS_SINK_MIN)·g``): their sum on the trim throttle, inside
    THR_MIN..THR_MAX (``Airframe.throttle_limits``)."""
    throttle = airframe.trim_throttle + climb + pdff + integrator_m2s3 / tecs_gain
    if not airframe.throttle_limits:
        return throttle
    return max(airframe.throttle_min, min(airframe.throttle_max, throttle))


def balance_rate(energy: float, height: float, cmd: Command) -> float:
    """TECS's pitch loop's demand (TECS_SPDWEIGHT 1: ``SEBdot_dem = SEB_error /
    TECS_TIME_CONST``): the rate (m²/s³) to move the energy the throttle put into speed into
    height, the balance error (kinetic − potential) over TECS_TIME_CONST."""
    return (energy - 2.0 * height) / cmd.tecs_time_const_s


#: the bank beyond which the pitch controller's turn offset stops growing (AP_PitchController
#: limits the bank it uses to ±80°)
PITCH_FF_BANK_LIMIT_RAD = math.radians(80.0)


def level_turn_nose_rad(roll_rad: float, airframe: Airframe) -> float:
    """How much higher the nose sits in a level turn at ``roll_rad`` than in level flight:
    the lift coefficient ``c_lift_0 + c_lift_a·α`` carries ``1/cosφ`` times the weight, and
    the flight path is ``θ − α·cosφ``, so the nose rises by ``(c_lift_0/c_lift_a)·(1 − cosφ)``."""
    return airframe.lift_0 / airframe.lift_slope_per_rad * (1.0 - math.cos(roll_rad))


def tecs_pitch_demand(state: AircraftState, energy: float, tas_mps: float, cmd: Command,
                      dt_s: float, airframe: Airframe) -> tuple[float, float]:
    """TECS's pitch demand (rad, beyond what it demands for the commanded climb) for the
    energy beyond its demand, and its pitch integrator (m²/s³) one step on.

    TECS demands the pitch ``(SEBdot_dem + TECS_PTCH_DAMP·(SEBdot_dem − SEBdot) + I)/(V·g)``,
    ``SEBdot_dem`` the balance error over TECS_TIME_CONST (:func:`balance_rate`) and ``I``
    integrating ``TECS_INTEG_GAIN·(SEBdot_dem − SEBdot)``; ``SEBdot`` is the balance's rate,
    ``2·(height rate) − (energy rate)``: as the throttle puts the bank's energy into speed TECS
    pitches up at once (the real plane's nav_pitch rises 5–8° within 0.75 s of a steep
    roll-in), and it answers the climb the nose makes. Without the loop (``tecs_pitch_loop``
    False) the demand is the balance error's alone."""
    demand = balance_rate(energy, state.energy_height_m2s2, cmd)
    gain_inv = max(tas_mps, 1.0) * G_MPS2
    if not airframe.tecs_pitch_loop:
        return demand / gain_inv, 0.0
    d = airframe.tecs_ptch_damp
    energy_rate = (energy - state.energy_m2s2) / dt_s
    error = demand - (2.0 * state.energy_height_rate_m2s3 - energy_rate)
    integ = state.pitch_integrator_m2s3 + airframe.tecs_integ_gain * error * dt_s
    return (demand + d * error + integ) / gain_inv, integ


def pitch_step(state: AircraftState, demand_rad: float, roll_rad: float, turn_rate_rad_s: float,
               tas_mps: float, dt_s: float, airframe: Airframe, density_ratio: float
               ) -> tuple[float, float]:
    """The nose (rad, above where it holds the commanded climb) and the flight path it makes,
    one step on, under TECS's pitch demand ``demand_rad`` (:func:`tecs_pitch_demand`).

    ArduPlane's pitch controller demands the body pitch rate ``(θ_dem − θ)/PTCH2SRV_TCONST``
    plus ``PTCH2SRV_RLL·(g/V)·tanφ·sinφ``, the body pitch rate of a coordinated turn at bank
    φ, and its rate loop holds it; the body pitch rate is ``θ̇·cosφ + ψ̇·sinφ`` and the SITL
    plane turns at ``ψ̇`` ≈ 0.74 of the coordinated rate, so the nose follows the demand over
    ``PTCH2SRV_TCONST/cosφ`` and rises above it until the error cancels the feed-forward's
    excess (``PTCH2SRV_TCONST·(1 − k)·(g/V)·tanφ·sinφ``, ~4° at 55°). The lift follows the
    angle of attack within ``V/(q̄·S·c_lift_a/m)`` (~0.05 s on SIM_Plane's ``plane``): the
    flight path follows the nose, less the nose rise a level turn needs
    (:func:`level_turn_nose_rad`). The nose's own pitch is taken as small (``cosθ`` = 1);
    ``density_ratio`` is the air's density over ISA sea level's."""
    sin_phi, cos_phi = math.sin(roll_rad), math.cos(roll_rad)
    if abs(roll_rad) > PITCH_FF_BANK_LIMIT_RAD:  # the bank the offset is computed at
        bank = math.copysign(PITCH_FF_BANK_LIMIT_RAD, roll_rad)
        coordinated = math.tan(bank) * math.sin(bank)
    else:
        coordinated = sin_phi * sin_phi / cos_phi
    offset = airframe.pitch_roll_ff * abs(G_MPS2 / tas_mps * coordinated)
    nose = state.pitch_rad
    rate = ((demand_rad - nose) / airframe.pitch_time_const_s + offset
            - turn_rate_rad_s * sin_phi) / (cos_phi if cos_phi > 0.17 else 0.17)
    nose += rate * dt_s
    target = nose - level_turn_nose_rad(roll_rad, airframe)
    # the lift's lag: V/(q̄·S·c_lift_a/m) = 2·(m/S)/(ρ·V·c_lift_a)
    lift_lag = 2.0 * airframe.wing_loading_kg_m2 / (
        AIR_DENSITY_SL_KG_M3 * density_ratio * tas_mps * airframe.lift_slope_per_rad)
    path = target + (state.path_rad - target) * math.exp(-dt_s / lift_lag)
    return nose, path


@dataclass(frozen=True, slots=True)
class _StepConstants:
    """What :func:`step` works out from the airframe and the step alone, once per pair (the
    same expressions, so the same floats)."""

    alpha: float | None  #: the rate-target filter's gain (None: no filter)
    pitch_model: bool
    roll_comp: bool  #: ``tecs_roll_comp > 0``
    turn_response: float | None  #: ``1 − exp(−dt/turn_response_lag_s)`` (None: no lag)
    slip: float  #: ``1 − exp(−dt/slip_time_constant_s)``
    h: float  #: :attr:`Airframe.excess_gain`
    turn_gain: float  #: ``turn_efficiency + h``


#: the last airframe and step :func:`step` flew and their :class:`_StepConstants` (one
#: tuple, replaced whole)
_LAST_STEP: tuple[Airframe | None, float, _StepConstants | None] = (None, math.nan, None)


def _step_constants(airframe: Airframe, dt_s: float) -> _StepConstants:
    global _LAST_STEP
    last = _LAST_STEP
    if last[0] is airframe and last[1] == dt_s and last[2] is not None:
        return last[2]
    hz = airframe.roll_rate_target_hz
    h = airframe.excess_gain
    out = _StepConstants(
        alpha=dt_s / (dt_s + 1.0 / (2.0 * math.pi * hz)) if hz > 0.0 else None,
        pitch_model=airframe.pitch_roll_ff > 0.0 or airframe.tecs_pitch_loop,
        roll_comp=airframe.tecs_roll_comp > 0.0,
        turn_response=(1.0 - math.exp(-dt_s / airframe.turn_response_lag_s)
                       if airframe.turn_response_lag_s > 0.0 else None),
        slip=1.0 - math.exp(-dt_s / airframe.slip_time_constant_s),
        h=h, turn_gain=airframe.turn_efficiency + h)
    _LAST_STEP = (airframe, dt_s, out)
    return out


def step(state: AircraftState, cmd: Command, dt_s: float, airframe: Airframe,
         home_amsl_m: float, wind: Wind = CALM) -> AircraftState:
    """Advance ``state`` by ``dt_s`` seconds under ``cmd``."""
    # the first-order lags (roll rate, climb, airspeed: a step of ``(target − value)/τ·dt``,
    # never past the target) are written out: this runs at every physics step, and a call
    # costs more than the arithmetic; so are the two-value max and min, as the builtins
    # decide them (``max(a, b)`` is ``b if b > a else a``, ``min(a, b)`` ``b if b < a else a``:
    # the same value for NaN and signed zeros)
    k = _step_constants(airframe, dt_s)
    p_max = cmd.roll_rate_max_rad_s
    roll0, rate0 = state.roll_rad, state.roll_rate_rad_s
    measured = roll0 - rate0 * airframe.roll_loop_delay_s
    rate_demand = (cmd.roll_rad - measured) / cmd.roll_time_const_s
    rate_demand = rate_demand if rate_demand < p_max else p_max
    rate_demand = rate_demand if rate_demand > -p_max else -p_max
    if k.alpha is not None:
        target0 = state.roll_rate_target_rad_s
        rate_demand = target0 + k.alpha * (rate_demand - target0)
    gap = rate_demand - rate0
    move = gap / airframe.roll_rate_lag_s * dt_s
    roll_rate = rate_demand if abs(move) >= abs(gap) else rate0 + move
    roll = roll0 + roll_rate * dt_s
    climb0 = state.climb_rate_mps
    gap = cmd.climb_rate_mps - climb0
    move = gap / airframe.climb_time_constant_s * dt_s
    climb = cmd.climb_rate_mps if abs(move) >= abs(gap) else climb0 + move
    eas0 = state.eas_mps
    gap = cmd.eas_mps - eas0
    move = gap / airframe.speed_time_constant_s * dt_s
    eas = cmd.eas_mps if abs(move) >= abs(gap) else eas0 + move
    eas = eas if eas > 1.0 else 1.0
    scale = eas2tas(home_amsl_m + state.up_m)
    tas0 = eas * airframe.airspeed_ratio * scale
    pitch_model = k.pitch_model
    energy_model = (k.roll_comp or pitch_model or state.energy_m2s2 != 0.0
                    or state.energy_height_m2s2 != 0.0)
    if energy_model:
        energy, energy_error, energy_integ, pdff = energy_step(state, roll, tas0, cmd,
                                                               dt_s, airframe)
        if pitch_model:  # the flight path the pitch loop flies (pitch_step)
            height_rate = G_MPS2 * tas0 * math.sin(state.path_rad)
        else:  # TECS's pitch demand flown at once
            height_rate = balance_rate(energy, state.energy_height_m2s2, cmd)
        height = state.energy_height_m2s2 + height_rate * dt_s
        kinetic = energy - height
        tas = with_kinetic(tas0, kinetic)
    else:
        energy = energy_error = energy_integ = height = height_rate = pdff = 0.0
        tas = tas0
    # the lift carries the weight and the vertical acceleration; its horizontal share turns
    if airframe.lift_carries_climb:
        vertical_accel = (climb - climb0
                          + (height_rate - state.energy_height_rate_m2s3) / G_MPS2) / dt_s
        coordinated = (G_MPS2 + vertical_accel) * math.tan(roll)
    else:
        coordinated = G_MPS2 * math.tan(roll)
    bank = coordinated if state.bank_accel_mps2 is None else state.bank_accel_mps2
    if k.turn_response is not None:
        bank += (coordinated - bank) * k.turn_response
    else:
        bank = coordinated
    deficit0 = state.turn_deficit_mps2
    deficit = deficit0 + (k.h * bank - deficit0) * k.slip
    turn_rate = (k.turn_gain * bank - deficit) / tas
    heading = state.heading_rad + turn_rate * dt_s
    heading = math.remainder(heading, _TWO_PI)
    if energy_model and pitch_model:
        demand, pitch_integ = tecs_pitch_demand(state, energy, tas, cmd, dt_s, airframe)
        nose, path = pitch_step(state, demand, roll, turn_rate, tas, dt_s, airframe,
                                1.0 / (scale * scale))
    else:
        nose = path = demand = pitch_integ = 0.0
    vu = climb + height_rate / G_MPS2
    vh = tas * tas - vu * vu
    vh = math.sqrt(0.0 if vh < 0.0 else vh)
    return _new_state((
        state.t_s + dt_s,
        state.east_m + (vh * math.sin(heading) + wind.east_mps) * dt_s,
        state.north_m + (vh * math.cos(heading) + wind.north_mps) * dt_s,
        state.up_m + vu * dt_s,
        heading, eas, climb, roll, roll_rate, rate_demand, deficit, bank,
        energy, energy_error, energy_integ, pdff, height, height_rate,
        nose, path, demand, pitch_integ))


#: the airframe ``sync``'s encoder pre-compensates its points against, and plans its turns for
#: (:func:`flyable_for`), where the arcs are planned at the L1 look-ahead (banks of 20–30° at
#: NAVL1_PERIOD 15): the defaults of 2026-12-24 before the roll and pitch loops were modelled
#: as AP_RollController and TECS run them (the turn fitted on the instrumented flights with the
#: bank's energy and the lift's share of the climb; no rate-target filter, no control-loop
#: latency, the roll rate's lag 0.137 s; no pitch loop, no turn feed-forward), written out so
#: that the uploads do not move when the forecast's airframe does. The real SITL's flights of
#: the Tracking mission at the defaults lie 0.6–0.7 m RMS (sideways) from its flights of the
#: same items, 1.3–1.5 m from the airframe of before's (:data:`ENCODER_AIRFRAME_STEEP`), which
#: forecast the climbing γ turns 2–3 m tighter than the real plane flew them.
ENCODER_AIRFRAME = Airframe(roll_rate_lag_s=0.137, climb_time_constant_s=1.0,
                            speed_time_constant_s=3.0, airspeed_ratio=1.033,
                            turn_efficiency=0.7445, slip_time_constant_s=0.1475,
                            rollin_gain=1.8712, turn_response_lag_s=0.1475,
                            takeoff_climb_angle_deg=20.5, thrust_to_weight=1.0 / 0.7,
                            trim_throttle=0.5, tecs_roll_comp=10.0, tecs_thr_damp=0.5,
                            tecs_integ_gain=0.3, tecs_sink_min_mps=2.0,
                            lift_carries_climb=True, roll_rate_target_hz=0.0,
                            roll_loop_delay_s=0.0, pitch_roll_ff=0.0, tecs_pitch_loop=False,
                            throttle_limits=False, induced_drag=False)
#: the encoder's airframe where the arcs are at the bank limit's radius (steep turns: the
#: short periods, and ``companion plan``'s turns): the turn fitted before the bank's energy was
#: modelled, and the roll loop it was fitted with then. At NAVL1_PERIOD 7 the real plane turns
#: harder than either airframe (1.4–1.6 m RMS sideways from both, 1.7 m from
#: :data:`ENCODER_AIRFRAME`), and points placed for the bank's energy there flew worse (RMS
#: 1.65 m, a corner 1.9 m off, against 1.46 m and 1.0 m).
ENCODER_AIRFRAME_STEEP = Airframe(turn_efficiency=0.7412, slip_time_constant_s=0.1225,
                                  rollin_gain=2.362, turn_response_lag_s=0.1225,
                                  tecs_roll_comp=0.0, lift_carries_climb=False,
                                  roll_rate_lag_s=0.137, roll_rate_target_hz=0.0,
                                  roll_loop_delay_s=0.0, pitch_roll_ff=0.0,
                                  tecs_pitch_loop=False, throttle_limits=False,
                                  induced_drag=False)


#: the level-turn bank of the planned arcs above which the encoder flies
#: :data:`ENCODER_AIRFRAME_STEEP` (33° at NAVL1_PERIOD 15, 54° at 7 on the SITL plane)
STEEP_BANK_DEG = 45.0


#: how far (RMS, sideways, m) the real ArduPlane SITL flies from :data:`ENCODER_AIRFRAME`'s
#: flight of the same items, over the window the forecast measures (from reaching the item
#: nearest the first corner to reaching the one nearest the path's end): the four instrumented
#: real flights of ``sync``'s Tracking uploads at the defaults, ``after_defaults`` 1.04,
#: ``closedloop_defaults`` 0.79, ``l1radius_defaults`` 0.64, ``sync_defaults`` 0.82 m, pooled
#: (``tests/test_forecast_floor.py`` measures it again). Points pre-compensated against this
#: airframe are flown by the forecast's airframe within 0.2 m of its track, so the forecast
#: carries none of it: it adds it in quadrature (:func:`real_plane_gap_m`).
ENCODER_AIRFRAME_REAL_GAP_M = 0.83


def real_plane_gap_m(airframe: Airframe) -> float:
    """The model's own sideways error against the real plane that the forecast of an upload
    pre-compensated against ``airframe`` (the encoder's) adds in quadrature to the models'
    cross-track RMS: :data:`ENCODER_AIRFRAME_REAL_GAP_M` for :data:`ENCODER_AIRFRAME`; none for
    :data:`ENCODER_AIRFRAME_STEEP` (the short periods), whose uploads the forecast's airframe
    already flies 0.5–0.8 m from the encoder's track, and where the real plane's gap from the
    models (1.2–1.6 m RMS on the instrumented NAVL1_PERIOD 7 flights, at the corner exits) does
    not add to their error: the forecasts of all nine real period-7 flights are within
    −19…+13 % without it (docs/flight-forecast.md)."""
    return ENCODER_AIRFRAME_REAL_GAP_M if airframe is ENCODER_AIRFRAME else 0.0


def encoder_airframe(bank_rad: float) -> Airframe:
    """The airframe the encoder pre-compensates against and plans the turns for, for arcs
    planned at a level-turn bank of ``bank_rad``: :data:`ENCODER_AIRFRAME` up to
    :data:`STEEP_BANK_DEG`, :data:`ENCODER_AIRFRAME_STEEP` above it."""
    return ENCODER_AIRFRAME if math.degrees(bank_rad) <= STEEP_BANK_DEG \
        else ENCODER_AIRFRAME_STEEP


def flyable_for(shape: str, values: Mapping[str, float],
                airframe: Airframe = ENCODER_AIRFRAME_STEEP) -> Flyable:
    """What a plan of ``shape`` is made for: for "flyable", RLL2SRV_TCONST and RLL2SRV_RMAX
    from ``values`` (the vehicle's, ArduPlane's firmware defaults, named, where they did not
    answer) and the sustained turn of the encoder's ``airframe`` (:func:`encoder_airframe`:
    the SITL plane keeps 0.74 of the coordinated turn); :data:`PAPER` for "paper" or an
    autopilot without those parameters."""
    if shape == "paper" or "RLL2SRV_TCONST" not in values:
        return PAPER
    return Flyable(float(values["RLL2SRV_TCONST"]), float(values.get("RLL2SRV_RMAX", 0.0)),
                   airframe.turn_efficiency)
