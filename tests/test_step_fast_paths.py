"""The physics step's and the navigation's shortcuts give what the plain forms give, float for
float: the next state written into its slots (``flight_model._new_state``) against the
dataclass's constructor, the memoised EAS→TAS ratio against the formula, the navigation's
velocity worked out once per state against ``AircraftState.ground_velocity``."""

from __future__ import annotations

import dataclasses
import math

import pytest

from companion.autopilot import guidance as gd
from companion.autopilot.flight_model import (
    ENCODER_AIRFRAME,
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
        theta = 1.0 - atmosphere._ISA_LAPSE_K_PER_M * alt / atmosphere._ISA_T0_K
        return 1.0 / math.sqrt(theta**atmosphere._ISA_EXPONENT)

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
