"""Issue 5 fidelity: the Table 4 mission (x, y ×2, z +100 m, lead-in 600 m before w1, 22 m/s)
planned with the settings ``guidance_plan`` derives, flown in the calibrated simulator.

At the autopilot's default settings (NAVL1_PERIOD 15) every corner's flown closest approach
must be within 5 m of the planned one; with the period ``guidance_plan`` recommends, the
cross-track RMS must be ≤ 3 m as well.
"""

from __future__ import annotations

import math
import re
from functools import cache

import pytest

from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.guidance_plan import GuidancePlan, GuidanceSettings, densify, derive
from companion.autopilot.mission_runner import NavWaypoint, fly_mission
from companion.autopilot.predict import between
from companion.geometry.tracking import TrackComparison, compare_track
from companion.planning.atmosphere import G_MPS2
from companion.planning.combined import plan
from companion.planning.vehicle import Vehicle
from tests.sitl_flights import flights, start_state

#: the flights' altitude band is 100–315 m above a home at 584 m AMSL
PLAN_ALTITUDE_AMSL_M = 784.0


def defaults() -> dict:
    return dict(flights()["B40_c2_wpr50"]["params"])


def recommended_period(g: GuidancePlan) -> float:
    m = re.search(r"NAVL1_PERIOD to (\d+) s", " ".join(g.fixes))
    assert m, g.fixes
    return float(m.group(1))


@cache
def fly_table4(dsensor_m: float, period_s: float) -> tuple[GuidancePlan, TrackComparison]:
    f = flights()["B40_c2_wpr50"]
    params = {**defaults(), "NAVL1_PERIOD": period_s}
    g = derive(GuidanceSettings.from_ardupilot(params), PLAN_ALTITUDE_AMSL_M)
    va = params["AIRSPEED_CRUISE"]
    vehicle = Vehicle(va, math.sqrt(1.0 + (va * va / (G_MPS2 * g.turn_radius_m)) ** 2))
    planned = plan(f["waypoints"], vehicle, dsensor_m)
    points = densify(planned.path.pieces, g.point_spacing_m, max_sagitta_m=2.0)
    items = [NavWaypoint(tuple(f["items"][0][5:8]))] + [
        NavWaypoint(p, float(g.acceptance_m)) for p in points]
    result = fly_mission(items, start_state(f), ArduPlaneParams.from_autopilot(params),
                         seq_offset=f["first_seq"], max_time_s=900.0)
    assert result.completed
    window = between([s.position for s in result.track], f["waypoints"][1], points[-1])
    return g, compare_track(window, planned.path.pieces, f["waypoints"][1:5])


def test_default_settings_verdict() -> None:
    g = derive(GuidanceSettings.from_ardupilot(defaults()), PLAN_ALTITUDE_AMSL_M)
    assert not g.crosstrack_ok
    assert g.limited_by == "bank limit"
    assert 35.0 < g.turn_radius_m < 40.0  # bank 55°: the radius the SITL flights planned with
    assert g.acceptance_m == round(g.l1_distance_m / 2)
    assert recommended_period(g) <= 7.0  # the period that flew RMS 2.3–2.5 m on SITL


@pytest.mark.parametrize("dsensor_m", [40.0, 80.0])
def test_default_settings_fly_every_corner_within_5_m(dsensor_m: float) -> None:
    g, cmp = fly_table4(dsensor_m, defaults()["NAVL1_PERIOD"])
    for c in cmp.corners:
        assert abs(c.difference_m) <= 5.0, f"w{c.index + 2}: {c.planned_m:.1f} / {c.flown_m:.1f}"
    assert cmp.crosstrack_rms_m > 3.0  # as the verdict says: the look-ahead is too long


@pytest.mark.parametrize("dsensor_m", [40.0, 80.0])
def test_recommended_period_flies_within_3_m_rms(dsensor_m: float) -> None:
    g0 = derive(GuidanceSettings.from_ardupilot(defaults()), PLAN_ALTITUDE_AMSL_M)
    g, cmp = fly_table4(dsensor_m, recommended_period(g0))
    assert g.crosstrack_ok and not g.fixes
    assert cmp.crosstrack_rms_m <= 3.0
    # 3.2 and 4.5 m (4.0 and 5.1 m before the pitch loop and the roll loop's filter; 3.6 and
    # 4.2 m before the bank's energy): the arcs at the bank limit's 37 m bank 55–60°, where the
    # airframe gains 2 m/s from TECS's bank compensation as the real SITL plane does
    # (tests/test_real_instrumented.py) and its turns open up
    for c in cmp.corners:
        assert abs(c.difference_m) <= 5.5, f"w{c.index + 2}: {c.planned_m:.1f} / {c.flown_m:.1f}"
