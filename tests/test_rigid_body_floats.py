"""The rigid body's fast paths fly what its plain forms flew, float for float.

``tests/data/rigid_body_floats.json`` holds, as main's plain code (commit d5883b6: ``advance``
building a ``Surfaces`` and calling ``aero_force_body_n``/``aero_moment_body`` every physics
frame, ``control_step`` and TECS through their dataclasses) produced them, the ``repr`` of
every float of:

- closed-loop flights (``rigid_body_mission.fly_mission``, 1200 Hz): windows of calibration
  flights at NAVL1_PERIOD 15 and 7, every track sample, the items reached;
- open-loop :func:`rigid_body.fly` and :func:`rigid_body.advance` runs through what the inner
  loop writes out: odd surfaces, high rates and angles of attack past the stall clamp, a body
  at rest (no airspeed: no aerodynamic force), no servo lag, another physics rate, altitude,
  and a model with every coefficient non-zero (so no term of the force or moment can be
  dropped or reassociated unseen);
- TECS driven through its clips (throttle at its limits, pitch at its limits, climb and sink
  rate limits).

Python floats are IEEE doubles: any reordered operation changes some of these.

The two closed-loop flights were written again when ``rigid_body_mission.body_from`` began
trimming a banked start into the steady turn of its bank (branch ``handover``; the flights
start at −0.28° and −0.21° of roll, which the level trim had flown at 1 g without rates): by
the fast code, which main's plain code had matched float for float on them until then; the
flights moved by at most 0.30 m and 0.68 m in their 100 s. The open-loop rows are d5883b6's.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from companion.autopilot import rigid_body as rb
from companion.autopilot import rigid_body_mission as rm
from companion.autopilot import tecs
from companion.autopilot.guidance import ArduPlaneParams
from companion.planning.atmosphere import G_MPS2, eas2tas
from tests import sitl_flights as sf

DATA = Path(__file__).parent / "data" / "rigid_body_floats.json"

#: (flight, seconds flown): a period-15 and a period-7 calibration flight
FLIGHTS = (("B40_c2_wpr50", 100.0), ("B40_c2_wpr50_L1p7", 100.0))

#: every coefficient non-zero, none at its default
ODD_MODEL = rb.PlaneModel(
    wing_area_m2=0.47, span_m=1.93, chord_m=0.23, c_lift_0=0.51, c_lift_deltae=0.13,
    c_lift_a=6.1, c_lift_q=3.3, mcoeff=41.0, oswald=0.83, alpha_stall_rad=0.43, c_drag_q=0.07,
    c_drag_deltae=0.05, c_drag_p=0.09, c_y_0=0.011, c_y_b=-0.91, c_y_p=0.031, c_y_r=0.27,
    c_y_deltaa=0.021, c_y_deltar=-0.19, c_l_0=0.003, c_l_p=-0.93, c_l_b=-0.11, c_l_r=0.13,
    c_l_deltaa=0.23, c_l_deltar=-0.033, c_m_0=0.041, c_m_a=-0.73, c_m_q=-19.0,
    c_m_deltae=1.07, c_n_0=0.002, c_n_b=0.23, c_n_p=0.021, c_n_r=-0.97, c_n_deltaa=0.013,
    c_n_deltar=0.11, cg_offset_m=(-0.13, 0.017, -0.047), mass_kg=2.1, hover_throttle=0.66,
    servo_speed_s=0.11, physics_rate_hz=1000.0)


def _reprs(value: object) -> list[str]:
    """Every number of a value (dataclasses and tuples opened), as ``repr``."""
    if dataclasses.is_dataclass(value):
        return [r for f in dataclasses.fields(value) for r in _reprs(getattr(value, f.name))]
    if isinstance(value, tuple | list):
        return [r for v in value for r in _reprs(v)]
    return [repr(value)]


def _flight(name: str, seconds: float) -> list[list[str]]:
    f = sf.flights()[name]
    result = rm.fly_mission(sf.mission_items(f), sf.start_state(f),
                            ArduPlaneParams.from_autopilot(f["params"]), f["params"],
                            seq_offset=f["first_seq"], max_time_s=seconds)
    return ([_reprs(s) for s in result.track]
            + [_reprs([r.seq for r in result.reached]), [repr(result.completed)]])


def _open_loop_cases() -> dict[str, tuple]:
    """(model, start, [(surfaces, seconds)]) run through ``advance``."""
    level = rb.level_trim(22.0, 684.0).state(altitude_m=100.0, yaw_rad=0.4, home_amsl_m=584.0)
    spinning = replace(level, gyro_rad_s=(2.5, -1.7, 3.1),
                       velocity_ned_mps=(15.0, -9.0, 7.0))
    stalled = rb.BodyState.from_euler(0.0, (0.0, 0.0, -300.0), (8.0, 1.0, 6.0), 0.3, 1.1, -0.6,
                                      (0.4, 2.0, -0.8), rb.Surfaces(0.3, -0.7, 0.2, 0.9))
    inverted = rb.BodyState.from_euler(0.0, (10.0, -20.0, -150.0), (-18.0, 12.0, -3.0), 2.9,
                                       -0.4, 2.5, (-3.0, 0.5, 1.0), rb.Surfaces(), 1200.0)
    at_rest = rb.BodyState.from_euler(0.0, (0.0, 0.0, -50.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0)
    odd = [(rb.Surfaces(0.8, -0.8, 0.8, 1.0), 0.02), (rb.Surfaces(-0.37, 0.61, -0.19, 0.13),
                                                      0.5),
           (rb.Surfaces(0.0, 0.0, 0.0, 0.0), 0.3), (rb.Surfaces(-0.8, 0.8, -0.8, 0.0), 0.02),
           (rb.Surfaces(0.123, -0.456, 0.789, 0.321), 0.25)]
    no_lag = replace(rb.PLANE, servo_speed_s=0.0)
    return {
        "level odd surfaces": (rb.PLANE, level, odd),
        "spinning": (rb.PLANE, spinning, odd),
        "past the stall": (rb.PLANE, stalled, odd),
        "inverted high": (rb.PLANE, inverted, odd),
        "at rest": (rb.PLANE, at_rest, [(rb.Surfaces(0.5, 0.5, 0.5, 1.0), 0.02)] + odd[:2]),
        "no servo lag": (no_lag, spinning, odd),
        "400 Hz": (replace(rb.PLANE, physics_rate_hz=400.0), level, odd),
        "odd model level": (ODD_MODEL, level, odd),
        "odd model spinning": (ODD_MODEL, spinning, odd),
        "odd model stalled": (ODD_MODEL, stalled, odd),
    }


def _open_loop(model: rb.PlaneModel, body: rb.BodyState, steps: list) -> list[list[str]]:
    rows = []
    for inputs, seconds in steps:
        body = rb.advance(body, inputs, seconds, model)
        rows.append(_reprs(body))
    return rows


def _controlled() -> list[list[str]]:
    """``fly`` (``control_step`` then ``advance``) through demands that saturate the rate
    loops and the servos, slow and fast, from a trim."""
    level = rb.level_trim(22.0, 684.0).state(altitude_m=100.0, home_amsl_m=584.0)
    demand = rb.AttitudeDemand(0.0, level.euler_rad[1], 0.5)
    body, ctrl = rb.trimmed(level, demand)
    rows = [_reprs(body) + _reprs(ctrl)]
    demands = [(math.radians(65.0), 0.2, 1.0, 60), (math.radians(-70.0), -0.3, 0.0, 60),
               (0.1, 0.05, 0.55, 40), (math.radians(170.0), 0.4, 0.9, 30)]
    for roll, pitch, thr, n in demands:
        for k in range(n):
            body, ctrl, out = rb.fly(body, ctrl, rb.AttitudeDemand(roll, pitch, thr))
            if k % 5 == 0 or k == n - 1:
                rows.append(_reprs(body) + _reprs(ctrl) + _reprs(out))
    slow = replace(level, velocity_ned_mps=(6.0, 0.0, 1.0))
    body, ctrl = slow, rb.ControllerState()
    for _ in range(40):
        body, ctrl, out = rb.fly(body, ctrl, rb.AttitudeDemand(0.5, 0.3, 1.0))
        rows.append(_reprs(body) + _reprs(ctrl) + _reprs(out))
    return rows


def _tecs() -> list[list[str]]:
    """TECS from level flight through a big climb, a big descent and speed steps, the bank
    high (its feed-forward), clipped throttle and pitch."""
    p = tecs.TecsParams()
    s = tecs.start(100.0, 0.0, 22.5, 0.05, p)
    rows = []
    h, climb, eas = 100.0, 0.0, 22.0
    legs = [(300.0, 22.0, 0.0, 60), (300.0, 28.0, 1.1, 60), (20.0, 12.0, -0.9, 60),
            (100.0, 22.0, 0.2, 60)]
    for target, speed, bank, n in legs:
        for k in range(n):
            for j in range(5):
                s = tecs.update_50hz(s, climb, eas, 1.07, 0.3 * math.sin(k + j) - 0.1, p)
            s = tecs.update_pitch_throttle(s, target, speed, h, 1.07, bank, 0.8 * bank, p)
            climb = 10.0 * s.pitch_dem_rad + 2.0 * (s.throttle_dem - 0.5)
            h += climb * 0.1
            eas += 0.1 * (3.0 * (s.throttle_dem - 0.5) - 4.0 * s.pitch_dem_rad)
            rows.append(_reprs(s))
    return rows


def flown() -> dict[str, list[list[str]]]:
    out = {f"flight {name} {seconds:g} s": _flight(name, seconds) for name, seconds in FLIGHTS}
    for name, (model, body, steps) in _open_loop_cases().items():
        out[f"advance {name}"] = _open_loop(model, body, steps)
    out["fly"] = _controlled()
    out["tecs"] = _tecs()
    return out


@pytest.fixture(scope="module")
def plain() -> dict[str, list[list[str]]]:
    return json.loads(DATA.read_text())


@pytest.mark.parametrize("name", [f"flight {n} {s:g} s" for n, s in FLIGHTS])
def test_closed_loop_flight_is_mains_float_for_float(plain, name: str) -> None:
    flight, seconds = FLIGHTS[[f"flight {n} {s:g} s" for n, s in FLIGHTS].index(name)]
    rows = _flight(flight, seconds)
    assert len(rows) == len(plain[name])
    for k, (a, b) in enumerate(zip(rows, plain[name])):
        assert a == b, (name, k)


def test_open_loop_physics_control_and_tecs_are_mains_float_for_float(plain) -> None:
    ours = {f"advance {n}": _open_loop(*case) for n, case in _open_loop_cases().items()}
    ours["fly"] = _controlled()
    ours["tecs"] = _tecs()
    assert sorted(ours) == sorted(k for k in plain if not k.startswith("flight "))
    for name, rows in ours.items():
        assert len(rows) == len(plain[name]), name
        for k, (a, b) in enumerate(zip(rows, plain[name])):
            assert a == b, (name, k)


def plain_frame(state: rb.BodyState, inputs: rb.Surfaces,
                model: rb.PlaneModel = rb.PLANE) -> rb.BodyState:
    """One physics frame as main's ``advance`` (d5883b6) made it, through the documented
    functions: the servo lag into a ``Surfaces``, the state's own altitude, body velocity and
    angles (``BodyState.altitude_amsl_m``, ``velocity_body_mps``, ``alpha_beta_rad``),
    ``eas2tas``, ``aero_force_body_n`` (with ``lift_coefficient`` and ``drag_coefficient``),
    ``aero_moment_body``, ``_rotate_normalize``, then the semi-implicit Euler step."""
    dt = 1.0 / model.physics_rate_hz
    k = rb._servo_filter_gain(model, dt)
    old = state.surfaces
    surf = rb.Surfaces(*(x + (u - x) * k for x, u in (
        (old.aileron, inputs.aileron), (old.elevator, inputs.elevator),
        (old.rudder, inputs.rudder), (old.throttle, inputs.throttle))))
    ratio = eas2tas(state.altitude_amsl_m)
    density = rb.SEA_LEVEL_DENSITY_KG_M3 / (ratio * ratio)
    vel = state.velocity_ned_mps
    eas = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2]) / ratio
    alpha, beta = state.alpha_beta_rad
    force = rb.aero_force_body_n(alpha, beta, eas, density, state.gyro_rad_s, surf, model)
    moment = rb.aero_moment_body(alpha, beta, eas, density, state.gyro_rad_s, surf, force,
                                 model)
    gyro = tuple(w + a * dt for w, a in zip(state.gyro_rad_s, moment))
    m = rb._rotate_normalize(state.dcm, gyro[0] * dt, gyro[1] * dt, gyro[2] * dt)
    accel = ((force[0] + surf.throttle * model.thrust_n_per_throttle) * (1.0 / model.mass_kg),
             force[1] * (1.0 / model.mass_kg), force[2] * (1.0 / model.mass_kg))
    ax, ay, az = accel
    vel = (vel[0] + (m[0] * ax + m[1] * ay + m[2] * az) * dt,
           vel[1] + (m[3] * ax + m[4] * ay + m[5] * az) * dt,
           vel[2] + (m[6] * ax + m[7] * ay + m[8] * az + G_MPS2) * dt)
    pos = tuple(x + v * dt for x, v in zip(state.position_ned_m, vel))
    return rb.BodyState(state.t_s + dt, pos, vel, m, gyro, surf, state.home_amsl_m)


def _random_states(n: int, seed: int) -> list[tuple[rb.BodyState, rb.Surfaces]]:
    """Bodies in every attitude, fast and slow (at rest, and flying backwards), spinning,
    the angle of attack anywhere (either side of the stall clamp), at altitude, with random
    servo positions and inputs."""
    rng = np.random.default_rng(seed)
    out = []
    for j in range(n):
        speed = [0.0, 0.3, 8.0, 22.0, 40.0][j % 5]
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        velocity = tuple(float(x) for x in speed * direction)
        if j % 7 == 0:  # along the nose: the angle of attack small
            velocity = (speed, 0.0, 0.0)
        body = rb.BodyState.from_euler(
            float(rng.uniform(0, 5)), tuple(float(x) for x in rng.uniform(-300, 300, 3)),
            velocity, *(float(x) for x in rng.uniform(-math.pi, math.pi, 3)),
            tuple(float(x) for x in rng.normal(0.0, [0.0, 0.5, 3.0][j % 3], 3)),
            rb.Surfaces(*(float(x) for x in rng.uniform(-1, 1, 3)), float(rng.uniform(0, 1))),
            float(rng.uniform(0.0, 2000.0)))
        inputs = rb.Surfaces(*(float(x) for x in rng.uniform(-0.8, 0.8, 3)),
                             float(rng.uniform(0, 1)))
        out.append((body, inputs))
    return out


@pytest.mark.parametrize("model", [rb.PLANE, ODD_MODEL, replace(rb.PLANE, servo_speed_s=0.0),
                                   replace(ODD_MODEL, alpha_stall_rad=-0.2, mcoeff=7.0)],
                         ids=["plane", "odd", "no lag", "odd stall"])
def test_advance_is_the_documented_functions_frame_by_frame(model: rb.PlaneModel) -> None:
    """``advance``'s written-out frame gives what the readable functions give, float for
    float (``repr``: signed zeros too): each of 12 frames from each of 150 random bodies, and
    the 12 at once (its time then counted in whole frames)."""
    dt = 1.0 / model.physics_rate_hz
    for body, inputs in _random_states(150, 8):
        plain = body
        for _ in range(12):
            fast = rb.advance(plain, inputs, dt, model)
            plain = plain_frame(plain, inputs, model)
            assert _reprs(fast) == _reprs(plain), body
        at_once = rb.advance(body, inputs, 12 * dt, model)
        assert _reprs(at_once)[1:] == _reprs(plain)[1:] and at_once.t_s == body.t_s + 12 * dt


def _built(make, values: tuple) -> object:
    try:
        return _reprs(make(values))
    except ValueError as e:
        return f"ValueError: {e}"


_BODY = (0.5, (1.0, 2.0, -3.0), (20.0, 1.0, -0.5), rb.dcm_from_euler(0.1, 0.2, 0.3),
         (0.1, -0.2, 0.3), rb.Surfaces(0.1, 0.2, 0.3, 0.4), 584.0)
_TECS = tuple(0.25 * k for k in range(25))


@pytest.mark.parametrize(("writer", "cls", "good", "bad"), [
    (rb._new_body, rb.BodyState, _BODY,
     [_BODY[:1] + ((1.0, 2.0),) + _BODY[2:], _BODY[:2] + ((math.nan, 0.0, 0.0),) + _BODY[3:],
      (math.inf,) + _BODY[1:]]),
    (rb._new_surfaces, rb.Surfaces, (0.1, -0.2, 0.3, 0.9), [(0.1, math.nan, 0.3, 0.9)]),
    (rb._new_rate_pid, rb.RatePidState, (0.1, 0.2, 0.3, 0.4, False, 12.0),
     [(0.1, 0.2, 0.3, math.inf, False, 12.0)]),
    (rb._new_servo_outputs, rb.ServoOutputs, (100.0, -4500.0, 20.0, 55.0),
     [(4600.0, 0.0, 0.0, 50.0), (0.0, 0.0, 0.0, 101.0), (0.0, math.nan, 0.0, 50.0)]),
    (rb._new_controller, rb.ControllerState, (rb.RatePidState(0.1), rb.RatePidState(0.2)), []),
    (rm._new_demand, rb.AttitudeDemand, (0.3, -0.1, 0.6),
     [(0.3, -0.1, 1.5), (math.nan, 0.0, 0.5)]),
    (tecs._new_state, tecs.TecsState, _TECS,
     [_TECS[:1] + (math.nan,) + _TECS[2:], _TECS[:21] + (math.inf,) + _TECS[22:]]),
], ids=["body", "surfaces", "rate pid", "servo outputs", "controller", "demand", "tecs"])
def test_slot_writers_build_what_the_constructors_build(writer, cls, good, bad) -> None:
    """The values written into the slots (``flight_model.slot_writer``) give the state the
    frozen constructor gives, frozen, and the same error for what it refuses."""
    built = writer(good)
    assert type(built) is cls and built == cls(*good) and _reprs(built) == _reprs(cls(*good))
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(built, dataclasses.fields(cls)[0].name, good[0])
    for values in bad:
        refused = _built(writer, values)
        assert isinstance(refused, str) and refused == _built(lambda v: cls(*v), values)


def test_finite_values_whose_sum_overflows_are_accepted() -> None:
    """The checks' summed shortcut passes on to the value by value check, which accepts
    them, as the constructors did."""
    values = (1.7e308, 1.7e308, 0.0, 0.0, True, 0.0)
    assert _reprs(rb._new_rate_pid(values)) == _reprs(rb.RatePidState(*values))[:4] + [
        "True", "0.0"] == ["1.7e+308", "1.7e+308", "0.0", "0.0", "True", "0.0"]
