"""ArduPlane-like guidance: the L1 law, waypoint acceptance, altitude slope and a TECS-like
climb-rate demand. Reimplemented from the published behaviour of ArduPilot (GPL source read,
not copied): ``AP_L1_Control`` (Park, Deyst & How 2004, "A New Nonlinear Guidance Logic for
Trajectory Tracking"), ``ArduPlane/commands_logic.cpp`` ``verify_nav_wp``, ``ArduPlane/
altitude.cpp`` (altitude slope) and ``AP_TECS`` (height demand shaping); see
docs/autopilots.md "How an ArduPlane flies a waypoint path".

Horizontal vectors here are (north, east) pairs, as ArduPilot's NE frame, so that the sign of
``a × b = a.n·b.e − a.e·b.n`` and of the lateral acceleration (positive: turn right) match.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from companion.autopilot.parameters import SITL_PLANE, with_renamed, within
from companion.errors import InputError
from companion.planning.atmosphere import G_MPS2

NE = tuple[float, float]

#: sin of the L1 capture angle: the track is captured at 45° at most
_SIN_CAPTURE = 0.7071
#: the crosstrack integrator only runs within 5° of the track and is clipped at 0.1 rad
_XTRACK_I_BAND_RAD = math.radians(5.0)
_XTRACK_I_CLIP_RAD = 0.1
#: ArduPlane's lowest roll limit when the airspeed margin over stall is small
_MIN_ROLL_LIMIT_RAD = math.radians(25.0)
#: the pitch beyond which roll_command_rad's cos θ stops falling
_PITCH_LIMIT_RAD = math.radians(60)


_SITL = SITL_PLANE

#: ArduPlaneParams field ← ArduPlane parameter name
_FIELDS = {
    "airspeed_cruise_mps": "AIRSPEED_CRUISE", "airspeed_min_mps": "AIRSPEED_MIN",
    "airspeed_max_mps": "AIRSPEED_MAX", "roll_limit_deg": "ROLL_LIMIT_DEG",
    "navl1_period_s": "NAVL1_PERIOD", "navl1_damping": "NAVL1_DAMPING",
    "navl1_xtrack_i": "NAVL1_XTRACK_I", "loiter_bank_limit_deg": "NAVL1_LIM_BANK",
    "wp_radius_m": "WP_RADIUS", "wp_max_radius_m": "WP_MAX_RADIUS",
    "wp_loiter_radius_m": "WP_LOITER_RAD", "roll_time_const_s": "RLL2SRV_TCONST",
    "roll_rate_max_deg_s": "RLL2SRV_RMAX", "climb_max_mps": "TECS_CLMB_MAX",
    "sink_max_mps": "TECS_SINK_MAX", "tecs_time_const_s": "TECS_TIME_CONST",
    "alt_slope_min_m": "ALT_SLOPE_MIN", "alt_slope_threshold_m": "ALT_SLOPE_MAXHGT",
}


@dataclass(frozen=True, slots=True)
class ArduPlaneParams:
    """The ArduPlane parameters the guidance uses (ArduPilot names in the docstrings).

    Defaults are those of ArduPilot's SITL ``plane`` model (``parameters.SITL_PLANE``), the
    aircraft the simulator is calibrated on.
    """

    airspeed_cruise_mps: float = _SITL["AIRSPEED_CRUISE"]  #: AIRSPEED_CRUISE (EAS)
    airspeed_min_mps: float = _SITL["AIRSPEED_MIN"]  #: AIRSPEED_MIN
    airspeed_max_mps: float = _SITL["AIRSPEED_MAX"]  #: AIRSPEED_MAX
    roll_limit_deg: float = _SITL["ROLL_LIMIT_DEG"]  #: ROLL_LIMIT_DEG
    navl1_period_s: float = _SITL["NAVL1_PERIOD"]  #: NAVL1_PERIOD
    navl1_damping: float = _SITL["NAVL1_DAMPING"]  #: NAVL1_DAMPING
    navl1_xtrack_i: float = _SITL["NAVL1_XTRACK_I"]  #: NAVL1_XTRACK_I
    loiter_bank_limit_deg: float = _SITL["NAVL1_LIM_BANK"]  #: NAVL1_LIM_BANK (0: off)
    wp_radius_m: float = _SITL["WP_RADIUS"]  #: WP_RADIUS
    wp_max_radius_m: float = _SITL["WP_MAX_RADIUS"]  #: WP_MAX_RADIUS (0: off)
    wp_loiter_radius_m: float = _SITL["WP_LOITER_RAD"]  #: WP_LOITER_RAD (< 0: counter-clockwise)
    roll_time_const_s: float = _SITL["RLL2SRV_TCONST"]  #: RLL2SRV_TCONST
    roll_rate_max_deg_s: float = _SITL["RLL2SRV_RMAX"]  #: RLL2SRV_RMAX (0: no limit)
    climb_max_mps: float = _SITL["TECS_CLMB_MAX"]  #: TECS_CLMB_MAX
    sink_max_mps: float = _SITL["TECS_SINK_MAX"]  #: TECS_SINK_MAX
    tecs_time_const_s: float = _SITL["TECS_TIME_CONST"]  #: TECS_TIME_CONST
    #: lag of the flown height behind the height demand (not a parameter: TECS's demand
    #: filter and pitch loop together, calibrated on SITL climbs)
    tecs_height_lag_s: float = 3.2
    alt_slope_min_m: float = _SITL["ALT_SLOPE_MIN"]  #: ALT_SLOPE_MIN
    alt_slope_threshold_m: float = _SITL["ALT_SLOPE_MAXHGT"]  #: ALT_SLOPE_MAXHGT
    home_amsl_m: float = 584.0  #: home altitude above mean sea level (SITL's CMAC)

    def __post_init__(self) -> None:
        for name in ("airspeed_cruise_mps", "airspeed_min_mps", "airspeed_max_mps",
                     "roll_limit_deg", "navl1_period_s", "navl1_damping", "climb_max_mps",
                     "sink_max_mps", "tecs_time_const_s", "tecs_height_lag_s",
                     "roll_time_const_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"must be a positive number, got {v}", field=name)
        for name in ("navl1_xtrack_i", "wp_radius_m", "wp_max_radius_m", "alt_slope_min_m",
                     "alt_slope_threshold_m", "roll_rate_max_deg_s", "loiter_bank_limit_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"must be a number ≥ 0, got {v}", field=name)
        if not math.isfinite(self.wp_loiter_radius_m):
            raise InputError("must be finite", field="wp_loiter_radius_m")
        if not math.isfinite(self.home_amsl_m):
            raise InputError("must be finite", field="home_amsl_m")
        if not within(self.roll_limit_deg, 0.0, 89.0):  # float32 noise at 89 is 89
            raise InputError(f"must be at most 89°, got {self.roll_limit_deg:g}",
                             field="roll_limit_deg")

    @classmethod
    def from_autopilot(cls, params: Mapping[str, float | None],
                       defaults: Mapping[str, float] = SITL_PLANE, **overrides: float
                       ) -> ArduPlaneParams:
        """From parameters as ArduPlane names them (the pre-4.5 names too); a missing or
        ``None`` one takes its value from ``defaults`` (the SITL ``plane`` model's unless
        given: pass ``parameters.resolve`` output to use the firmware defaults, named)."""
        have = with_renamed(params)
        kw: dict[str, float] = {field: float(have.get(name, defaults[name]))
                                for field, name in _FIELDS.items()}
        kw.update(overrides)
        return cls(**kw)

    def to_autopilot(self) -> dict[str, float]:
        """The ArduPlane parameters these values stand for."""
        return {name: float(getattr(self, field)) for field, name in _FIELDS.items()}

    @property
    def roll_rate_max_rad_s(self) -> float:
        """RLL2SRV_RMAX in rad/s, ``inf`` when 0 (no limit)."""
        r = self.roll_rate_max_deg_s
        return math.radians(r) if r > 0.0 else math.inf

    @property
    def k_l1(self) -> float:
        """The L1 gain ``4ζ²`` that gives the damping ζ."""
        return 4.0 * self.navl1_damping**2

    def l1_distance_m(self, groundspeed_mps: float) -> float:
        """The L1 look-ahead ``ζ·T·V/π``."""
        return self.navl1_damping * self.navl1_period_s * groundspeed_mps / math.pi


# ---------------------------------------------------------------------------------------------
# the L1 law



def _prevent_indecision(nu: float, last_nu: float, target_bearing_rad: float,
                        yaw_rad: float) -> float:
    """AP_L1_Control's indecision guard: pointing away from the target (beyond 120°) with the
    demand flipping sides near ±π, keep the last turn direction."""
    limit = 0.9 * math.pi
    if (abs(nu) > limit and abs(last_nu) > limit
            and abs(math.remainder(target_bearing_rad - yaw_rad, 2.0 * math.pi))
            > math.radians(120) and nu * last_nu < 0.0):
        return last_nu
    return nu

def cross(a: NE, b: NE) -> float:
    return a[0] * b[1] - a[1] * b[0]


def dot(a: NE, b: NE) -> float:
    return a[0] * b[0] + a[1] * b[1]


@dataclass(frozen=True, slots=True)
class L1State:
    """What the L1 controller carries from one update to the next."""

    xtrack_i: float = 0.0
    last_nu: float = 0.0


@dataclass(frozen=True, slots=True)
class L1Output:
    lateral_accel_mps2: float  #: positive: turn right
    l1_distance_m: float
    crosstrack_m: float  #: positive: the aircraft is right of the track A→B
    nu_rad: float


def l1_waypoint(prev_wp: NE, next_wp: NE, pos: NE, ground_vel: NE, yaw_rad: float,
                state: L1State, params: ArduPlaneParams, dt_s: float
                ) -> tuple[L1Output, L1State]:
    """One update of the L1 law for the track ``prev_wp → next_wp`` (AP_L1_Control
    ``update_waypoint``): ``a = K_L1·V²/L1·sin η`` with ``L1 = ζ·T·V/π``; the L1 point captures
    the track at 45° at most; behind A by more than L1 (±135°) it flies to A; more than 3 s past
    B it flies to B; a crosstrack integrator (NAVL1_XTRACK_I) trims the steady offset.

    It runs at every navigation update, so the vector products (:func:`cross`, :func:`dot`),
    :meth:`ArduPlaneParams.l1_distance_m`, :attr:`ArduPlaneParams.k_l1` and the two-value max
    and min are written out (the same expressions, so the same floats: ``max(a, b)`` is
    ``b if b > a else a`` and ``min(a, b)`` ``b if b < a else a``, as the builtins decide)."""
    gs = math.hypot(ground_vel[0], ground_vel[1])
    vx, vy = ground_vel
    moving_forwards = gs > 0.0 and abs(math.remainder(
        math.atan2(vy, vx) - yaw_rad, 2.0 * math.pi)) < math.pi / 2
    if gs < 0.1 or not moving_forwards:
        gs = 0.1
        vx, vy = gs * math.cos(yaw_rad), gs * math.sin(yaw_rad)
    l1 = params.navl1_damping * params.navl1_period_s * gs / math.pi

    ab0, ab1 = next_wp[0] - prev_wp[0], next_wp[1] - prev_wp[1]
    ab_len = math.hypot(ab0, ab1)
    if ab_len < 1e-6:
        ab0, ab1 = next_wp[0] - pos[0], next_wp[1] - pos[1]
        if math.hypot(ab0, ab1) < 1e-6:
            ab0, ab1 = math.cos(yaw_rad), math.sin(yaw_rad)
    n = math.hypot(ab0, ab1)
    ab0, ab1 = ab0 / n, ab1 / n

    a0, a1 = pos[0] - prev_wp[0], pos[1] - prev_wp[1]
    xtrack = a0 * ab1 - a1 * ab0
    wp_a_dist = math.hypot(a0, a1)
    along = a0 * ab0 + a1 * ab1
    xtrack_i = state.xtrack_i
    if wp_a_dist > l1 and along / (1.0 if wp_a_dist < 1.0 else wp_a_dist) < -0.7071:
        u0, u1 = -a0 / wp_a_dist, -a1 / wp_a_dist  # toward A
        nu = math.atan2(vx * u1 - vy * u0, vx * u0 + vy * u1)
    elif along > ab_len + gs * 3.0:
        b0, b1 = pos[0] - next_wp[0], pos[1] - next_wp[1]
        d = math.hypot(b0, b1)
        d = 1e-9 if d < 1e-9 else d
        u0, u1 = -b0 / d, -b1 / d  # toward B
        nu = math.atan2(vx * u1 - vy * u0, vx * u0 + vy * u1)
    else:
        nu2 = math.atan2(vx * ab1 - vy * ab0, vx * ab0 + vy * ab1)
        sine_nu1 = xtrack / (0.1 if l1 < 0.1 else l1)
        sine_nu1 = sine_nu1 if sine_nu1 < _SIN_CAPTURE else _SIN_CAPTURE
        sine_nu1 = sine_nu1 if sine_nu1 > -_SIN_CAPTURE else -_SIN_CAPTURE
        nu1 = math.asin(sine_nu1)
        if params.navl1_xtrack_i <= 0.0:
            xtrack_i = 0.0
        elif abs(nu1) < _XTRACK_I_BAND_RAD:
            xtrack_i += nu1 * params.navl1_xtrack_i * (0.1 if dt_s > 0.1 else dt_s)
            xtrack_i = xtrack_i if xtrack_i < _XTRACK_I_CLIP_RAD else _XTRACK_I_CLIP_RAD
            xtrack_i = xtrack_i if xtrack_i > -_XTRACK_I_CLIP_RAD else -_XTRACK_I_CLIP_RAD
        nu = nu1 + xtrack_i + nu2

    target_bearing = math.atan2(next_wp[1] - pos[1], next_wp[0] - pos[0])
    nu = last_nu = _prevent_indecision(nu, state.last_nu, target_bearing, yaw_rad)
    nu = nu if nu < math.pi / 2 else math.pi / 2
    nu = nu if nu > -math.pi / 2 else -math.pi / 2
    accel = 4.0 * params.navl1_damping**2 * gs * gs / l1 * math.sin(nu)
    return L1Output(accel, l1, xtrack, nu), L1State(xtrack_i, last_nu)


def loiter_radius_m(radius_m: float, eas2tas: float, target_airspeed_mps: float,
                    params: ArduPlaneParams) -> float:
    """The radius the circle controller flies for a commanded ``radius_m``
    (``AP_L1_Control::loiter_radius``): ``radius·EAS2TAS²``, unless NAVL1_LIM_BANK is set and
    the sea-level radius for that bank at the target airspeed is smaller than ``radius_m``;
    then the larger of that radius scaled by EAS2TAS² and ``radius_m``."""
    bank = max(0.0, min(89.0, params.loiter_bank_limit_deg))
    scale = eas2tas * eas2tas
    accel = math.tan(math.radians(bank)) * G_MPS2
    if bank == 0.0 or target_airspeed_mps == 0.0 or accel == 0.0:
        return radius_m * scale
    sea_level = target_airspeed_mps**2 / accel
    if sea_level > radius_m:
        return radius_m * scale
    return max(sea_level * scale, radius_m)


@dataclass(frozen=True, slots=True)
class LoiterOutput:
    lateral_accel_mps2: float  #: positive: turn right
    circling: bool  #: the circle mode is flying (``reached_loiter_target``)
    crosstrack_m: float  #: distance outside the circle (negative: inside)


def l1_loiter(center: NE, radius_m: float, direction: int, pos: NE, ground_vel: NE,
              yaw_rad: float, state: L1State, params: ArduPlaneParams
              ) -> tuple[LoiterOutput, L1State]:
    """One update of the circle controller (``AP_L1_Control::update_loiter``) about
    ``center`` at the already scaled ``radius_m``, ``direction`` +1 clockwise, −1 counter.

    Capture: the L1 law toward the centre. Circle: a radial PD loop (ω = 2π/T, gains ω² and
    2ζω) plus the centripetal feed-forward ``V_t²/max(R/2, R + e)``. The circle mode takes
    over where its demand, in the loiter direction, exceeds the capture's, or inside the
    circle."""
    omega = 2.0 * math.pi / params.navl1_period_s
    kx, kv = omega * omega, 2.0 * params.navl1_damping * omega
    gs = max(math.hypot(*ground_vel), 1.0)
    l1 = params.l1_distance_m(gs)
    a_air = (pos[0] - center[0], pos[1] - center[1])
    dist = math.hypot(*a_air)
    if dist > 0.1:
        unit = (a_air[0] / dist, a_air[1] / dist)
    elif math.hypot(*ground_vel) < 0.1:
        unit = (math.cos(yaw_rad), math.sin(yaw_rad))
    else:
        v = math.hypot(*ground_vel)
        unit = (ground_vel[0] / v, ground_vel[1] / v)
    xtrack_vel_cap = cross(unit, ground_vel)
    ltrack_vel_cap = -dot(ground_vel, unit)
    nu = math.atan2(xtrack_vel_cap, ltrack_vel_cap)
    target_bearing = math.atan2(-a_air[1], -a_air[0])
    nu = last_nu = _prevent_indecision(nu, state.last_nu, target_bearing, yaw_rad)
    nu = max(-math.pi / 2, min(math.pi / 2, nu))
    accel_cap = params.k_l1 * gs * gs / l1 * math.sin(nu)
    xtrack_circ = dist - radius_m
    pd = xtrack_circ * kx - ltrack_vel_cap * kv
    vel_tangent = xtrack_vel_cap * direction
    if ltrack_vel_cap < 0.0 and vel_tangent < 0.0:
        pd = max(pd, 0.0)
    centripetal = vel_tangent * vel_tangent / max(0.5 * radius_m, radius_m + xtrack_circ)
    accel_circ = direction * (pd + centripetal)
    if xtrack_circ > 0.0 and direction * accel_cap < direction * accel_circ:
        out = LoiterOutput(accel_cap, False, xtrack_circ)
    else:
        out = LoiterOutput(accel_circ, True, xtrack_circ)
    return out, L1State(state.xtrack_i, last_nu)


def heading_lined_up(center: NE, radius_m: float, direction: int, pos: NE, target: NE,
                     circles_done: int) -> bool:
    """``ModeLoiter::isHeadingLinedUp``: the circle's tangent heading at the aircraft's
    bearing from the centre points at ``target`` within ±10°, widened by 10° per circle
    done (if the target is inside the circle, the heading where the circle would reach it)."""
    if radius_m <= 0.0:
        return True
    rel = (pos[0] - center[0], pos[1] - center[1])
    d = math.hypot(*rel)
    projected = (rel[0] / d * radius_m, rel[1] / d * radius_m) if d > 0.0 else (radius_m, 0.0)
    tgt = (target[0] - center[0], target[1] - center[1])
    tgt_dist = math.hypot(*tgt)
    if tgt_dist <= 0.0:
        return True
    if tgt_dist >= radius_m:
        bearing = math.atan2(tgt[1] - projected[1], tgt[0] - projected[0])
    else:
        segment = 2.0 * math.asin((radius_m - tgt_dist) / (2.0 * radius_m))
        bearing = math.atan2(tgt[1], tgt[0]) + (math.pi / 2 - segment) * direction
    heading = math.atan2(projected[1], projected[0]) + math.pi / 2 * direction
    # ArduPlane compares whole centidegrees
    err_cd = int(math.degrees(math.remainder(bearing - heading, 2.0 * math.pi)) * 100.0)
    return abs(err_cd) <= 1000 + 1000 * circles_done


def roll_command_rad(lateral_accel_mps2: float, pitch_rad: float, eas_mps: float,
                     params: ArduPlaneParams) -> float:
    """Bank for a lateral acceleration, ``atan(a/(g·cos θ))``, inside ROLL_LIMIT_DEG and the
    load-factor limit ``acos((V_min/V)²)`` (never below 25°) of ArduPlane's
    ``update_load_factor``. (Its two-value max and min written out as in :func:`l1_waypoint`:
    it runs at every navigation update.)"""
    pitch = pitch_rad if pitch_rad < _PITCH_LIMIT_RAD else _PITCH_LIMIT_RAD
    pitch = pitch if pitch > -_PITCH_LIMIT_RAD else -_PITCH_LIMIT_RAD
    roll = math.atan(lateral_accel_mps2 / (G_MPS2 * math.cos(pitch)))
    limit = math.radians(params.roll_limit_deg)
    v_min = params.airspeed_min_mps
    max_load_factor = eas_mps / (1.0 if v_min < 1.0 else v_min)
    if max_load_factor <= 1.0:
        cap = _MIN_ROLL_LIMIT_RAD
    else:
        cap = math.acos(1.0 / max_load_factor**2)
        cap = cap if cap > _MIN_ROLL_LIMIT_RAD else _MIN_ROLL_LIMIT_RAD
    limit = cap if cap < limit else limit
    roll = roll if roll < limit else limit
    return roll if roll > -limit else -limit


# ---------------------------------------------------------------------------------------------
# waypoint acceptance


def line_proportion(p1: NE, p2: NE, pos: NE) -> float:
    """How far along ``p1 → p2`` the projection of ``pos`` lies (0 at p1, 1 at p2)."""
    v1 = (p2[0] - p1[0], p2[1] - p1[1])
    d2 = v1[0] * v1[0] + v1[1] * v1[1]
    if d2 < 0.001:
        return 1.0
    return dot(v1, (pos[0] - p1[0], pos[1] - p1[1])) / d2


def past_finish_line(p1: NE, p2: NE, pos: NE) -> bool:
    """Past the line through ``p2`` perpendicular to ``p1 → p2``."""
    return line_proportion(p1, p2, pos) >= 1.0


def turn_distance_m(wp_radius_m: float, turn_angle_deg: float, l1_distance_m: float,
                    eas2tas: float) -> float:
    """Turn anticipation: ``min(WP_RADIUS·EAS2TAS², L1)`` scaled by ``turn angle / 90°``
    up to 90° (AP_L1_Control ``turn_distance``)."""
    d90 = min(wp_radius_m * eas2tas * eas2tas, l1_distance_m)
    angle = abs(turn_angle_deg)
    return d90 if angle >= 90.0 else d90 * angle / 90.0


def acceptance_radius_m(acceptance_param_m: float, pass_param_m: float, wp_radius_m: float,
                        turn_angle_deg: float, l1_distance_m: float, eas2tas: float) -> float:
    """The acceptance radius of a NAV_WAYPOINT (``verify_nav_wp``): param2 > 0 replaces it
    (unscaled, not capped); param3 > 0 with param2 = 0 makes it 0; otherwise the turn
    distance. Both params are stored as whole metres 0–255."""
    accept = int(max(0.0, min(255.0, acceptance_param_m)))
    passby = int(max(0.0, min(255.0, pass_param_m)))
    if accept > 0:
        return float(accept)
    if passby > 0:
        return 0.0
    return turn_distance_m(wp_radius_m, turn_angle_deg, l1_distance_m, eas2tas)


def bearing_rad(a: NE, b: NE) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def turn_angle_deg(prev_wp: NE, next_wp: NE, after: NE | None) -> float:
    """The turn at ``next_wp`` (``setup_turn_angle``): the course change from the leg
    ``prev_wp → next_wp`` to ``next_wp → after``, wrapped to ±180°; 90° when unknown."""
    if after is None:
        return 90.0
    return math.degrees(math.remainder(
        bearing_rad(next_wp, after) - bearing_rad(prev_wp, next_wp), 2.0 * math.pi))


# ---------------------------------------------------------------------------------------------
# altitude: slope along the leg and a TECS-like climb-rate demand


def altitude_slope_offset_m(prev_alt_m: float, next_alt_m: float,
                            params: ArduPlaneParams) -> float:
    """The altitude change flown as a slope along the leg, 0 (go straight for the new
    altitude) when smaller than ALT_SLOPE_MIN (``set_offset_altitude_location``)."""
    offset = next_alt_m - prev_alt_m
    return 0.0 if abs(offset) < params.alt_slope_min_m else offset


def target_altitude_m(prev_wp: NE, next_wp: NE, pos: NE, prev_alt_m: float,
                      next_alt_m: float, offset_m: float) -> float:
    """``adjust_altitude_target`` in AUTO: before the finish line, the next altitude minus the
    offset times the remaining proportion, kept between the two waypoints' altitudes."""
    if offset_m == 0.0 or past_finish_line(prev_wp, next_wp, pos):
        return next_alt_m
    remaining = 1.0 - max(0.0, min(1.0, line_proportion(prev_wp, next_wp, pos)))
    alt = next_alt_m - offset_m * remaining
    lo, hi = min(prev_alt_m, next_alt_m), max(prev_alt_m, next_alt_m)
    return max(lo, min(hi, alt))


@dataclass(frozen=True, slots=True)
class TecsState:
    """The TECS height-demand filter: last input, rate-limited demand, lagged demand."""

    hgt_in_m: float
    hgt_dem_m: float
    hgt_adj_m: float


def tecs_start(altitude_m: float) -> TecsState:
    return TecsState(altitude_m, altitude_m, altitude_m)


def tecs_climb_rate(target_alt_m: float, altitude_m: float, state: TecsState,
                    params: ArduPlaneParams, dt_s: float) -> tuple[float, TecsState]:
    """AP_TECS height demand shaping: two-point average, climb/sink rate limit, first-order
    lag (AP_TECS's own is 1.95 s; ``tecs_height_lag_s`` is what the flown height shows); then
    the climb rate demand is the demand's rate plus the height error over TECS_TIME_CONST,
    inside TECS_CLMB_MAX / TECS_SINK_MAX."""
    dem = 0.5 * (target_alt_m + state.hgt_in_m)
    dem = max(state.hgt_dem_m - params.sink_max_mps * dt_s,
              min(state.hgt_dem_m + params.climb_max_mps * dt_s, dem))
    alpha = dt_s / (params.tecs_height_lag_s + dt_s)
    adj = state.hgt_adj_m + alpha * (dem - state.hgt_adj_m)
    rate = (adj - state.hgt_adj_m) / dt_s + (adj - altitude_m) / params.tecs_time_const_s
    rate = max(-params.sink_max_mps, min(params.climb_max_mps, rate))
    return rate, TecsState(target_alt_m, dem, adj)
