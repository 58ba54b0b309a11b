"""The SITL ``plane`` as a rigid body, flown by ArduPlane's attitude controllers.

ArduPlane SITL's ``--model plane`` is a six-degree-of-freedom airframe (SIM_Plane on top of
SIM_Aircraft), and the autopilot flying it closes its roll and pitch loops on that body at
50 Hz (AP_RollController, AP_PitchController, the rudder mixed from the aileron). This module
reimplements both from ArduPilot's source (GPL; read, not copied), with the ``plane`` model's
constants and the parameters of ``Tools/autotest/models/plane.parm``:

- :class:`PlaneModel`: the aerodynamic coefficients of ``SIM_Plane.h`` (``Coefficients``,
  ``default_coefficients``: the last_letter skywalker set), the mass, the thrust scale and the
  SITL servo model (``ServoModel.cpp``: a first-order lag of ``SIM_SERVO_SPEED``);
- :func:`aero_force_body_n`, :func:`aero_moment_body`: ``Plane::getForce`` and
  ``Plane::getTorque`` (with ``liftCoeff``/``dragCoeff``, :func:`lift_coefficient`,
  :func:`drag_coefficient`); SIM_Plane applies the torque as the angular acceleration itself
  (no inertia tensor);
- :func:`advance`: ``Plane::update`` → ``calculate_forces`` and
  ``Aircraft::update_dynamics`` at the physics rate (``SIM_RATE_HZ``, 1200 Hz), the servo
  inputs held between the autopilot's loops;
- :class:`AttitudeGains`, :func:`control_step`: ``Plane::stabilize_roll``/``stabilize_pitch``
  and ``calc_nav_yaw_coordinated`` (``Attitude.cpp``), ``AP_RollController::get_servo_out``,
  ``AP_PitchController::get_servo_out``, ``AP_FW_Controller::_get_rate_out`` and
  ``AC_PID::update_all``, and the servo outputs' ±45° limit.

Frames: earth NED, body forward-right-down (SIM_Aircraft's). Angles in radians unless the name
says otherwise; the controllers work in degrees and centidegrees as ArduPlane does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

from companion.autopilot.flight_model import _positive, slot_writer
from companion.planning.atmosphere import (
    G_MPS2,
    ISA_EXPONENT,
    ISA_LAPSE_K_PER_M,
    ISA_T0_K,
    eas2tas,
)

#: SSL_AIR_DENSITY (kg/m³): the density the EAS→TAS ratio is relative to
SEA_LEVEL_DENSITY_KG_M3 = 1.225

Vec3 = tuple[float, float, float]
#: a body→earth rotation matrix, rows a, b, c (SIM_Aircraft's ``dcm``)
Dcm = tuple[float, float, float, float, float, float, float, float, float]


def _finite(name: str, *values: float) -> None:
    # a sum is finite when every term is (NaN and ±inf carry through it); value by value only
    # when it is not (finite values whose sum overflows pass there)
    if math.isfinite(sum(values)):
        return
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")


@dataclass(frozen=True, slots=True)
class PlaneModel:
    """SIM_Plane's default ``plane`` airframe (``SIM_Plane.h``, ``Coefficients``; the mass,
    ``hover_throttle`` and ``thrust_scale`` of ``Plane::Plane``; the servo model of
    ``ServoModel.cpp`` at ``SIM_SERVO_SPEED``'s default; the physics rate ``SIM_RATE_HZ``).
    Coefficient names are SIM_Plane's (``c_l_*`` roll, ``c_m_*`` pitch, ``c_n_*`` yaw moment;
    ``deltaa``/``deltae``/``deltar`` the aileron, elevator and rudder inputs in −1..1)."""

    wing_area_m2: float = 0.45
    span_m: float = 1.88
    chord_m: float = 0.24
    c_lift_0: float = 0.56
    c_lift_deltae: float = 0.0
    c_lift_a: float = 6.9
    c_lift_q: float = 0.0
    mcoeff: float = 50.0
    oswald: float = 0.9
    alpha_stall_rad: float = 0.4712
    c_drag_q: float = 0.0
    c_drag_deltae: float = 0.0
    c_drag_p: float = 0.1
    c_y_0: float = 0.0
    c_y_b: float = -0.98
    c_y_p: float = 0.0
    c_y_r: float = 0.0
    c_y_deltaa: float = 0.0
    c_y_deltar: float = -0.2
    c_l_0: float = 0.0
    c_l_p: float = -1.0
    c_l_b: float = -0.12
    c_l_r: float = 0.14
    c_l_deltaa: float = 0.25
    c_l_deltar: float = -0.037
    c_m_0: float = 0.045
    c_m_a: float = -0.7
    c_m_q: float = -20.0
    c_m_deltae: float = 1.0
    c_n_0: float = 0.0
    c_n_b: float = 0.25
    c_n_p: float = 0.022
    c_n_r: float = -1.0
    c_n_deltaa: float = 0.0
    c_n_deltar: float = 0.1
    #: ``CGOffset``: from the centre of gravity to the centre of lift, body frame (m)
    cg_offset_m: Vec3 = (-0.15, 0.0, -0.05)
    mass_kg: float = 2.0
    #: the throttle that holds the weight: thrust is ``mass·g/hover_throttle`` per unit
    hover_throttle: float = 0.7
    #: SIM_SERVO_SPEED (s per 60°): with no SIM_SERVO_DELAY/FILTER, a first-order lag with
    #: this time constant on every servo input (ServoModel::apply_simple_filter)
    servo_speed_s: float = 0.14
    #: SIM_RATE_HZ: SIM_Aircraft's physics frame rate
    physics_rate_hz: float = 1200.0

    def __post_init__(self) -> None:
        for name in ("wing_area_m2", "span_m", "chord_m", "mass_kg", "hover_throttle",
                     "physics_rate_hz", "mcoeff", "oswald"):
            _positive(name, getattr(self, name))
        if not (math.isfinite(self.servo_speed_s) and self.servo_speed_s >= 0.0):
            raise ValueError(f"servo_speed_s must be ≥ 0, got {self.servo_speed_s}")
        if len(self.cg_offset_m) != 3:
            raise ValueError("cg_offset_m must have three components")
        _finite("cg_offset_m", *self.cg_offset_m)

    @property
    def thrust_n_per_throttle(self) -> float:
        """``thrust_scale``: newtons at full throttle."""
        return self.mass_kg * G_MPS2 / self.hover_throttle

    @property
    def aspect_ratio(self) -> float:
        return self.span_m ** 2 / self.wing_area_m2


PLANE = PlaneModel()


def lift_coefficient(alpha_rad: float, model: PlaneModel = PLANE) -> float:
    """SIM_Plane ``Plane::liftCoeff``: linear lift below the stall, blended by a sigmoid of
    steepness ``mcoeff`` about ``±alpha_stall`` into a flat plate's ``2·sin²α·cosα``."""
    a0 = model.alpha_stall_rad
    m = model.mcoeff
    alpha = min(max(alpha_rad, a0 - 0.8), a0 + 0.8)  # keeps the exponentials finite
    e_minus = math.exp(-m * (alpha - a0))
    e_plus = math.exp(m * (alpha + a0))
    sigmoid = (1.0 + e_minus + e_plus) / ((1.0 + e_minus) * (1.0 + e_plus))
    linear = (1.0 - sigmoid) * (model.c_lift_0 + model.c_lift_a * alpha)
    plate = sigmoid * 2.0 * math.copysign(1.0, alpha) * math.sin(alpha) ** 2 * math.cos(alpha)
    return linear + plate


def drag_coefficient(alpha_rad: float, model: PlaneModel = PLANE) -> float:
    """SIM_Plane ``Plane::dragCoeff``: parasitic plus the induced drag of the linear lift."""
    cl = model.c_lift_0 + model.c_lift_a * alpha_rad
    return model.c_drag_p + cl * cl / (math.pi * model.oswald * model.aspect_ratio)


@dataclass(frozen=True, slots=True)
class Surfaces:
    """The control inputs SIM_Plane reads after its servo filter: aileron, elevator, rudder
    in −1..1 (full deflection), throttle in 0..1."""

    aileron: float = 0.0
    elevator: float = 0.0
    rudder: float = 0.0
    throttle: float = 0.0

    def __post_init__(self) -> None:
        _finite("surfaces", self.aileron, self.elevator, self.rudder, self.throttle)


def aero_force_body_n(alpha_rad: float, beta_rad: float, eas_mps: float, density_kg_m3: float,
                      gyro_rad_s: Vec3, surfaces: Surfaces, model: PlaneModel = PLANE) -> Vec3:
    """SIM_Plane ``Plane::getForce``: the aerodynamic force in the body frame (N). As there,
    the dynamic pressure is ``½·ρ·V²·S`` with ρ the local density and V the *equivalent*
    airspeed (SIM_Aircraft's ``airspeed``)."""
    if eas_mps == 0.0:
        return (0.0, 0.0, 0.0)
    p, q, r = gyro_rad_s
    ca, sa = math.cos(alpha_rad), math.sin(alpha_rad)
    c_lift = lift_coefficient(alpha_rad, model)
    c_drag = drag_coefficient(alpha_rad, model)
    c_x = -c_drag * ca + c_lift * sa
    c_x_q = -model.c_drag_q * ca + model.c_lift_q * sa
    c_z = -c_drag * sa - c_lift * ca
    c_z_q = -model.c_drag_q * sa - model.c_lift_q * ca
    qbar = 0.5 * density_kg_m3 * eas_mps * eas_mps * model.wing_area_m2
    de = surfaces.elevator
    q_hat = model.chord_m * q / (2.0 * eas_mps)
    fx = qbar * (c_x + c_x_q * q_hat - model.c_drag_deltae * ca * abs(de)
                 + model.c_lift_deltae * sa * de)
    fy = qbar * (model.c_y_0 + model.c_y_b * beta_rad
                 + (model.c_y_p * p + model.c_y_r * r) * model.span_m / (2.0 * eas_mps)
                 + model.c_y_deltaa * surfaces.aileron + model.c_y_deltar * surfaces.rudder)
    fz = qbar * (c_z + c_z_q * q_hat - model.c_drag_deltae * sa * abs(de)
                 - model.c_lift_deltae * ca * de)
    return (fx, fy, fz)


def aero_moment_body(alpha_rad: float, beta_rad: float, eas_mps: float, density_kg_m3: float,
                     gyro_rad_s: Vec3, surfaces: Surfaces, force_body_n: Vec3,
                     model: PlaneModel = PLANE) -> Vec3:
    """SIM_Plane ``Plane::getTorque``: roll, pitch and yaw moments of the aerodynamics and of
    the force acting at the centre of lift (``CGOffset × force``). SIM_Plane integrates this
    as the angular acceleration (rad/s²) directly: its inertia is unit."""
    la = ma = na = 0.0
    if eas_mps != 0.0:
        p, q, r = gyro_rad_s
        qbar = 0.5 * density_kg_m3 * eas_mps * eas_mps * model.wing_area_m2
        b, c = model.span_m, model.chord_m
        k_b = b / (2.0 * eas_mps)
        la = qbar * b * (model.c_l_0 + model.c_l_b * beta_rad + model.c_l_p * k_b * p
                         + model.c_l_r * k_b * r + model.c_l_deltaa * surfaces.aileron
                         + model.c_l_deltar * surfaces.rudder)
        ma = qbar * c * (model.c_m_0 + model.c_m_a * alpha_rad
                         + model.c_m_q * c * q / (2.0 * eas_mps)
                         + model.c_m_deltae * surfaces.elevator)
        na = qbar * b * (model.c_n_0 + model.c_n_b * beta_rad + model.c_n_p * k_b * p
                         + model.c_n_r * k_b * r + model.c_n_deltaa * surfaces.aileron
                         + model.c_n_deltar * surfaces.rudder)
    ox, oy, oz = model.cg_offset_m
    fx, fy, fz = force_body_n
    return (la + oy * fz - oz * fy, ma - ox * fz + oz * fx, na - oy * fx + ox * fy)


def dcm_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Dcm:
    """The body→earth rotation of a 3-2-1 (yaw, pitch, roll) attitude (``Matrix3::from_euler``)."""
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return (cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy,
            cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy,
            -sp, sr * cp, cr * cp)


def euler_from_dcm(dcm: Dcm) -> Vec3:
    """(roll, pitch, yaw) of a body→earth rotation (``Matrix3::to_euler``)."""
    return (math.atan2(dcm[7], dcm[8]), -math.asin(min(1.0, max(-1.0, dcm[6]))),
            math.atan2(dcm[3], dcm[0]))


def _rotate_normalize(m: Dcm, gx: float, gy: float, gz: float) -> Dcm:
    """``Matrix3::rotate`` by the small rotation (gx, gy, gz) (R += R·[g]×), then
    ``Matrix3::normalize``: rows a and b share their dot product's error half each, c is their
    cross product, each row rescaled to unit length."""
    a0, a1, a2, b0, b1, b2, c0, c1, c2 = m
    a0, a1, a2 = a0 + a1 * gz - a2 * gy, a1 + a2 * gx - a0 * gz, a2 + a0 * gy - a1 * gx
    b0, b1, b2 = b0 + b1 * gz - b2 * gy, b1 + b2 * gx - b0 * gz, b2 + b0 * gy - b1 * gx
    err = 0.5 * (a0 * b0 + a1 * b1 + a2 * b2)
    a0, a1, a2, b0, b1, b2 = a0 - b0 * err, a1 - b1 * err, a2 - b2 * err, \
        b0 - a0 * err, b1 - a1 * err, b2 - a2 * err
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    na = 1.0 / math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    nb = 1.0 / math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    nc = 1.0 / math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    return (a0 * na, a1 * na, a2 * na, b0 * nb, b1 * nb, b2 * nb, c0 * nc, c1 * nc, c2 * nc)


@dataclass(frozen=True, slots=True)
class BodyState:
    """SIM_Aircraft's state of the airframe: position (NED about home, m), earth-frame
    velocity (NED, m/s; no wind, so also the air-relative one), the body→earth rotation
    ``dcm``, the body rates (``gyro``: p, q, r, rad/s) and the servo model's filtered inputs
    (:class:`Surfaces`). ``home_amsl_m`` sets the air density and EAS→TAS of the altitude."""

    t_s: float
    position_ned_m: Vec3
    velocity_ned_mps: Vec3
    dcm: Dcm
    gyro_rad_s: Vec3 = (0.0, 0.0, 0.0)
    surfaces: Surfaces = field(default_factory=Surfaces)
    home_amsl_m: float = 0.0

    def __post_init__(self) -> None:
        if len(self.position_ned_m) != 3 or len(self.velocity_ned_mps) != 3 \
                or len(self.gyro_rad_s) != 3 or len(self.dcm) != 9:
            raise ValueError("vectors have three components, the dcm nine")
        _finite("body state", self.t_s, self.home_amsl_m, *self.position_ned_m,
                *self.velocity_ned_mps, *self.dcm, *self.gyro_rad_s)

    @classmethod
    def from_euler(cls, t_s: float, position_ned_m: Vec3, velocity_ned_mps: Vec3,
                   roll_rad: float, pitch_rad: float, yaw_rad: float,
                   gyro_rad_s: Vec3 = (0.0, 0.0, 0.0), surfaces: Surfaces | None = None,
                   home_amsl_m: float = 0.0) -> BodyState:
        return cls(t_s, position_ned_m, velocity_ned_mps,
                   dcm_from_euler(roll_rad, pitch_rad, yaw_rad), gyro_rad_s,
                   surfaces if surfaces is not None else Surfaces(), home_amsl_m)

    @property
    def euler_rad(self) -> Vec3:
        """(roll, pitch, yaw) in radians."""
        return euler_from_dcm(self.dcm)

    @property
    def altitude_amsl_m(self) -> float:
        return self.home_amsl_m - self.position_ned_m[2]

    @property
    def eas2tas(self) -> float:
        return eas2tas(self.altitude_amsl_m)

    @property
    def velocity_body_mps(self) -> Vec3:
        """The air-relative velocity in the body frame (``dcmᵀ·v``)."""
        m = self.dcm
        vn, ve, vd = self.velocity_ned_mps
        return (m[0] * vn + m[3] * ve + m[6] * vd, m[1] * vn + m[4] * ve + m[7] * vd,
                m[2] * vn + m[5] * ve + m[8] * vd)

    @property
    def alpha_beta_rad(self) -> tuple[float, float]:
        """Angle of attack and sideslip as SIM_Plane takes them (``atan2(w, u)``,
        ``atan2(v, u)``)."""
        u, v, w = self.velocity_body_mps
        return math.atan2(w, u), math.atan2(v, u)

    @property
    def eas_mps(self) -> float:
        """``Aircraft::update_eas_airspeed``'s ``airspeed``: |v_air| / EAS2TAS."""
        return math.hypot(*self.velocity_ned_mps) / self.eas2tas

    @property
    def pitot_eas_mps(self) -> float:
        """``airspeed_pitot``: the EAS a forward pitot reads, full up to 20° off the nose,
        falling as a cosine to 0 at 90°."""
        u, v, w = self.velocity_body_mps
        off = math.atan2(math.hypot(v, w), u)
        if off > math.pi / 2:
            return 0.0
        lim = math.radians(20.0)
        if off > lim:
            return self.eas_mps * math.cos((off - lim) * (math.pi / 2) / (math.pi / 2 - lim))
        return self.eas_mps


    @property
    def sensor_eas_mps(self) -> float:
        """What the SITL's airspeed sensor reports (``sitl_airspeed.cpp``,
        ``SITL_State::_update_airspeed``): it is handed ``airspeed_pitot`` — already an EAS —
        as a true airspeed and divides it by EAS2TAS once more, so the autopilot reads
        ``airspeed_pitot/EAS2TAS`` (3.4 % low at 684 m AMSL: the real plane's TAS is 1.033 of
        what the ISA makes of the reading, the point mass's measured ``airspeed_ratio``)."""
        return self.pitot_eas_mps / self.eas2tas


#: ``BodyState(*values)`` and ``Surfaces(*values)``, written into their slots
#: (``flight_model.slot_writer``: once each a loop)
_new_body = slot_writer(BodyState)
_new_surfaces = slot_writer(Surfaces)


def _servo_filter_gain(model: PlaneModel, dt_s: float) -> float:
    """``LowPassFilterFloat`` with cutoff ``1/(2π·SIM_SERVO_SPEED)``: α = dt/(dt + RC)."""
    if model.servo_speed_s <= 0.0:
        return 1.0
    return dt_s / (dt_s + model.servo_speed_s)


def specific_force_body_mps2(state: BodyState, model: PlaneModel = PLANE) -> Vec3:
    """What the accelerometers read (m/s², body axes): the aerodynamic force and the thrust
    of the filtered throttle over the mass (``calculate_forces``'s ``accel_body``)."""
    alpha, beta = state.alpha_beta_rad
    density = SEA_LEVEL_DENSITY_KG_M3 / state.eas2tas ** 2
    fx, fy, fz = aero_force_body_n(alpha, beta, state.eas_mps, density, state.gyro_rad_s,
                                   state.surfaces, model)
    fx += state.surfaces.throttle * model.thrust_n_per_throttle
    return (fx / model.mass_kg, fy / model.mass_kg, fz / model.mass_kg)


def servo_lag(surfaces: Surfaces, inputs: Surfaces, duration_s: float,
              model: PlaneModel = PLANE) -> Surfaces:
    """The servo model's filtered inputs after ``inputs`` held for ``duration_s`` (whole
    physics frames), as :func:`advance` leaves them."""
    frames = max(0, int(round(duration_s * model.physics_rate_hz)))
    keep = (1.0 - _servo_filter_gain(model, 1.0 / model.physics_rate_hz)) ** frames
    return Surfaces(*(u + (x - u) * keep for x, u in (
        (surfaces.aileron, inputs.aileron), (surfaces.elevator, inputs.elevator),
        (surfaces.rudder, inputs.rudder), (surfaces.throttle, inputs.throttle))))


def advance(state: BodyState, inputs: Surfaces, duration_s: float,
            model: PlaneModel = PLANE) -> BodyState:
    """``Plane::update`` frame by frame for ``duration_s`` at ``model.physics_rate_hz``
    (rounded to whole frames), the servo inputs ``inputs`` held (the autopilot's outputs
    between two of its loops). Each frame: the servo model's lag
    (``Aircraft::filtered_servo_angle``/``_range``), then ``Plane::calculate_forces``
    (angle of attack and sideslip from the body velocity, :func:`aero_force_body_n`,
    :func:`aero_moment_body`, thrust along the body x axis), then
    ``Aircraft::update_dynamics``: body rates += moment·dt, the rotation turned by the new
    rates and re-orthonormalised (:func:`_rotate_normalize`), earth acceleration =
    R·(force/mass) + g, velocity then position stepped with it (semi-implicit Euler).

    The frame runs 1,200 times per simulated second, so it is written out in one loop: the
    model's constants read once, the force, moment, lift and drag coefficients, the EAS→TAS
    ratio's use and the rotation inlined, nothing built per frame. It performs the very float
    operations of those functions in their order (``tests/test_rigid_body_floats.py`` holds
    it to them and to main's flights float for float)."""
    dt = 1.0 / model.physics_rate_hz
    frames = max(0, int(round(duration_s * model.physics_rate_hz)))
    k = _servo_filter_gain(model, dt)
    s = state.surfaces
    da, de, dr, thr = s.aileron, s.elevator, s.rudder, s.throttle
    ia, ie, ir, it = inputs.aileron, inputs.elevator, inputs.rudder, inputs.throttle
    pn, pe, pd = state.position_ned_m
    vn, ve, vd = state.velocity_ned_mps
    p, q, r = state.gyro_rad_s
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = state.dcm
    home = state.home_amsl_m
    inv_mass = 1.0 / model.mass_kg
    thrust_scale = model.thrust_n_per_throttle
    # lift_coefficient's and drag_coefficient's constants
    stall = model.alpha_stall_rad
    alpha_lo, alpha_hi = stall - 0.8, stall + 0.8
    mcoeff = model.mcoeff
    neg_mcoeff = -mcoeff
    cl_0, cl_a = model.c_lift_0, model.c_lift_a
    cd_p = model.c_drag_p
    induced = math.pi * model.oswald * model.aspect_ratio
    # aero_force_body_n's and aero_moment_body's
    area, span, chord = model.wing_area_m2, model.span_m, model.chord_m
    neg_cd_q, cl_q = -model.c_drag_q, model.c_lift_q
    cd_de, cl_de = model.c_drag_deltae, model.c_lift_deltae
    cy_0, cy_b, cy_p, cy_r = model.c_y_0, model.c_y_b, model.c_y_p, model.c_y_r
    cy_da, cy_dr = model.c_y_deltaa, model.c_y_deltar
    cl0, clb, clp, clr = model.c_l_0, model.c_l_b, model.c_l_p, model.c_l_r
    clda, cldr = model.c_l_deltaa, model.c_l_deltar
    cm0, cma, cmq_c, cmde = model.c_m_0, model.c_m_a, model.c_m_q * chord, model.c_m_deltae
    cn0, cnb, cnp, cnr = model.c_n_0, model.c_n_b, model.c_n_p, model.c_n_r
    cnda, cndr = model.c_n_deltaa, model.c_n_deltar
    ox, oy, oz = model.cg_offset_m
    lapse, t0, exponent = ISA_LAPSE_K_PER_M, ISA_T0_K, ISA_EXPONENT
    rho_0, g = SEA_LEVEL_DENSITY_KG_M3, G_MPS2
    sqrt, atan2, sin, cos, exp = math.sqrt, math.atan2, math.sin, math.cos, math.exp
    copysign = math.copysign
    for _ in range(frames):
        da += (ia - da) * k
        de += (ie - de) * k
        dr += (ir - dr) * k
        thr += (it - thr) * k
        ratio = 1.0 / sqrt((1.0 - lapse * (home - pd) / t0) ** exponent)  # eas2tas
        density = rho_0 / (ratio * ratio)
        u = m0 * vn + m3 * ve + m6 * vd
        v = m1 * vn + m4 * ve + m7 * vd
        w = m2 * vn + m5 * ve + m8 * vd
        eas = sqrt(vn * vn + ve * ve + vd * vd) / ratio
        alpha, beta = atan2(w, u), atan2(v, u)
        if eas == 0.0:
            fx = fy = fz = la = ma = na = 0.0
        else:
            # aero_force_body_n, with lift_coefficient and drag_coefficient
            ca, sa = cos(alpha), sin(alpha)
            cl = cl_0 + cl_a * alpha
            # lift_coefficient's clamp of the angle of attack (max, then min, as the builtins
            # compare); unclamped, its sine, cosine and linear lift are those above
            a = alpha
            sa_a = sa
            ca_a = ca
            cl_lin = cl
            if alpha_lo > a:
                a = alpha_lo
                sa_a, ca_a, cl_lin = sin(a), cos(a), cl_0 + cl_a * a
            if alpha_hi < a:
                a = alpha_hi
                sa_a, ca_a, cl_lin = sin(a), cos(a), cl_0 + cl_a * a
            e_minus = exp(neg_mcoeff * (a - stall))
            e_plus = exp(mcoeff * (a + stall))
            one_e_minus = 1.0 + e_minus
            sigmoid = (one_e_minus + e_plus) / (one_e_minus * (1.0 + e_plus))
            c_lift = ((1.0 - sigmoid) * cl_lin
                      + sigmoid * 2.0 * copysign(1.0, a) * sa_a ** 2 * ca_a)
            c_drag = cd_p + cl * cl / induced
            neg_c_drag = -c_drag
            c_x = neg_c_drag * ca + c_lift * sa
            c_x_q = neg_cd_q * ca + cl_q * sa
            c_z = neg_c_drag * sa - c_lift * ca
            c_z_q = neg_cd_q * sa - cl_q * ca
            qbar = 0.5 * density * eas * eas * area
            two_eas = 2.0 * eas
            q_hat = chord * q / two_eas
            abs_de = abs(de)
            fx = qbar * (c_x + c_x_q * q_hat - cd_de * ca * abs_de + cl_de * sa * de)
            fy = qbar * (cy_0 + cy_b * beta + (cy_p * p + cy_r * r) * span / two_eas
                         + cy_da * da + cy_dr * dr)
            fz = qbar * (c_z + c_z_q * q_hat - cd_de * sa * abs_de - cl_de * ca * de)
            # aero_moment_body's aerodynamic part
            qbar_b = qbar * span
            k_b = span / two_eas
            la = qbar_b * (cl0 + clb * beta + clp * k_b * p + clr * k_b * r + clda * da
                           + cldr * dr)
            ma = qbar * chord * (cm0 + cma * alpha + cmq_c * q / two_eas + cmde * de)
            na = qbar_b * (cn0 + cnb * beta + cnp * k_b * p + cnr * k_b * r + cnda * da
                           + cndr * dr)
        p += (la + oy * fz - oz * fy) * dt
        q += (ma - ox * fz + oz * fx) * dt
        r += (na - oy * fx + ox * fy) * dt
        # _rotate_normalize
        gx, gy, gz = p * dt, q * dt, r * dt
        x0 = m0 + m1 * gz - m2 * gy
        x1 = m1 + m2 * gx - m0 * gz
        x2 = m2 + m0 * gy - m1 * gx
        y0 = m3 + m4 * gz - m5 * gy
        y1 = m4 + m5 * gx - m3 * gz
        y2 = m5 + m3 * gy - m4 * gx
        err = 0.5 * (x0 * y0 + x1 * y1 + x2 * y2)
        a0, a1, a2 = x0 - y0 * err, x1 - y1 * err, x2 - y2 * err
        b0, b1, b2 = y0 - x0 * err, y1 - x1 * err, y2 - x2 * err
        c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        n = 1.0 / sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        m0, m1, m2 = a0 * n, a1 * n, a2 * n
        n = 1.0 / sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        m3, m4, m5 = b0 * n, b1 * n, b2 * n
        n = 1.0 / sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        m6, m7, m8 = c0 * n, c1 * n, c2 * n
        ax = (fx + thr * thrust_scale) * inv_mass
        ay = fy * inv_mass
        az = fz * inv_mass
        vn += (m0 * ax + m1 * ay + m2 * az) * dt
        ve += (m3 * ax + m4 * ay + m5 * az) * dt
        vd += (m6 * ax + m7 * ay + m8 * az + g) * dt
        pn += vn * dt
        pe += ve * dt
        pd += vd * dt
    return _new_body((state.t_s + frames * dt, (pn, pe, pd), (vn, ve, vd),
                      (m0, m1, m2, m3, m4, m5, m6, m7, m8), (p, q, r),
                      _new_surfaces((da, de, dr, thr)), home))


# --- the autopilot side ------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RatePidGains:
    """An AC_PID's gains as the fixed-wing rate controllers use them (``_RATE_FF``, ``_P``,
    ``_I``, ``_D``, ``_IMAX``, ``_FLTT``/``_FLTE``/``_FLTD`` in Hz, 0 for no filter)."""

    ff: float
    p: float
    i: float
    d: float
    imax: float = 0.666
    filt_target_hz: float = 3.0
    filt_error_hz: float = 0.0
    filt_derivative_hz: float = 12.0

    def __post_init__(self) -> None:
        for name in ("ff", "p", "i", "d", "imax", "filt_target_hz", "filt_error_hz",
                     "filt_derivative_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be ≥ 0, got {value}")


@dataclass(frozen=True, slots=True)
class AttitudeGains:
    """ArduPlane's attitude loop parameters, at ``plane.parm``'s values for the SITL ``plane``
    (and the firmware's defaults for what it does not set): RLL2SRV_TCONST/RMAX, RLL_RATE_*,
    PTCH2SRV_TCONST/RMAX_UP/RMAX_DN/RLL, PTCH_RATE_*, KFF_RDDRMIX, YAW2SRV_DAMP (0: the yaw
    damper returns nothing, ``AP_YawController::get_servo_out``), SCALING_SPEED,
    AIRSPEED_MIN/MAX, ROLL_LIMIT_DEG and the main loop's rate (SCHED_LOOP_RATE)."""

    roll_tconst_s: float = 0.25
    roll_rate_max_deg_s: float = 90.0
    roll_rate: RatePidGains = RatePidGains(ff=0.237212, p=0.3, i=0.25, d=0.01743)
    pitch_tconst_s: float = 0.25
    pitch_rate_max_up_deg_s: float = 90.0
    pitch_rate_max_down_deg_s: float = 90.0
    pitch_roll_ff: float = 1.0
    pitch_rate: RatePidGains = RatePidGains(ff=0.595723, p=0.15, i=0.11, d=0.007265)
    rudder_mix: float = 0.5
    yaw_damp: float = 0.0
    scaling_speed_mps: float = 15.0
    airspeed_min_mps: float = 10.0
    airspeed_max_mps: float = 30.0
    roll_limit_deg: float = 65.0
    loop_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        for name in ("roll_tconst_s", "pitch_tconst_s", "scaling_speed_mps",
                     "airspeed_min_mps", "airspeed_max_mps", "roll_limit_deg", "loop_rate_hz"):
            _positive(name, getattr(self, name))
        for name in ("roll_rate_max_deg_s", "pitch_rate_max_up_deg_s",
                     "pitch_rate_max_down_deg_s", "pitch_roll_ff", "rudder_mix"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be ≥ 0, got {value}")
        if self.yaw_damp != 0.0:
            raise ValueError("only YAW2SRV_DAMP 0 (ArduPlane's default) is modelled")

    @classmethod
    def from_params(cls, params: Mapping[str, float]) -> AttitudeGains:
        """The gains from an autopilot's parameter values (names as ArduPlane's); a name not
        given keeps the ``plane.parm`` value."""
        d = cls()

        def g(name: str, default: float) -> float:
            return float(params.get(name, default))

        def pid(prefix: str, base: RatePidGains) -> RatePidGains:
            return RatePidGains(g(f"{prefix}_FF", base.ff), g(f"{prefix}_P", base.p),
                                g(f"{prefix}_I", base.i), g(f"{prefix}_D", base.d),
                                g(f"{prefix}_IMAX", base.imax), g(f"{prefix}_FLTT",
                                base.filt_target_hz), g(f"{prefix}_FLTE", base.filt_error_hz),
                                g(f"{prefix}_FLTD", base.filt_derivative_hz))
        return cls(g("RLL2SRV_TCONST", d.roll_tconst_s), g("RLL2SRV_RMAX", d.roll_rate_max_deg_s),
                   pid("RLL_RATE", d.roll_rate), g("PTCH2SRV_TCONST", d.pitch_tconst_s),
                   g("PTCH2SRV_RMAX_UP", d.pitch_rate_max_up_deg_s),
                   g("PTCH2SRV_RMAX_DN", d.pitch_rate_max_down_deg_s),
                   g("PTCH2SRV_RLL", d.pitch_roll_ff), pid("PTCH_RATE", d.pitch_rate),
                   g("KFF_RDDRMIX", d.rudder_mix), g("YAW2SRV_DAMP", d.yaw_damp),
                   g("SCALING_SPEED", d.scaling_speed_mps), g("AIRSPEED_MIN", d.airspeed_min_mps),
                   g("AIRSPEED_MAX", d.airspeed_max_mps), g("ROLL_LIMIT_DEG", d.roll_limit_deg),
                   g("SCHED_LOOP_RATE", d.loop_rate_hz))


#: ``plane.parm``'s attitude gains (what the SITL ``plane`` flies with)
PLANE_PARM = AttitudeGains()


@dataclass(frozen=True, slots=True)
class RatePidState:
    """An AC_PID's memory: the filtered target and error, the filtered derivative, the
    integrator (all in the scaled units the fixed-wing controllers feed it), whether the
    filters start afresh next update, and the controller's last output (deg, for the
    integrator's limit)."""

    target: float = 0.0
    error: float = 0.0
    derivative: float = 0.0
    integrator: float = 0.0
    reset: bool = True
    last_out_deg: float = 0.0

    def __post_init__(self) -> None:
        _finite("rate PID state", self.target, self.error, self.derivative, self.integrator,
                self.last_out_deg)


@dataclass(frozen=True, slots=True)
class ControllerState:
    roll: RatePidState = RatePidState()
    pitch: RatePidState = RatePidState()


@dataclass(frozen=True, slots=True)
class AttitudeDemand:
    """What navigation and TECS hand the attitude loops: ``nav_roll`` and ``nav_pitch``
    (rad) and the throttle (0..1, SRV_Channel k_throttle over 100)."""

    roll_rad: float
    pitch_rad: float
    throttle: float

    def __post_init__(self) -> None:
        _finite("attitude demand", self.roll_rad, self.pitch_rad, self.throttle)
        if not 0.0 <= self.throttle <= 1.0:
            raise ValueError(f"throttle must be within 0..1, got {self.throttle}")


#: ``RatePidState(*values)``, written into its slots (``flight_model.slot_writer``: two a loop)
_new_rate_pid = slot_writer(RatePidState)


def _lowpass_alpha(dt_s: float, cutoff_hz: float) -> float:
    """``calc_lowpass_alpha_dt``: dt/(dt + 1/(2π·fc)), 1 with no cutoff."""
    if cutoff_hz <= 0.0 or dt_s <= 0.0:
        return 1.0
    return dt_s / (dt_s + 1.0 / (2.0 * math.pi * cutoff_hz))


def speed_scaler(eas_mps: float, gains: AttitudeGains) -> float:
    """``Plane::calc_speed_scaler`` with an airspeed estimate: SCALING_SPEED / EAS, inside
    [min(0.5, SCALING_SPEED/(2·AIRSPEED_MAX)), max(2, SCALING_SPEED/(0.7·AIRSPEED_MIN))]."""
    lo = min(0.5, gains.scaling_speed_mps / (2.0 * gains.airspeed_max_mps))
    hi = max(2.0, gains.scaling_speed_mps / (0.7 * max(gains.airspeed_min_mps, 5.0)))
    s = gains.scaling_speed_mps / eas_mps if eas_mps > 1e-4 else hi
    return min(max(s, lo), hi)


def rate_out(desired_deg_s: float, rate_rad_s: float, scaler: float, eas2tas_ratio: float,
             gains: RatePidGains, pid: RatePidState, dt_s: float, underspeed: bool = False
             ) -> tuple[float, RatePidState]:
    """``AP_FW_Controller::_get_rate_out`` over ``AC_PID::update_all`` (the slew limiter's
    P+D reduction left out: it acts on sustained oscillation only): the rate demand and the
    measured rate, both in rad/s times ``scaler²``, go through the PID (target filtered at
    FLTT, error at FLTE, the error's derivative at FLTD; the integrator may only shrink while
    the last output was at ±45°, or under AIRSPEED_MIN); the feed-forward is
    ``FF·filtered target/(scaler·EAS2TAS)``; the output is FF+P+I+D in degrees of surface,
    returned in centidegrees inside ±4500."""
    s2 = scaler * scaler
    target_in = math.radians(desired_deg_s) * s2
    measured = rate_rad_s * s2
    if pid.reset:
        target, error, derivative = target_in, target_in - measured, 0.0
    else:
        target = pid.target + _lowpass_alpha(dt_s, gains.filt_target_hz) * (target_in - pid.target)
        error = pid.error + _lowpass_alpha(dt_s, gains.filt_error_hz) * (
            target - measured - pid.error)
        derivative = pid.derivative + _lowpass_alpha(dt_s, gains.filt_derivative_hz) * (
            (error - pid.error) / dt_s - pid.derivative)
    integrator = pid.integrator
    limit = abs(pid.last_out_deg) >= 45.0 or underspeed
    if gains.i > 0.0:
        if not limit or (integrator > 0.0 > error) or (integrator < 0.0 < error):
            integrator = min(max(integrator + error * gains.i * dt_s, -gains.imax), gains.imax)
    else:
        integrator = 0.0
    if underspeed:
        integrator = pid.integrator
    ff = math.degrees(target * gains.ff / (scaler * eas2tas_ratio))
    out = ff + math.degrees(error * gains.p + integrator + derivative * gains.d)
    return (min(max(out * 100.0, -4500.0), 4500.0),
            _new_rate_pid((target, error, derivative, integrator, False, out)))


def _centidegrees(angle_rad: float) -> int:
    """An angle as ArduPlane holds it in whole centidegrees: ``roll_sensor``/``pitch_sensor``
    (``degrees(roll) * 100`` stored in an int32), ``nav_roll_cd`` and ``nav_pitch_cd`` (the
    L1 controller's and TECS's demands likewise): C++'s float-to-int conversion, which cuts
    toward zero."""
    return int(math.degrees(angle_rad) * 100.0)


def roll_rate_demand_deg_s(nav_roll_rad: float, roll_rad: float, gains: AttitudeGains,
                           last_target_deg_s: float = 0.0) -> float:
    """``AP_RollController::get_servo_out``'s rate demand: the bank error over
    RLL2SRV_TCONST (the error in whole centidegrees, as ``nav_roll_cd − roll_sensor``, not
    wrapped: ``stabilize_roll`` passes the difference as it is), the demand turned the long
    way round if it would flip while the error is past 160° and at most +180°, inside
    ±RLL2SRV_RMAX."""
    err_deg = (_centidegrees(nav_roll_rad) - _centidegrees(roll_rad)) * 0.01
    rate = err_deg / gains.roll_tconst_s
    if abs(err_deg) > 160.0 and err_deg <= 180.0 and rate * last_target_deg_s < 0.0:
        rate = -rate * (abs(err_deg) + (180.0 - abs(err_deg)) * 2.0) / abs(err_deg)
    if gains.roll_rate_max_deg_s > 0.0:
        rate = min(max(rate, -gains.roll_rate_max_deg_s), gains.roll_rate_max_deg_s)
    return rate


def pitch_turn_offset_deg_s(roll_rad: float, pitch_rad: float, eas_mps: float,
                            eas2tas_ratio: float, gains: AttitudeGains) -> float:
    """``AP_PitchController::_get_coordination_rate_offset`` (upright): PTCH2SRV_RLL times a
    level coordinated turn's body pitch rate ``cosθ·|g/V·tanφ·sinφ|`` (deg/s), the bank
    limited to ±80°, V the TAS (at least AIRSPEED_MIN), none beyond 70° of pitch."""
    if abs(pitch_rad) > math.radians(70.0):
        return 0.0
    bank = min(max(roll_rad, -math.radians(80.0)), math.radians(80.0))
    tas = max(eas_mps * eas2tas_ratio, max(gains.airspeed_min_mps, 1.0))
    return math.cos(pitch_rad) * abs(math.degrees(G_MPS2 / tas * math.tan(bank) * math.sin(bank))
                                     ) * gains.pitch_roll_ff


def pitch_rate_demand_deg_s(nav_pitch_rad: float, roll_rad: float, pitch_rad: float,
                            eas_mps: float, eas2tas_ratio: float, gains: AttitudeGains) -> float:
    """``AP_PitchController::get_servo_out``'s rate demand (upright): the pitch error (whole
    centidegrees) over PTCH2SRV_TCONST plus the turn offset, inside −RMAX_DN..RMAX_UP, scaled
    down linearly from ROLL_LIMIT_DEG + 5° (at most 85°) of bank to nothing at 90°."""
    err_deg = (_centidegrees(nav_pitch_rad) - _centidegrees(pitch_rad)) * 0.01
    rate = err_deg / gains.pitch_tconst_s + pitch_turn_offset_deg_s(
        roll_rad, pitch_rad, eas_mps, eas2tas_ratio, gains)
    if gains.pitch_rate_max_down_deg_s > 0.0:
        rate = max(rate, -gains.pitch_rate_max_down_deg_s)
    if gains.pitch_rate_max_up_deg_s > 0.0:
        rate = min(rate, gains.pitch_rate_max_up_deg_s)
    bank_cd = abs(math.degrees(roll_rad) * 100.0)
    if bank_cd > 9000.0:
        bank_cd = 18000.0 - bank_cd
    margin_cd = min(gains.roll_limit_deg * 100.0 + 500.0, 8500.0)
    if bank_cd > margin_cd and abs(pitch_rad) < math.radians(70.0):
        rate *= 1.0 - (bank_cd - margin_cd) / (9000.0 - margin_cd)
    return rate


#: SERVOn_MAX − SERVOn_TRIM at the firmware's defaults (1900 − 1500 µs), the surfaces' half range
SERVO_HALF_RANGE_US = 400.0
#: the half range SIM_Aircraft reads a surface's PWM over (1000..2000 µs about 1500)
SITL_HALF_RANGE_US = 500.0


@dataclass(frozen=True, slots=True)
class ServoOutputs:
    """The scaled outputs of one loop: aileron, elevator, rudder in centidegrees (±4500),
    throttle in percent."""

    aileron_cd: float
    elevator_cd: float
    rudder_cd: float
    throttle_pct: float

    def __post_init__(self) -> None:
        _finite("servo outputs", self.aileron_cd, self.elevator_cd, self.rudder_cd,
                self.throttle_pct)
        for name in ("aileron_cd", "elevator_cd", "rudder_cd"):
            if abs(getattr(self, name)) > 4500.0:
                raise ValueError(f"{name} must be within ±4500, got {getattr(self, name)}")
        if not 0.0 <= self.throttle_pct <= 100.0:
            raise ValueError(f"throttle_pct must be within 0..100, got {self.throttle_pct}")

    def surfaces(self) -> Surfaces:
        """What the SITL reads from the PWM before its servo filter. ``SRV_Channel::
        pwm_from_angle`` puts ±4500 cd on SERVOn_MIN..TRIM..MAX, the firmware's 1100..1500..1900
        for the surfaces (``plane.parm`` sets only the RC inputs' ranges and SERVO3's), whole
        microseconds cut toward the trim; the SITL takes 1000..2000 as ±1
        (``Aircraft::filtered_servo_angle``): full deflection reads ±0.8. The throttle
        (``pwm_from_range`` on SERVO3 1000..2000) reads 0..1."""
        def angle(cd: float) -> float:
            return math.copysign(int(abs(cd) / 4500.0 * SERVO_HALF_RANGE_US),
                                 cd) / SITL_HALF_RANGE_US
        return _new_surfaces((angle(self.aileron_cd), angle(self.elevator_cd),
                              angle(self.rudder_cd), int(self.throttle_pct * 10.0) / 1000.0))


#: ``ServoOutputs(*values)`` and ``ControllerState(*values)``, written into their slots
#: (``flight_model.slot_writer``: once each a loop)
_new_servo_outputs = slot_writer(ServoOutputs)
_new_controller = slot_writer(ControllerState)


def control_step(body: BodyState, ctrl: ControllerState, demand: AttitudeDemand,
                 gains: AttitudeGains = PLANE_PARM
                 ) -> tuple[ServoOutputs, ControllerState]:
    """One ArduPlane attitude loop (``Plane::stabilize`` in an auto mode): the AHRS reads the
    body's attitude, rates and airspeed sensor (:attr:`BodyState.sensor_eas_mps`; the EKF
    taken as exact); the roll and pitch
    controllers turn ``nav_roll``/``nav_pitch`` into aileron and elevator
    (:func:`roll_rate_demand_deg_s`, :func:`pitch_rate_demand_deg_s`, :func:`rate_out` at
    :func:`speed_scaler`); the rudder is the aileron times KFF_RDDRMIX
    (``calc_nav_yaw_coordinated``; the yaw damper gives nothing at YAW2SRV_DAMP 0)."""
    roll, pitch, _ = body.euler_rad
    p, q, _ = body.gyro_rad_s
    return attitude_loops(roll, pitch, p, q, body.sensor_eas_mps, body.eas2tas, ctrl, demand,
                          gains)


def attitude_loops(roll: float, pitch: float, p: float, q: float, eas: float, ratio: float,
                   ctrl: ControllerState, demand: AttitudeDemand,
                   gains: AttitudeGains = PLANE_PARM) -> tuple[ServoOutputs, ControllerState]:
    """:func:`control_step` on what the AHRS reads of the body: roll and pitch (rad), the
    body rates p and q (rad/s), the airspeed sensor's EAS (m/s) and EAS2TAS, for a loop that
    has read them already (``rigid_body_mission.fly_mission``: TECS reads them too)."""
    dt = 1.0 / gains.loop_rate_hz
    scaler = speed_scaler(eas, gains)
    last_roll_target = ctrl.roll.target / max(scaler * scaler, 1e-9)
    roll_demand = roll_rate_demand_deg_s(demand.roll_rad, roll, gains,
                                         math.degrees(last_roll_target))
    aileron, roll_pid = rate_out(roll_demand, p, scaler, ratio, gains.roll_rate, ctrl.roll, dt,
                                 underspeed=eas <= gains.airspeed_min_mps)
    pitch_demand = pitch_rate_demand_deg_s(demand.pitch_rad, roll, pitch, eas, ratio, gains)
    elevator, pitch_pid = rate_out(pitch_demand, q, scaler, ratio, gains.pitch_rate, ctrl.pitch,
                                   dt, underspeed=eas <= 0.5 * gains.airspeed_min_mps)
    rudder = min(max(aileron * gains.rudder_mix, -4500.0), 4500.0)
    return (_new_servo_outputs((aileron, elevator, rudder, 100.0 * demand.throttle)),
            _new_controller((roll_pid, pitch_pid)))


def fly(body: BodyState, ctrl: ControllerState, demand: AttitudeDemand,
        gains: AttitudeGains = PLANE_PARM, model: PlaneModel = PLANE
        ) -> tuple[BodyState, ControllerState, ServoOutputs]:
    """One autopilot loop and the physics until the next: :func:`control_step`, then
    :func:`advance` for ``1/loop_rate_hz`` with its outputs held."""
    out, ctrl = control_step(body, ctrl, demand, gains)
    return advance(body, out.surfaces(), 1.0 / gains.loop_rate_hz, model), ctrl, out


def trim_surfaces(body: BodyState, throttle: float, model: PlaneModel = PLANE,
                  rudder_mix: float = 0.5, roll_accel_rad_s2: float = 0.0,
                  pitch_accel_rad_s2: float = 0.0) -> Surfaces:
    """The elevator and aileron (with the rudder mixed from it) that give ``body`` as it is
    (its angle of attack, sideslip, rates and airspeed) the pitch and roll accelerations asked
    (none: a trimmed state): where a flight in progress has its surfaces. Both moments are
    linear in their surface (SIM_Plane's force does not depend on the aileron; with
    ``c_lift_deltae``/``c_drag_deltae`` 0 not on the elevator either)."""
    alpha, beta = body.alpha_beta_rad
    eas = body.eas_mps
    density = SEA_LEVEL_DENSITY_KG_M3 / body.eas2tas ** 2

    def moments(aileron: float, elevator: float) -> Vec3:
        s = Surfaces(aileron, elevator, aileron * rudder_mix, throttle)
        force = aero_force_body_n(alpha, beta, eas, density, body.gyro_rad_s, s, model)
        return aero_moment_body(alpha, beta, eas, density, body.gyro_rad_s, s, force, model)

    l0, m0, _ = moments(0.0, 0.0)
    l1, _, _ = moments(1.0, 0.0)
    _, m1, _ = moments(0.0, 1.0)
    aileron = (roll_accel_rad_s2 - l0) / (l1 - l0) if l1 != l0 else 0.0
    elevator = (pitch_accel_rad_s2 - m0) / (m1 - m0) if m1 != m0 else 0.0
    aileron = min(max(aileron, -1.0), 1.0)
    elevator = min(max(elevator, -1.0), 1.0)
    return Surfaces(aileron, elevator, aileron * rudder_mix, throttle)


def trimmed(body: BodyState, demand: AttitudeDemand, gains: AttitudeGains = PLANE_PARM,
            model: PlaneModel = PLANE, roll_accel_rad_s2: float = 0.0,
            pitch_accel_rad_s2: float = 0.0) -> tuple[BodyState, ControllerState]:
    """``body`` with its servos at :func:`trim_surfaces` (for the angular accelerations
    given) and controllers whose first loop outputs them: the PID filters start from the
    current demand and rate, each integrator holds what the feed-forward and P term leave of
    the trim (within IMAX)."""
    surf = trim_surfaces(body, demand.throttle, model, gains.rudder_mix, roll_accel_rad_s2,
                         pitch_accel_rad_s2)
    body = replace(body, surfaces=surf)
    out, ctrl = control_step(body, ControllerState(), demand, gains)

    def settle(pid: RatePidState, have_cd: float, want: float, g: RatePidGains) -> RatePidState:
        integ = pid.integrator + math.radians((want * 4500.0 - have_cd) / 100.0)
        integ = min(max(integ, -g.imax), g.imax)
        return replace(pid, integrator=integ, reset=True)
    ctrl = ControllerState(settle(ctrl.roll, out.aileron_cd, surf.aileron, gains.roll_rate),
                           settle(ctrl.pitch, out.elevator_cd, surf.elevator, gains.pitch_rate))
    return body, ctrl


@dataclass(frozen=True, slots=True)
class LevelTrim:
    """Straight and level flight of the airframe at an airspeed: angle of attack (= pitch),
    elevator and throttle."""

    eas_mps: float
    alpha_rad: float
    elevator: float
    throttle: float

    def state(self, t_s: float = 0.0, altitude_m: float = 100.0, yaw_rad: float = 0.0,
              home_amsl_m: float = 0.0) -> BodyState:
        """The trimmed flight as a :class:`BodyState` heading ``yaw_rad`` at ``altitude_m``
        above home, its servos at the trim."""
        tas = self.eas_mps * eas2tas(home_amsl_m + altitude_m)
        return BodyState.from_euler(
            t_s, (0.0, 0.0, -altitude_m), (tas * math.cos(yaw_rad), tas * math.sin(yaw_rad), 0.0),
            0.0, self.alpha_rad, yaw_rad, surfaces=Surfaces(0.0, self.elevator, 0.0, self.throttle),
            home_amsl_m=home_amsl_m)


def level_trim(eas_mps: float, altitude_amsl_m: float, model: PlaneModel = PLANE,
               load_factor: float = 1.0, gyro_rad_s: Vec3 = (0.0, 0.0, 0.0)) -> LevelTrim:
    """The angle of attack whose body-z force carries the weight (bisection; the lift is
    monotonic below the stall), the elevator that zeroes the pitch moment there, the
    throttle whose thrust balances drag and the weight's share along the nose.
    ``load_factor`` (n, the body-z force in weights) and the body rates ``gyro_rad_s`` are
    those of a steady turn (:func:`turn_rates`): the wings then carry n times the weight at
    those rates (their pitch-rate lift and damping included); 1 and none: level flight."""
    _positive("eas_mps", eas_mps)
    _positive("load_factor", load_factor)
    density = SEA_LEVEL_DENSITY_KG_M3 / eas2tas(altitude_amsl_m) ** 2
    weight = model.mass_kg * G_MPS2
    none = Surfaces()

    def fz(alpha: float) -> float:
        f = aero_force_body_n(alpha, 0.0, eas_mps, density, gyro_rad_s, none, model)
        return f[2] + load_factor * weight * math.cos(alpha)

    lo, hi = -0.3, model.alpha_stall_rad
    if fz(lo) < 0.0 or fz(hi) > 0.0:
        raise ValueError(f"no flight at {eas_mps} m/s and {load_factor:g} g below the stall")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if fz(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    alpha = 0.5 * (lo + hi)
    force = aero_force_body_n(alpha, 0.0, eas_mps, density, gyro_rad_s, none, model)
    m0 = aero_moment_body(alpha, 0.0, eas_mps, density, gyro_rad_s, none, force, model)[1]
    m1 = aero_moment_body(alpha, 0.0, eas_mps, density, gyro_rad_s,
                          Surfaces(elevator=1.0), force, model)[1]
    throttle = (weight * math.sin(alpha) - force[0]) / model.thrust_n_per_throttle
    return LevelTrim(eas_mps, alpha, -m0 / (m1 - m0), throttle)


def turn_rates(roll_rad: float, pitch_rad: float, tas_mps: float, climb_angle_rad: float = 0.0
               ) -> tuple[float, Vec3]:
    """A steady coordinated turn banked ``roll_rad`` at ``tas_mps`` on a path
    ``climb_angle_rad`` above the horizon: its load factor (cos γ / cos φ, the body-z force
    in weights) and body rates (p, q, r) of the course turning at g·tan φ / (V·cos γ) about
    the vertical (the Euler kinematics of a yaw rate ψ̇ at constant roll and pitch:
    p = −ψ̇·sin θ, q = ψ̇·sin φ·cos θ, r = ψ̇·cos φ·cos θ)."""
    _positive("tas_mps", tas_mps)
    if abs(roll_rad) >= 0.5 * math.pi:
        raise ValueError(f"no steady turn at a bank of {math.degrees(roll_rad):g}°")
    cos_g = math.cos(climb_angle_rad)
    yaw_rate = G_MPS2 * math.tan(roll_rad) / (tas_mps * cos_g)
    st, ct = math.sin(pitch_rad), math.cos(pitch_rad)
    sp, cp = math.sin(roll_rad), math.cos(roll_rad)
    return cos_g / cp, (-yaw_rate * st, yaw_rate * sp * ct, yaw_rate * cp * ct)
