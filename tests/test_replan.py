"""Replanning for moving obstacles: conflict-free by an independent oracle, waypoints still seen,
one replan per encounter, the original back once clear, a fallback when nothing ahead helps."""

import math

import numpy as np
import pytest

from companion.planning.combined import plan
from companion.planning.conflicts import PAD_SIGMAS, ProtectedVolume
from companion.planning.replan import (
    SETTLED_REPORTS,
    CornerChange,
    Fallback,
    LegOffset,
    Replanner,
    Resolution,
    resolve,
)
from companion.planning.traffic import Track
from companion.planning.vehicle import Vehicle

WAYPOINTS = [(0, 0, 100), (400, 400, 200), (1000, -1000, 250), (1600, 1000, 250),
             (600, 940, 300), (800, 860, 315)]
V = 22.0
SENSOR_M = 40.0
VOL = ProtectedVolume(150.0, 50.0)
BASE = plan(WAYPOINTS, Vehicle(V, 1.0 / math.cos(math.radians(45.0))), SENSOR_M)


def _crossing(pl, s0_m, t_meet_s, speed_mps=30.0, ident="C0FFEE", now_s=0.0,
              reports=SETTLED_REPORTS):
    """An intruder from the east that reaches own ship's planned position at ``t_meet_s``
    (a track fitted to ``reports`` reports: settled by default)."""
    p = pl.path.point_at(s0_m + V * t_meet_s)
    start = (p[0] + speed_mps * t_meet_s, p[1], p[2])
    return Track(ident, now_s, start, (-speed_mps, 0.0, 0.0), position_sigma_m=10.0,
                 velocity_sigma_mps=0.5, vertical_sigma_m=5.0, reports=reports)


def _oracle_min_separation(pl, s0_m, track, horizon_s, step_s=0.01):
    """Normalised separation by brute force: own ship sampled on the path, no shared code."""
    best = math.inf
    for t in np.arange(0.0, horizon_s + step_s / 2, step_s):
        p = pl.path.point_at(s0_m + V * t)
        q = track.position_at(t)
        h = math.hypot(p[0] - q[0], p[1] - q[1]) - PAD_SIGMAS * track.sigma_at(t)
        z = abs(p[2] - q[2]) - PAD_SIGMAS * track.vertical_sigma_at(t)
        g = max(h / VOL.horizontal_m, z / VOL.vertical_m)
        best = min(best, g)
    return best


def _sees_every_waypoint(pl, slack_m=0.5):
    pts = pl.path.sample(0.5)
    return all(min(math.dist(w, p) for p in pts) <= SENSOR_M + slack_m for w in WAYPOINTS[1:-1])


def test_a_crossing_intruder_is_resolved_ahead_and_every_waypoint_stays_seen():
    s0 = 300.0
    trk = _crossing(BASE, s0, 40.0)
    assert _oracle_min_separation(BASE, s0, trk, 60.0) < 1.0  # the baseline conflicts
    r = resolve(BASE, s0, V, [trk], 0.0, volume=VOL)
    assert isinstance(r, Resolution)
    assert _oracle_min_separation(r.plan, s0, trk, 60.0) >= 1.0 - 1e-3
    # the change is ahead of own ship; everything before it is flown as before
    k = r.change.waypoint - 1
    start = r.plan.path.piece_start_s(r.plan.first_pieces[k])
    assert start > s0
    assert r.plan.transitions[:k] == BASE.transitions[:k]
    if isinstance(r.change, CornerChange):
        assert r.change.new.kind is not r.change.old.kind or (
            r.change.new.d_gamma_m != r.change.old.d_gamma_m)
    else:  # a leg offset past the corner, where the intruder crosses: cheaper here
        assert isinstance(r.change, LegOffset) and not r.change.unseen
    assert _sees_every_waypoint(r.plan)
    assert r.added_time_s == pytest.approx((r.plan.path.length - BASE.path.length) / V)


def test_traffic_well_clear_changes_nothing():
    s0 = 300.0
    far = Track("FAR", 0.0, (5000.0, 5000.0, 200.0), (10.0, 0.0, 0.0))
    assert _oracle_min_separation(BASE, s0, far, 60.0) > 1.0
    assert resolve(BASE, s0, V, [far], 0.0, volume=VOL) is None


def test_a_conflict_with_no_corner_ahead_falls_back():
    # own ship on the last leg: no transition is left to change
    s0 = BASE.path.length - 400.0
    trk = _crossing(BASE, s0, 10.0)
    out = resolve(BASE, s0, V, [trk], 0.0, volume=VOL)
    assert isinstance(out, Fallback)
    assert out.conflicts and out.conflicts[0].ident == "C0FFEE"


def test_one_replan_per_encounter_and_the_original_back_once_clear():
    s0 = 300.0
    trk0 = _crossing(BASE, s0, 40.0)
    rp = Replanner(BASE, volume=VOL)
    decisions = []
    s = s0
    for k in range(0, 80):  # 1 Hz updates of the same intruder, own ship advancing
        t = float(k)
        trk = Track(trk0.ident, t, trk0.position_at(t), trk0.velocity_mps,
                    position_sigma_m=10.0, velocity_sigma_mps=0.5, vertical_sigma_m=5.0,
                    reports=SETTLED_REPORTS)  # a settled track, as the picture fits it
        d = rp.step(t, s, V, [trk])
        if d is not None:
            decisions.append(d)
        s += V
    kinds = [d.kind for d in decisions]
    assert kinds.count("replan") == 1
    assert "fallback" not in kinds
    # the intruder passes (it is far west after 80 s) : the plan ends as the original, or the
    # replanned corner was already flown and stays
    assert rp.encounter == frozenset()
    assert "C0FFEE" in decisions[0].describe()


def test_a_stale_track_or_own_echo_never_replans():
    from companion.planning.traffic import TrafficPicture

    s0 = 300.0
    pic = TrafficPicture(stale_after_s=5.0, own_idents=frozenset({"OWN"}))
    threat = _crossing(BASE, s0, 40.0)
    pic.update(Track("OWN", 0.0, BASE.path.point_at(s0), (V, 0.0, 0.0)))
    pic.update(threat)
    rp = Replanner(BASE, volume=VOL)
    # 10 s later the threat has been silent for 10 s: it is gone from the picture
    assert rp.step(10.0, s0 + 10 * V, V, pic.current(10.0)) is None
    assert rp.decisions == []


def test_the_original_comes_back_when_the_intruder_goes_away_before_the_changed_corner():
    s0 = 300.0
    trk = _crossing(BASE, s0, 40.0)
    rp = Replanner(BASE, volume=VOL, sure_within_s=45.0)  # acts on this first report
    first = rp.step(0.0, s0, V, [trk])
    assert first is not None and first.kind == "replan"
    assert rp.flying is not BASE
    assert rp.step(1.0, s0 + V, V, [trk]) is None  # same encounter: no second replan
    back = rp.step(2.0, s0 + 2 * V, V, [])  # the track is gone
    assert back is not None and back.kind == "revert"
    assert rp.flying is BASE
    assert [d.kind for d in rp.decisions] == ["replan", "revert"]


def test_a_young_track_is_not_acted_on_early_a_settled_one_is():
    # the same deep conflict 40 s ahead, inside the early rule's window: a track of a few
    # reports waits (its prediction that far ahead is still moving), a settled one does not
    s0 = 300.0
    young = Replanner(BASE, volume=VOL, sure_within_s=45.0, deep_within_s=45.0)
    assert young.step(0.0, s0, V, [_crossing(BASE, s0, 40.0, reports=3)]) is None
    settled = Replanner(BASE, volume=VOL, sure_within_s=45.0, deep_within_s=45.0)
    d = settled.step(0.0, s0, V, [_crossing(BASE, s0, 40.0, reports=SETTLED_REPORTS)])
    assert d is not None and d.kind == "replan"
    # inside the last window the young track is acted on all the same (resolved, or the
    # fallback when nothing is left this late)
    late = young.step(28.0, s0 + 28 * V, V, [_crossing(BASE, s0 + 28 * V, 12.0, now_s=28.0,
                                                       reports=3)])
    assert late is not None and late.kind in ("replan", "fallback")


def _head_on(pl, s0_m, t_meet_s, speed_mps=30.0, ident="HEAD0N"):
    """An intruder flying down own ship's leg towards it, meeting it at ``t_meet_s``."""
    p = pl.path.point_at(s0_m + V * t_meet_s)
    tx, ty, _ = pl.path.tangent_at(s0_m + V * t_meet_s)
    start = (p[0] + tx * speed_mps * t_meet_s, p[1] + ty * speed_mps * t_meet_s, p[2])
    return Track(ident, 0.0, start, (-tx * speed_mps, -ty * speed_mps, 0.0),
                 position_sigma_m=10.0, velocity_sigma_mps=0.5, vertical_sigma_m=5.0)


def test_a_head_on_intruder_on_a_long_leg_is_resolved_by_a_leg_offset_with_the_waypoint_kept():
    from companion.planning.replan import LegOffset

    s0 = 2300.0  # on the 1.8 km leg to w3: no corner within the horizon
    trk = _head_on(BASE, s0, 24.0)
    assert _oracle_min_separation(BASE, s0, trk, 60.0) < 1.0
    r = resolve(BASE, s0, V, [trk], 0.0, volume=VOL)
    assert isinstance(r, Resolution)
    assert isinstance(r.change, LegOffset) and not r.change.unseen
    assert _oracle_min_separation(r.plan, s0, trk, 60.0) >= 1.0
    # the mission's own waypoints are all still flown to, in order, and seen
    assert all(w in r.plan.waypoints for w in BASE.waypoints)
    assert _sees_every_waypoint(r.plan)
    # the flown path up to the offset's start is the original's
    for s in (s0, s0 + 40.0):
        assert math.dist(r.plan.path.point_at(s), BASE.path.point_at(s)) < 1e-6


def test_after_a_fallback_the_mission_resumes_once_the_traffic_is_clear():
    s0 = BASE.path.length - 400.0
    trk = _crossing(BASE, s0, 10.0)
    rp = Replanner(BASE, volume=VOL)
    first = rp.step(0.0, s0, V, [trk])
    assert first is not None and first.kind == "fallback"
    assert rp.step(1.0, s0, V, [trk]) is None  # commanded once
    back = rp.step(2.0, s0, V, [])
    assert back is not None and back.kind == "resume" and back.plan is BASE
    assert "resumed" in back.describe()


def test_no_fallback_when_the_loiter_would_be_no_safer_than_flying_on():
    from companion.planning.replan import LOITER_RADIUS_M

    s0 = BASE.path.length - 400.0  # the last leg: nothing ahead to change
    p = BASE.path.point_at(s0)
    tx, ty, _ = BASE.path.tangent_at(s0)
    n = math.hypot(tx, ty)
    # hovering where the loiter circle would be centred: flying on leaves it behind, circling
    # would keep it at the loiter radius
    centre = (p[0] + LOITER_RADIUS_M * ty / n, p[1] - LOITER_RADIUS_M * tx / n, p[2])
    hover = Track("HOVER0", 0.0, centre, (0.0, 0.0, 0.0), position_sigma_m=1.0,
                  velocity_sigma_mps=0.1, vertical_sigma_m=1.0)
    assert isinstance(resolve(BASE, s0, V, [hover], 0.0, volume=VOL), Fallback)
    rp = Replanner(BASE, volume=VOL)
    assert rp.step(0.0, s0, V, [hover]) is None
    assert rp.decisions == [] and rp.flying is BASE
