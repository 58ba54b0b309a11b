"""The simulator held to real ArduPlane SITL flights it was not fitted on.

Every flight of ``tests/data/arduplane_sitl_flights.json`` (the team's two sets of real
ArduPlane V4.7.0-dev SITL flights, ``plane`` model) is flown again in the simulator: same
mission from the lead-in on (densified points with their param2/param3, NAV_LOITER_TURNS with
their turns, radius and xtrack exit), same parameters, from the logged state where the lead-in
leg starts. The airframe's constants were fitted by ``benchmarks/calibrate_sim.py`` on the
``FIT`` flights only; the ``HELD_OUT`` flights — among them both of ``sync``'s own flights —
must be predicted: every corner's closest approach within 3 m of the real one, cross-track RMS
within 20 % of the real one. Real and simulated flights are measured by the same code
(``tools/digest_sitl_flights.window`` and ``compare_track``).
"""

from __future__ import annotations

import pytest

from tests.sitl_flights import flights, simulate

#: the flights the airframe constants were fitted on
FIT = ("A_plain_wpr50", "B40_c2_wpr50", "B40_c2_wpr50_L1p7", "b_p2_40_d80",
       "points_naive_d40", "loiter_all_arcs_d40")
#: the flights held out of the fit, which the model must predict
HELD_OUT = ("A_plain_wpr50_L1p7", "B40_c2_wpr50_L1p10", "B80_c2_wpr50", "B80_c2_wpr50_L1p7",
            "b_p2_40_d40", "loiter_hybrid_d40", "loiter_neck45_d40", "sync_d40_period15",
            "sync_d40_period7")

CORNER_TOL_M = 3.0
RMS_TOL = 0.20


def test_every_flight_is_fit_or_held_out() -> None:
    assert set(FIT) | set(HELD_OUT) == set(flights())
    assert not set(FIT) & set(HELD_OUT)
    assert {"sync_d40_period15", "sync_d40_period7"} <= set(HELD_OUT)


@pytest.mark.parametrize("name", HELD_OUT)
def test_held_out_corners_within_3_m(name: str) -> None:
    result, cmp = simulate(name)
    assert result.completed
    real = flights()[name]["real"]["corners_m"]
    for i, (c, r) in enumerate(zip(cmp.corners, real)):
        assert abs(c.flown_m - r) <= CORNER_TOL_M, f"w{i + 2}: sim {c.flown_m:.1f} m, real {r} m"


@pytest.mark.parametrize("name", HELD_OUT)
def test_held_out_crosstrack_rms_within_20_percent(name: str) -> None:
    _, cmp = simulate(name)
    real = flights()[name]["real"]["crosstrack_rms_m"]
    assert abs(cmp.crosstrack_rms_m - real) <= RMS_TOL * real, \
        f"cross-track RMS sim {cmp.crosstrack_rms_m:.2f} m, real {real} m"
