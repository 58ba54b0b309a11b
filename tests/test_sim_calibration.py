"""The simulator held to real ArduPlane SITL flights (autopilot-facts.md "Tracking").

Each row of the Tracking table is flown again in the simulator, same mission (lead-in, the
uploaded points), same parameters, from the logged state where the lead-in leg starts. The
simulator must reproduce the row: cross-track RMS within ±30 % (or ±2 m) of the measured one,
the flown closest approach at every corner w2..w5 within 5 m of the measured one.
"""

from __future__ import annotations

import pytest

from tests.sitl_tracking import flights, simulate

#: autopilot-facts.md "Tracking": NAVL1_PERIOD, flown closest approach at w2..w5 (m),
#: cross-track max and RMS (m) measured on the real flights
TRACKING = {
    "A_plain_wpr50": (15, (22.3, 16.1, 15.8, 17.1), 87.9, 18.9),
    "A_plain_wpr50_L1p7": (7, (15.6, 7.3, 7.1, 8.8), 63.0, 10.4),
    "B40_c2_wpr50": (15, (21.9, 26.2, 16.9, 25.7), 58.1, 16.0),
    "B80_c2_wpr50": (15, (21.7, 50.5, 16.4, 61.7), 56.4, 15.7),
    "B40_c2_wpr50_L1p10": (10, (26.4, 34.8, 23.2, 32.3), 31.9, 6.7),
    "B40_c2_wpr50_L1p7": (7, (29.9, 36.7, 22.7, 36.6), 13.6, 2.5),
    "B80_c2_wpr50_L1p7": (7, (29.8, 65.7, 21.9, 78.6), 14.9, 2.3),
}

#: the "param2 = 40 on every point" flights of the second table: flown closest approach at
#: w2..w5 measured on their tracks (worst |flown − planned| 3.5 / 3.6 m)
PARAM2_40 = {
    "b_p2_40_d40": (34.0, 39.6, 28.2, 40.0),
    "b_p2_40_d80": (34.2, 65.8, 28.1, 77.7),
}

CORNER_TOL_M = 5.0


def rms_ok(sim: float, measured: float) -> bool:
    return abs(sim - measured) <= max(0.3 * measured, 2.0)


@pytest.mark.parametrize("name", sorted(TRACKING))
def test_row_parameters_are_the_flights(name: str) -> None:
    assert flights()[name]["params"]["NAVL1_PERIOD"] == TRACKING[name][0]


@pytest.mark.parametrize("name", sorted(TRACKING))
def test_corners_within_5_m_of_the_real_flight(name: str) -> None:
    result, cmp = simulate(name)
    assert result.completed
    flown = [c.flown_m for c in cmp.corners]
    for i, (sim, real) in enumerate(zip(flown, TRACKING[name][1])):
        assert abs(sim - real) <= CORNER_TOL_M, f"w{i + 2}: sim {sim:.1f} m, real {real} m"


@pytest.mark.parametrize("name", sorted(TRACKING))
def test_crosstrack_rms_within_30_percent_or_2_m(name: str) -> None:
    _, cmp = simulate(name)
    measured = TRACKING[name][3]
    assert rms_ok(cmp.crosstrack_rms_m, measured), \
        f"cross-track RMS sim {cmp.crosstrack_rms_m:.1f} m, real {measured} m"


@pytest.mark.parametrize("name", sorted(PARAM2_40))
def test_param2_flights_corners(name: str) -> None:
    result, cmp = simulate(name)
    assert result.completed
    for i, (c, real) in enumerate(zip(cmp.corners, PARAM2_40[name])):
        assert abs(c.flown_m - real) <= CORNER_TOL_M, f"w{i + 2}: sim {c.flown_m:.1f}, {real}"


def test_period_ordering_as_on_the_real_aircraft() -> None:
    """Lower NAVL1_PERIOD tracks the dense path better: RMS 15 s > 10 s > 7 s."""
    rms = [simulate(n)[1].crosstrack_rms_m
           for n in ("B40_c2_wpr50", "B40_c2_wpr50_L1p10", "B40_c2_wpr50_L1p7")]
    assert rms[0] > rms[1] > rms[2]


def test_reached_events_follow_the_mission_order() -> None:
    f = flights()["B40_c2_wpr50"]
    result, _ = simulate("B40_c2_wpr50")
    seqs = [e.seq for e in result.reached]
    assert seqs == list(range(f["leadin_seq"], f["last_seq"] + 1))
