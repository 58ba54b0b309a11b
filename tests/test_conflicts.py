"""Conflict prediction on the timed path: closed-form encounters and a fine brute-force oracle."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.errors import InputError
from companion.geometry.pieces import Arc, Line, Path
from companion.planning.conflicts import (
    PAD_SIGMAS,
    REFINE_BELOW,
    ProtectedVolume,
    TimedPath,
    predict,
)
from companion.planning.traffic import Track, TrafficPicture

VOL = ProtectedVolume(150.0, 50.0)


def _track(p, v, *, sp=0.0, sv=0.0, sz=0.0, szv=0.0, t=0.0, ident="T"):
    return Track(ident, t, p, v, position_sigma_m=sp, velocity_sigma_mps=sv, vertical_sigma_m=sz,
                 climb_sigma_mps=szv)


def test_head_on_on_a_line_conflicts_when_the_closing_distance_reaches_the_volume():
    path = Path([Line((0.0, 0.0, 100.0), (5000.0, 0.0, 100.0))])
    trk = _track((3000.0, 0.0, 100.0), (-30.0, 0.0, 0.0), sp=20.0, sv=2.0)
    (p,) = predict(path, 0.0, 20.0, [trk], now_s=0.0, volume=VOL, horizon_s=120.0)
    # 3000 − 50 t − k (20 + 2 t) = 150, k = PAD_SIGMAS  →  t = (2850 − 20 k) / (50 + 2 k)
    assert p.time_to_conflict_s == pytest.approx(
        (2850.0 - 20.0 * PAD_SIGMAS) / (50.0 + 2.0 * PAD_SIGMAS), abs=0.02)
    # co-altitude: the vertical term is 0 while the horizontal one is below it near the meeting
    assert p.min_separation == pytest.approx(0.0, abs=1e-9)
    assert p.time_to_conflict_s < p.time_of_min_s < 3170.0 / 48.0


def test_vertical_separation_alone_keeps_a_crossing_clear():
    path = Path([Line((0.0, 0.0, 100.0), (5000.0, 0.0, 100.0))])
    above = _track((1000.0, -1000.0, 160.0), (0.0, 20.0, 0.0))  # crosses over, 60 m above
    (p,) = predict(path, 0.0, 20.0, [above], 0.0, VOL, 100.0)
    assert p.time_to_conflict_s is None
    assert p.min_separation == pytest.approx(60.0 / 50.0, abs=1e-6)
    assert p.vertical_m == pytest.approx(60.0, abs=1e-6)


def test_on_an_arc_the_first_conflict_is_where_the_chord_reaches_the_radius():
    r = 300.0
    arc = Arc((0.0, 0.0, 100.0), (0.0, 0.0, 1.0), r, (r, 0.0, 100.0), 2 * math.pi)
    path = Path([arc])
    phi_obstacle = 2.0  # rad along the circle
    q = (r * math.cos(phi_obstacle), r * math.sin(phi_obstacle), 100.0)
    (p,) = predict(path, 0.0, 25.0, [_track(q, (0.0, 0.0, 0.0))], 0.0, VOL, 60.0)
    dphi = 2.0 * math.asin(150.0 / (2.0 * r))  # chord 150 m
    assert p.time_to_conflict_s == pytest.approx((phi_obstacle - dphi) * r / 25.0, abs=0.02)
    assert p.time_of_min_s == pytest.approx(phi_obstacle * r / 25.0, abs=0.05)
    assert p.min_separation == pytest.approx(0.0, abs=0.005)


def test_intruder_at_the_circle_centre_is_at_a_constant_distance():
    r = 200.0
    arc = Arc((0.0, 0.0, 100.0), (0.0, 0.0, 1.0), r, (r, 0.0, 100.0), 2 * math.pi)
    (p,) = predict(Path([arc]), 0.0, 20.0, [_track((0.0, 0.0, 100.0), (0.0, 0.0, 0.0), sp=10.0)],
                   0.0, VOL, 30.0)
    assert p.time_to_conflict_s is None
    assert p.min_separation == pytest.approx((200.0 - PAD_SIGMAS * 10.0) / 150.0, abs=1e-6)


def _brute(path, s0, v, trk, horizon, step=2e-3):
    own = TimedPath(path, s0, v)
    t = np.arange(0.0, horizon + step / 2, step)
    pos = own.positions(t)
    q = np.array(trk.position_m) + np.outer(t - trk.time_s, trk.velocity_mps)
    d = pos - q
    age = np.maximum(0.0, t - trk.time_s)
    h = np.hypot(d[:, 0], d[:, 1]) - PAD_SIGMAS * (trk.position_sigma_m
                                                   + trk.velocity_sigma_mps * age)
    z = np.abs(d[:, 2]) - PAD_SIGMAS * (trk.vertical_sigma_m + trk.climb_sigma_mps * age)
    g = np.maximum(h / VOL.horizontal_m, z / VOL.vertical_m)
    inside = np.nonzero(g < 1.0)[0]
    return g.min(), (t[inside[0]] if inside.size else None)


_coord = st.floats(-1500.0, 1500.0)
_speed = st.floats(-40.0, 40.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_coord, _coord, _coord, _speed, _speed, st.floats(-3.0, 3.0)),
                min_size=1, max_size=6),
       st.floats(0.0, 500.0), st.floats(12.0, 30.0))
def test_matches_a_fine_brute_force_on_a_line_arc_line_path(raw, s0, v):
    line1 = Line((-800.0, 0.0, 100.0), (0.0, 0.0, 100.0))
    arc = Arc((0.0, 250.0, 100.0), (0.0, 0.0, 1.0), 250.0, (0.0, 0.0, 100.0), math.pi / 2)
    line2 = Line(arc.end, (250.0, 1200.0, 140.0))
    path = Path([line1, arc, line2])
    tracks = [_track((x, y, 100.0 + z / 10.0), (vx, vy, vz), sp=15.0, sv=1.0, sz=5.0, szv=0.5,
                     ident=f"T{i}") for i, (x, y, z, vx, vy, vz) in enumerate(raw)]
    got = predict(path, s0, v, tracks, 0.0, VOL, 60.0)
    for trk, p in zip(tracks, got):
        g_min, t_first = _brute(path, s0, v, trk, 60.0)
        # a value the separation really takes, within the search's tolerance of the minimum
        assert g_min - 0.002 <= p.min_separation
        if g_min < REFINE_BELOW - 0.01:
            assert p.min_separation <= g_min + 0.01
        if t_first is None:
            # the exact search may find a conflict shorter than the oracle's step, never a
            # conflict where the separation stays clearly above the volume
            assert p.time_to_conflict_s is None or g_min < 1.01
        else:
            assert p.time_to_conflict_s is not None
            if g_min < 0.99:  # a clear conflict: its start to the search's time tolerance
                assert abs(p.time_to_conflict_s - t_first) <= 0.03


def test_own_ship_holds_at_the_path_end():
    path = Path([Line((0.0, 0.0, 100.0), (200.0, 0.0, 100.0))])
    trk = _track((600.0, 0.0, 100.0), (-10.0, 0.0, 0.0))
    (p,) = predict(path, 0.0, 20.0, [trk], 0.0, VOL, 60.0)
    # own ship stops at x = 200 after 10 s; the intruder reaches x = 350 at t = 25 s
    assert p.time_to_conflict_s == pytest.approx(25.0, abs=0.02)


def test_bad_arguments_are_input_errors():
    path = Path([Line((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))])
    with pytest.raises(InputError):
        predict(path, 0.0, 0.0, [_track((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))], 0.0)
    with pytest.raises(InputError):
        predict(path, 0.0, 10.0, [_track((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))], 0.0, horizon_s=0.0)
    with pytest.raises(InputError):
        ProtectedVolume(0.0, 10.0)
    with pytest.raises(InputError):
        Track("X", 0.0, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_picture_drops_stale_tracks_ignores_own_echo_and_old_reports():
    pic = TrafficPicture(stale_after_s=5.0, own_idents=frozenset({"OWN"}))
    assert not pic.update(_track((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), ident="OWN", t=0.0))
    assert pic.update(_track((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), ident="A", t=1.0))
    assert not pic.update(_track((9.0, 0.0, 0.0), (1.0, 0.0, 0.0), ident="A", t=0.5))
    assert pic.update(_track((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), ident="B", t=3.0))
    assert [t.ident for t in pic.current(5.5)] == ["A", "B"]
    assert [t.ident for t in pic.current(6.5)] == ["B"]  # A silent for 5.5 s
    assert pic.current(8.5) == ()


def test_uncertainty_grows_with_age():
    t = _track((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), sp=10.0, sv=2.0, t=4.0)
    assert t.sigma_at(4.0) == 10.0
    assert t.sigma_at(9.0) == 20.0
    assert t.position_at(6.0) == (0.0, 0.0, 0.0)


def test_picture_smooths_a_straight_line_and_starts_afresh_after_a_manoeuvre():
    pic = TrafficPicture(smoothing_s=20.0)
    for k in range(10):  # straight east at 20 m/s, velocity reports alternately ±0.4 off
        pic.update(Track("A", float(k), (20.0 * k, 0.0, 100.0), (20.0 + 0.4 * (-1) ** k, 0.0,
                                                                  0.0)))
    (trk,) = pic.current(9.0)
    assert abs(trk.velocity_mps[0] - 20.0) < 0.1  # the ten reports averaged
    assert trk.position_sigma_m < 30.0 / 3.0  # and their errors shrunk
    # a hard turn to the north: nothing of the straight line is kept
    pic.update(Track("A", 10.0, (200.0, 30.0, 100.0), (0.0, 20.0, 0.0)))
    (trk,) = pic.current(10.0)
    assert trk.velocity_mps == (0.0, 20.0, 0.0)
    assert trk.position_m == (200.0, 30.0, 100.0)


def test_the_fit_is_unbiased_and_its_uncertainty_is_honest():
    # many intruders, each reported 40 times at 1 Hz with the campaign's noise: the fitted
    # track's error at the last report, over its own standard deviations, has unit spread
    # (the mean of the reports claimed σ/√n: 1.8 times too small at 40 reports, because the
    # positions carried forward carry the mean velocity's error with them)
    rng = np.random.default_rng(7)
    z_pos, z_vel, z_alt = [], [], []
    for _k in range(300):
        v = rng.normal(0.0, 20.0, 3) * (1.0, 1.0, 0.1)
        pic = TrafficPicture()
        for t in range(40):
            truth = v * t
            pic.update(Track("A", float(t), tuple(truth + rng.normal(0.0, (10.0, 10.0, 5.0))),
                             tuple(v + rng.normal(0.0, (0.5, 0.5, 0.25))),
                             position_sigma_m=10.0, velocity_sigma_mps=0.5,
                             vertical_sigma_m=5.0, climb_sigma_mps=0.25))
        trk = pic.track("A")
        assert trk.reports == 40
        err = np.subtract(trk.position_m, v * 39.0)
        z_pos.extend(err[:2] / trk.position_sigma_m)
        z_alt.append(err[2] / trk.vertical_sigma_m)
        z_vel.extend(np.subtract(trk.velocity_mps, v)[:2] / trk.velocity_sigma_mps)
    for z in (z_pos, z_vel, z_alt):
        assert abs(np.mean(z)) < 0.15
        # the residual scaling only ever widens: at most a few per cent too wide
        assert 0.85 < np.std(z) < 1.1


def test_a_target_without_velocity_gets_one_from_its_positions():
    pic = TrafficPicture()
    for t in range(20):  # flying east at 25 m/s, its velocity reported as unknown
        pic.update(Track("A", float(t), (25.0 * t, 0.0, 100.0), (0.0, 0.0, 0.0),
                         position_sigma_m=5.0, velocity_sigma_mps=40.0))
    trk = pic.track("A")
    assert trk.velocity_mps[0] == pytest.approx(25.0, abs=0.1)  # the unknowns weigh little
    assert trk.velocity_sigma_mps < 1.0


def test_reports_that_scatter_more_than_they_claim_widen_the_track():
    rng = np.random.default_rng(3)
    honest, liar = TrafficPicture(), TrafficPicture()
    for t in range(30):
        for pic, noise in ((honest, 2.0), (liar, 4.0)):  # both claim 2 m, one scatters 4 m
            x, y = rng.normal(0.0, noise, 2)
            vx, vy = rng.normal(0.0, 0.5, 2)
            pic.update(Track("A", float(t), (20.0 * t + x, y, 100.0), (20.0 + vx, vy, 0.0),
                             position_sigma_m=2.0, velocity_sigma_mps=0.5))
    wide, fair = liar.track("A"), honest.track("A")
    assert wide.reports >= 20 and fair.reports == 30  # fitted to most (a reset early on)
    # positions 4× the claimed variance, velocities as claimed: χ²/dof ≈ 2.5, σ × 1.6
    assert wide.position_sigma_m > 1.35 * fair.position_sigma_m


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 1500.0), st.lists(st.tuples(
    st.floats(-6000.0, 6000.0), st.floats(-6000.0, 6000.0), st.floats(-300.0, 300.0),
    st.floats(0.0, 6.3), st.floats(0.0, 60.0), st.floats(-5.0, 5.0)), min_size=1, max_size=8))
def test_far_tracks_are_skipped_without_changing_any_prediction(s0, raw):
    # the reach bound (own ship no farther than its speed from where it is) may only skip a
    # track whose every value the search would have left above REFINE_BELOW
    from companion.planning import conflicts

    path = Path([Line((0.0, 0.0, 100.0), (1000.0, 0.0, 120.0)),
                 Arc((1000.0, 300.0, 120.0), (0.0, 0.0, 1.0), 300.0, (1000.0, 0.0, 120.0),
                     math.pi),
                 Line((1000.0, 600.0, 120.0), (-500.0, 600.0, 100.0))])
    tracks = [_track((x, y, 100.0 + z), (v * math.cos(a), v * math.sin(a), vz), sp=10.0,
                     sv=0.5, sz=5.0, szv=0.2, t=-1.0, ident=f"T{i}")
              for i, (x, y, z, a, v, vz) in enumerate(raw)]
    fast = predict(path, s0, 22.0, tracks, now_s=0.0, volume=VOL)
    bounds = conflicts.reach_bounds(path, s0, 22.0, tracks, 0.0, VOL)
    real = conflicts._reach_bound
    try:
        conflicts._reach_bound = lambda own, trk, *a, **k: np.zeros(len(trk))
        full = predict(path, s0, 22.0, tracks, now_s=0.0, volume=VOL)
    finally:
        conflicts._reach_bound = real
    for f, g, b in zip(fast, full, bounds):
        assert b <= g.min_separation + 1e-9  # a lower bound, on this path as on any
        assert f.conflict == g.conflict
        if g.min_separation < REFINE_BELOW:
            assert f.min_separation == pytest.approx(g.min_separation, abs=1e-12)
