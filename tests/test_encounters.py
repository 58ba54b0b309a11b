"""Scripted encounters flown with and without the replanner (pure planning model)."""

import math

import pytest

from companion.planning.combined import plan
from companion.planning.encounters import (
    KINDS,
    MIN_WARNING_S,
    TRACKING_WAYPOINTS,
    fly,
    random_encounter,
)
from companion.planning.vehicle import Vehicle

BASE = plan(TRACKING_WAYPOINTS, Vehicle(22.0, 1.0 / math.cos(math.radians(45.0))), 40.0)


@pytest.mark.parametrize("seed", range(12))
def test_the_replanner_never_makes_an_encounter_worse_and_replans_at_most_once(seed):
    enc = random_encounter(BASE, seed, 22.0)
    assert enc.kind == KINDS[seed % len(KINDS)]
    baseline = fly(BASE, enc, replanner=False)
    replanned = fly(BASE, enc, replanner=True)
    assert baseline.replans == 0
    assert replanned.replans <= 1
    if replanned.replans and not replanned.fallbacks:
        # a resolution was flown: it keeps the protected volume clear
        assert not replanned.loss
    if baseline.loss and not replanned.fallbacks:
        assert replanned.replans == 1


def test_losses_of_separation_fall_over_a_small_campaign():
    outcomes = [(fly(BASE, e, False), fly(BASE, e, True))
                for e in (random_encounter(BASE, s, 22.0) for s in range(12, 36))]
    base_losses = sum(b.loss for b, _ in outcomes)
    ours = sum(r.loss for _, r in outcomes)
    assert base_losses >= 5  # the campaign has real conflicts in it
    assert ours <= base_losses // 2


def test_no_intruder_can_enter_the_volume_in_the_warning_time():
    for seed in range(6):
        enc = random_encounter(BASE, seed, 22.0)
        if enc.s0_m <= 0.0:
            continue  # clamped at the path's start: the warning may be shorter
        for i in enc.intruders:
            for k in range(int(MIN_WARNING_S * 10) - 2):
                t = k / 10.0
                p = BASE.path.point_at(enc.s0_m + 22.0 * t)
                q = [i.start_m[c] + i.velocity_mps[c] * t for c in range(3)]
                assert (math.hypot(p[0] - q[0], p[1] - q[1]) >= 150.0
                        or abs(p[2] - q[2]) >= 50.0), (seed, t)


@pytest.mark.parametrize("seed", [3001, 3364, 3737, 3750])
def test_the_last_campaigns_losses_and_second_replans_are_one_clean_replan(seed):
    # campaign 3000–3999 before the fitted tracks: 3001 grazed (0.995, predicted 1.03), 3737
    # lost behind an intruder overtaking below just past a corner (0.974 after a fallback),
    # 3364 and 3750 replanned twice (a young track decided, then moved)
    enc = random_encounter(BASE, seed, 22.0)
    assert fly(BASE, enc, replanner=False).loss
    out = fly(BASE, enc, replanner=True)
    assert not out.loss
    assert out.replans == 1 and out.fallbacks == 0


def test_a_graze_resolved_once_is_not_replanned_again_on_the_next_reports_noise():
    # seed 3589 (a crossing graze, 1.047 without the replanner): a resolution accepted at 1.0
    # with half a σ of padding was flagged by the 2σ graze check a second later, six times
    enc = random_encounter(BASE, 3589, 22.0)
    out = fly(BASE, enc, replanner=True)
    assert out.replans + out.fallbacks == 1
    assert not out.loss


def test_a_young_tracks_wide_uncertainty_is_no_graze():
    # seed 6874 (1.24 of the volume without the replanner): its first report's 2σ padding put
    # it inside the widened volume 11 s ahead; the graze rule waits for a settled track
    out = fly(BASE, random_encounter(BASE, 6874, 22.0), replanner=True)
    assert out.replans == 0 and out.fallbacks == 0


def test_the_loiter_is_weighed_against_flying_on_at_the_same_padding():
    # seed 7373 (three intruders, one grazing at 1.03 without the replanner): the graze at 2σ
    # (0.995) was weighed against the loiter at half a σ (1.0), and the loiter flew into a
    # loss (0.986)
    out = fly(BASE, random_encounter(BASE, 7373, 22.0), replanner=True)
    assert not out.loss
    assert out.replans + out.fallbacks <= 1


def test_the_loiter_is_weighed_over_the_conflicts_acted_on_not_the_whole_horizon():
    # seed 8915 (three intruders at the path's start, 0.41 without the replanner): a deep
    # conflict 44 s away made a loiter into the graze due in 4 s look better; it flew 0.24
    out = fly(BASE, random_encounter(BASE, 8915, 22.0), replanner=True)
    assert not out.loss
    assert out.replans + out.fallbacks <= 1


def test_the_loiter_is_watched_and_left_when_a_track_meets_it():
    # seed 9029 (three intruders, 0.53 without the replanner): nothing resolved them, the
    # loiter was held until the tracks were past and never checked again, and a descending
    # intruder met it (0.59); the loiter's own conflict now leaves it for the mission
    enc = random_encounter(BASE, 9029, 22.0)
    assert fly(BASE, enc, replanner=False).loss
    out = fly(BASE, enc, replanner=True)
    assert out.fallbacks == 1  # it did fall back first
    assert not out.loss
    assert out.replans <= 1
