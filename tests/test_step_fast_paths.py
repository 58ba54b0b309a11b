"""The physics step's and the navigation's shortcuts give what the plain forms give, float for
float: the next state written into its slots (``flight_model._new_state``) against the
dataclass's constructor (the state and its checks), the memoised EAS→TAS ratio against the
formula, the navigation's velocity worked out once per state against
``AircraftState.ground_velocity``."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from companion.autopilot import guidance as gd
from companion.autopilot.flight_model import (
    ENCODER_AIRFRAME,
    ENCODER_AIRFRAME_STEEP,
    AircraftState,
    Airframe,
    Command,
    Wind,
    _new_state,
    step,
)
from companion.autopilot.mission_runner import AutoFlight, NavWaypoint
from companion.planning import atmosphere


def _values(state: AircraftState) -> tuple:
    return tuple(getattr(state, f.name) for f in dataclasses.fields(AircraftState))


def test_new_state_is_the_constructors_state() -> None:
    values = (0.5, 1.0, -2.0, 100.0, 0.3, 22.0, 0.1, 0.2, 0.01, 0.02, 0.1, 0.5, 1.0, 0.1, 0.2,
              0.03, 0.3, 0.4, 0.05, 0.06, 0.07, 0.08)
    fast, plain = _new_state(values), AircraftState(*values)
    assert fast == plain and _values(fast) == values
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.t_s = 1.0  # type: ignore[misc]
    for bad, message in ((math.nan, "east_m"), (math.inf, "east_m")):
        with pytest.raises(ValueError, match=message):
            _new_state(values[:1] + (bad,) + values[2:])
    with pytest.raises(ValueError, match="eas_mps"):
        _new_state(values[:5] + (0.0,) + values[6:])


def _outcome(make, values: tuple) -> object:
    try:
        return _values(make(values))
    except ValueError as e:
        return str(e)


def test_new_state_checks_as_the_constructor_does() -> None:
    """The written-out writer's shortcut of the check (a finite sum and a positive airspeed):
    every field non-finite in turn, the airspeed not positive, no turn acceleration (None),
    and finite values whose sum overflows (the constructor accepts them) give what the
    constructor gives: the same state or the same error."""
    names = [f.name for f in dataclasses.fields(AircraftState)]
    values = tuple(0.5 + 0.25 * k for k in range(len(names)))
    cases = [values]
    for k in range(len(names)):
        for bad in (math.nan, math.inf, -math.inf):
            cases.append(values[:k] + (bad,) + values[k + 1:])
    eas, bank = names.index("eas_mps"), names.index("bank_accel_mps2")
    for v in (0.0, -1.0):
        cases.append(values[:eas] + (v,) + values[eas + 1:])
    for eas_value in (22.0, math.nan, 0.0):
        case = list(values)
        case[bank], case[eas] = None, eas_value
        cases.append(tuple(case))
    cases.append((1.7e308, 1.7e308) + values[2:])
    for case in cases:
        assert _outcome(_new_state, case) == _outcome(lambda v: AircraftState(*v), case)
    assert _outcome(_new_state, (1.7e308, 1.7e308) + values[2:]) == (1.7e308, 1.7e308) \
        + values[2:]


@pytest.mark.parametrize("airframe", [Airframe(), ENCODER_AIRFRAME], ids=["forecast", "encoder"])
def test_step_chains_states_the_constructor_accepts(airframe: Airframe) -> None:
    state = AircraftState(0.0, 0.0, 0.0, 50.0, 0.0, 22.0)
    cmd = Command(math.radians(40.0), 1.0, 22.0)
    for _ in range(200):
        state = step(state, cmd, 0.02, airframe, 300.0, Wind(2.0, -1.0))
        assert state == AircraftState(*_values(state))
    assert state.roll_rad == pytest.approx(math.radians(40.0), abs=math.radians(3.0))


def test_memoised_eas2tas_is_the_formula() -> None:
    def formula(alt: float) -> float:
        theta = 1.0 - atmosphere.ISA_LAPSE_K_PER_M * alt / atmosphere.ISA_T0_K
        return 1.0 / math.sqrt(theta**atmosphere.ISA_EXPONENT)

    for alt in (0.0, 500.0, 500.0, -0.0, 1234.5678, 500.0, 1234.5678, 3000.0):
        assert atmosphere.eas2tas(alt) == formula(alt)
    assert math.isnan(atmosphere.eas2tas(math.nan))
    assert atmosphere.eas2tas(100.0) == formula(100.0)


def test_navigation_velocity_is_the_states() -> None:
    params = gd.ArduPlaneParams()
    wind = Wind(3.0, 1.0)
    start = AircraftState(0.0, 0.0, 0.0, 80.0, 0.4, params.airspeed_cruise_mps)
    flight = AutoFlight([NavWaypoint((0.0, 0.0, 80.0)), NavWaypoint((300.0, 400.0, 90.0)),
                         NavWaypoint((600.0, 0.0, 80.0))], start, params, Airframe(), wind,
                        first=1)
    for _ in range(300):
        flight.step()
        state = flight.state
        home = params.home_amsl_m
        assert flight.auto._velocity(state) == (
            *state.ground_velocity(home, flight.airframe, wind),
            state.tas_mps(home, flight.airframe))


def _scenarios() -> dict[str, tuple]:
    """Flights through every branch ``step`` writes out (the first-order lags and the max and
    min): the roll rate at its limit both ways, the bank past 71.6° (cos² at its 0.1 floor),
    the airspeed commanded below its 1 m/s floor, a climb faster than the airspeed (no
    horizontal speed), energy below the airspeed's (the kinetic floor), a step longer than
    the energy filter (its share at 1), with wind, for the three airframes sync and the
    forecast fly. Each: (airframe, start, [(command, steps)], dt, home AMSL, wind)."""
    turn = [(Command(math.radians(60.0), 3.0, 26.0), 150),
            (Command(math.radians(-60.0), -3.0, 20.0, 0.3, math.radians(60.0)), 150),
            (Command(math.radians(80.0), 0.0, 22.0), 100), (Command(0.0, 0.0, 22.0), 100)]
    low = [(Command(0.0, 5.0, 0.5), 200), (Command(math.radians(30.0), 40.0, 0.5), 100)]
    start = AircraftState(0.0, 10.0, -20.0, 100.0, 0.3, 22.0)
    drained = AircraftState(0.0, 0.0, 0.0, 100.0, 1.0, 1.0, energy_m2s2=-300.0)
    out: dict[str, tuple] = {}
    for name, airframe in (("forecast", Airframe()), ("encoder", ENCODER_AIRFRAME),
                           ("steep", ENCODER_AIRFRAME_STEEP)):
        out[f"{name} turns 50 Hz"] = (airframe, start, turn, 0.02, 584.0, Wind(3.0, -2.0))
        out[f"{name} turns 10 Hz"] = (airframe, start, turn, 0.1, 0.0, Wind())
        out[f"{name} slow"] = (airframe, start, low, 0.02, 584.0, Wind())
        out[f"{name} drained"] = (airframe, drained, low, 0.02, 0.0, Wind(1.0, 1.0))
        out[f"{name} 1 s steps"] = (airframe, start, [(c, 20) for c, _ in turn[:2]], 1.0, 0.0,
                                    Wind())
    return out


def _flown(scenario: tuple) -> list[list[float]]:
    airframe, state, commands, dt, home, wind = scenario
    rows = []
    for cmd, n in commands:
        for k in range(n):
            state = step(state, cmd, dt, airframe, home, wind)
            if k % 25 == 0 or k == n - 1:
                rows.append(list(_values(state)))
    return rows


def test_step_flies_the_plain_forms_floats() -> None:
    """``step`` with its lags, max and min written out flies what it flew with the builtins,
    float for float: ``tests/data/step_plain_floats.json`` holds the states of
    :func:`_scenarios` as main flew them before (commit 0b8e24e: every 25th step and each
    command's last)."""
    plain = json.loads((Path(__file__).parent / "data" / "step_plain_floats.json").read_text())
    scenarios = _scenarios()
    assert sorted(plain) == sorted(scenarios)
    for name, scenario in scenarios.items():
        assert _flown(scenario) == plain[name], name


def _navigation_cases() -> list[tuple]:
    """``l1_waypoint`` and ``roll_command_rad`` inputs through every branch they write out:
    on the leg, behind its start by more than L1, more than 3 s past its end, a leg of no
    length (toward the waypoint, and at it), slow and backwards velocities, the crosstrack
    integrator inside its band, clipped and off, a step over 0.1 s, the L1 capture's limit,
    NaN inputs; banks at and inside the load-factor and roll limits, pitches beyond ±60°."""
    integrating = gd.ArduPlaneParams(navl1_xtrack_i=0.05)
    short = gd.ArduPlaneParams(navl1_period_s=1.0, navl1_xtrack_i=0.05)  # L1 under 0.1 m slow
    params = [gd.ArduPlaneParams(), gd.ArduPlaneParams(navl1_xtrack_i=0.0),
              gd.ArduPlaneParams(roll_limit_deg=20.0),
              gd.ArduPlaneParams(airspeed_min_mps=0.5, roll_limit_deg=85.0)]
    legs = [((0.0, 0.0), (300.0, 100.0)), ((5.0, 5.0), (5.0, 5.0)),
            ((5.0, 5.0), (5.0 + 1e-7, 5.0))]
    positions = [(150.0, 52.0), (150.0, 48.0), (150.0, 50.01), (150.0, 30.0), (-200.0, -70.0),
                 (420.0, 150.0), (5.0, 5.0), (0.0, 40.0), (math.nan, 0.0)]
    velocities = [(20.0, 7.0), (0.0, 0.0), (0.05, 0.0), (-20.0, -5.0), (3.0, 24.0),
                  (math.nan, 1.0)]
    # (state, params, dt): the integrator from 0 over a step past 0.1 s, and at its clip
    # either side (the last indecision guard's turn ±3 rad), the integrator off
    updates = [(gd.L1State(), integrating, 0.5), (gd.L1State(0.0999, 3.0), integrating, 0.1),
               (gd.L1State(-0.0999, -3.0), integrating, 0.1), (gd.L1State(), short, 0.1),
               (gd.L1State(0.05, 0.0), params[1], 0.1)]
    out = []
    for (a, b) in legs:
        for pos in positions:
            for vel in velocities:
                for yaw in (0.3, 3.1):
                    for state, p, dt in updates:
                        out.append(("l1", (a, b, pos, vel, yaw, state, p, dt)))
    for accel in (-60.0, -5.0, 0.0, 3.0, 40.0, math.nan):
        for pitch in (-1.3, -0.2, 0.0, 0.4, 1.2, math.nan):
            for eas in (0.0, 1.2, 10.0, 22.0, 40.0, math.nan):
                for p in params:
                    out.append(("roll", (accel, pitch, eas, p)))
    return out


def _navigated(cases: list[tuple]) -> list[list[str]]:
    rows = []
    for kind, args in cases:
        if kind == "l1":
            o, s = gd.l1_waypoint(*args)
            rows.append([repr(v) for v in (o.lateral_accel_mps2, o.l1_distance_m,
                                           o.crosstrack_m, o.nu_rad, s.xtrack_i, s.last_nu)])
        else:
            rows.append([repr(gd.roll_command_rad(*args))])
    return rows


def test_navigation_gives_the_plain_forms_floats() -> None:
    """``l1_waypoint`` and ``roll_command_rad`` with their vector products and two-value max
    and min written out give what they gave with the helpers and builtins, float for float
    (repr: NaN and signed zeros alike): ``tests/data/navigation_plain_floats.json`` holds
    main's (0b8e24e) for :func:`_navigation_cases`."""
    plain = json.loads((Path(__file__).parent / "data" / "navigation_plain_floats.json")
                       .read_text())
    flown = _navigated(_navigation_cases())
    assert len(flown) == len(plain)
    for k, (a, b) in enumerate(zip(flown, plain)):
        assert a == b, (k, _navigation_cases()[k])
