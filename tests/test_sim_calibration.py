"""The simulator held to real ArduPlane SITL flights it was not fitted on.

Every flight of ``tests/data/arduplane_sitl_flights.json`` (the team's two sets of real
ArduPlane V4.7.0-dev SITL flights, ``plane`` model) is flown again in the simulator: same
mission from the lead-in on (densified points with their param2/param3, NAV_LOITER_TURNS with
their turns, radius and xtrack exit), same parameters, from the logged state where the lead-in
leg starts. The airframe's constants were fitted by ``benchmarks/calibrate_sim.py`` on the
``FIT`` flights only; the ``HELD_OUT`` flights — among them both of ``sync``'s own flights —
are held to the target: every corner's closest approach within 3 m of the real one,
cross-track RMS within 20 % of the real one. Those the model does not yet meet are named in
``MISSES`` with how far off it is (README "The simulator, held to a real ArduPlane"). Real
and simulated flights are measured by the same code (``companion.autopilot.predict.between``,
from the closest approach to w1 to that to w6, and ``compare_track``).
"""

from __future__ import annotations

import pytest

from companion.autopilot import rigid_body_mission
from companion.autopilot.guidance import ArduPlaneParams
from tests.sitl_flights import flights, measure, mission_items, simulate, start_state

#: the flights the airframe constants were fitted on
FIT = ("A_plain_wpr50", "B40_c2_wpr50", "B40_c2_wpr50_L1p7", "b_p2_40_d80",
       "points_naive_d40", "loiter_all_arcs_d40")
#: the flights held out of the fit, which the model must predict
HELD_OUT = ("A_plain_wpr50_L1p7", "B40_c2_wpr50_L1p10", "B80_c2_wpr50", "B80_c2_wpr50_L1p7",
            "b_p2_40_d40", "loiter_hybrid_d40", "loiter_neck45_d40", "sync_d40_period15",
            "sync_d40_period7")

CORNER_TOL_M = 3.0
RMS_TOL = 0.20

#: held-out flights the model does not yet predict within the target, with the worst corner
#: error (m) and the cross-track RMS error (fraction) it makes on them — each asserted as an
#: upper bound (a regression fails), and the target test is a strict xfail (a fix shows up).
#: Since the airframe carries the energy TECS's bank compensation puts in (the speed and climb
#: the real plane gains rolling into a steep turn, tests/test_real_instrumented.py) the old
#: NAVL1_PERIOD 15 flights of densified points are predicted within 14 % (b_p2_40_d40,
#: sync_d40_period15: were 27–29 % tight); since the roll loop has ArduPlane's rate-target
#: filter and one control loop of latency (a steep roll-in overshoots as the real one does)
#: B40_c2_wpr50_L1p10 and loiter_neck45_d40 pass, and since the airframe flies ArduPlane's
#: pitch loop (the pitch controller's turn offset raising the nose above TECS's demand as the
#: SITL plane slips, TECS's pitch loop answering the bank's energy at once; the nose held to
#: the logged pitch, tests/test_real_instrumented.py) A_plain_wpr50_L1p7 does (+16 %; +24 %
#: with the roll loop alone, +27 % before), and since its throttle stops at THR_MAX and moves
#: at THR_SLEWRATE and a turn adds SIM_Plane's induced drag (both held to the logged throttle
#: and drag, tests/test_real_instrumented.py) loiter_hybrid_d40 does (corner 2.5 m, was
#: 3.8 m; A_plain_wpr50_L1p7 +5 %). Left: densified points at NAVL1_PERIOD 7, which the model
#: still swings wider than the real plane (+62 %, its corner 5.0 m; were +84 % and 5.3 m):
#: within the first second of a steep roll-in the real nose overshoots the pitch loop's ~5°
#: above TECS's demand by another 5–7° and comes back within ~1.5 s (its load factor swings
#: from up to 3 g to near 0 g, and with it the course rate, from twice the sustained one to
#: near none: benchmarks/rollin_sideslip.py; not the sideslip, whose side force is a tenth of
#: it), which the model's pitch loop does not do.
MISSES = {
    "B80_c2_wpr50_L1p7": (5.0, 0.63),
}


def test_every_flight_is_fit_or_held_out() -> None:
    assert set(FIT) | set(HELD_OUT) == set(flights())
    assert not set(FIT) & set(HELD_OUT)
    assert {"sync_d40_period15", "sync_d40_period7"} <= set(HELD_OUT)


def errors(name: str) -> tuple[float, float]:
    """Worst per-corner |sim − real| (m) and the cross-track RMS error as a fraction."""
    result, cmp = simulate(name)
    assert result.completed
    real = flights()[name]["real"]
    corner = max(abs(c.flown_m - r) for c, r in zip(cmp.corners, real["corners_m"]))
    rms = real["crosstrack_rms_m"]
    return corner, abs(cmp.crosstrack_rms_m - rms) / rms


def _target(name: str):
    if name in MISSES:
        return pytest.param(name, marks=pytest.mark.xfail(
            strict=True, reason=f"known miss: bounds {MISSES[name]} (README table)"))
    return name


@pytest.mark.parametrize("name", [_target(n) for n in HELD_OUT])
def test_held_out_flight_predicted_within_3_m_per_corner_and_20_percent_rms(name: str
                                                                             ) -> None:
    corner, rms = errors(name)
    assert corner <= CORNER_TOL_M and rms <= RMS_TOL, f"corner {corner:.1f} m, RMS {rms:.0%}"


@pytest.mark.parametrize("name", sorted(MISSES))
def test_known_misses_stay_within_their_bounds(name: str) -> None:
    corner, rms = errors(name)
    bound_corner, bound_rms = MISSES[name]
    assert corner <= bound_corner and rms <= bound_rms, f"corner {corner:.1f} m, RMS {rms:.0%}"


@pytest.mark.parametrize("name", [_target(n) for n in ("sync_d40_period15", "sync_d40_period7")])
def test_sync_own_flights_are_held_out_and_predicted(name: str) -> None:
    assert name in HELD_OUT
    corner, rms = errors(name)
    assert corner <= CORNER_TOL_M and rms <= RMS_TOL


def test_period_ordering_as_on_the_real_autopilot() -> None:
    """As the real autopilot showed: `sync` at period 7 tracks far better than at 15 (real
    3.61 / 14.21 m, 0.25; the model 4.00 / 12.94 m, 0.31 — it flies period 7's quick
    corrections wider than the real plane; 0.32 before the roll loop's filter and latency,
    0.28 before the bank's energy was modelled)."""
    assert simulate("sync_d40_period7")[1].crosstrack_rms_m < \
        0.35 * simulate("sync_d40_period15")[1].crosstrack_rms_m


def rigid_body_errors(name: str) -> tuple[float, float]:
    """:func:`errors` for the rigid-body plane (``companion/autopilot/rigid_body.py``: SIM_Plane
    and ArduPlane's attitude loops and TECS, reimplemented, nothing fitted) flown closed loop
    at SIM_RATE_HZ (1200 Hz; at period 7 the closed loop amplifies the smallest change of the
    physics: README, "The simulator, held to a real ArduPlane") with the flight's parameters."""
    f = flights()[name]
    result = rigid_body_mission.fly_mission(mission_items(f), start_state(f),
                                            ArduPlaneParams.from_autopilot(f["params"]),
                                            f["params"], seq_offset=f["first_seq"],
                                            max_time_s=900.0)
    assert result.completed
    cmp = measure(f, result)
    real = f["real"]
    corner = max(abs(c.flown_m - r) for c, r in zip(cmp.corners, real["corners_m"]))
    rms = real["crosstrack_rms_m"]
    return corner, abs(cmp.crosstrack_rms_m - rms) / rms


@pytest.mark.parametrize("name", HELD_OUT)
def test_rigid_body_predicts_every_held_out_flight(name: str) -> None:
    """The rigid body predicts all nine held-out flights within the target, the point mass's
    miss among them (``B80_c2_wpr50_L1p7``: worst corner 0.7 m, RMS −6 %, where the point mass
    is 5.0 m / +62 %): measured 0.5–1.7 m per corner, −7…+5 % RMS
    (``benchmarks/rigid_body_calibration.py`` prints every flight, FIT ones too). Nothing in
    it was fitted, on these flights or any other; without the SITL airspeed sensor's reading
    (EAS over EAS2TAS once more) it was 4–22 % tight at period 15 and missed two."""
    corner, rms = rigid_body_errors(name)
    assert corner <= CORNER_TOL_M and rms <= RMS_TOL, f"corner {corner:.1f} m, RMS {rms:.0%}"
