"""The replanner as the daemon and replay run it: ADS-B targets (geodetic) in, decisions out."""

import math

import pytest

from companion.geometry.geodesy import LocalFrame
from companion.planning.combined import plan
from companion.planning.encounters import TRACKING_WAYPOINTS
from companion.planning.vehicle import Vehicle
from companion.service.replanner import OnboardReplanner, ReplannerConfig, track_of
from companion.service.state import Traffic

HOME = LocalFrame(-35.363262, 149.165237, 584.0)
V = 22.0
BASE = plan(TRACKING_WAYPOINTS, Vehicle(V, 1.0 / math.cos(math.radians(45.0))), 40.0)


def _target(icao, p, v, heard_s, flags=0x1F, tslc_s=0):
    lat, lon, alt = HOME.to_geodetic(p)
    return Traffic(icao, "TGT", lat, lon, alt, math.degrees(math.atan2(v[0], v[1])) % 360.0,
                   math.hypot(v[0], v[1]), v[2], heard_s, flags, tslc_s)


def test_a_target_becomes_a_track_in_the_home_frame():
    t = _target(0xC0FFEE, (1000.0, -500.0, 300.0), (30.0, 0.0, 2.0), 10.0, tslc_s=2)
    trk = track_of(t, HOME)
    assert trk.ident == "C0FFEE"
    assert trk.time_s == 8.0  # heard 2 s after the receiver last had it
    assert math.dist(trk.position_m, (1000.0, -500.0, 300.0)) < 1e-3
    assert trk.velocity_mps == pytest.approx((30.0, 0.0, 2.0), abs=1e-9)  # heading 90°: east
    assert track_of(_target(1, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.0, flags=0x1E), HOME) is None
    still = track_of(_target(1, (0.0, 0.0, 0.0), (9.0, 0.0, 0.0), 0.0, flags=0x03), HOME)
    assert still.velocity_mps == (0.0, 0.0, 0.0) and still.velocity_sigma_mps >= 30.0


def _fly(targets, own_icao=None, seconds=40):
    """Own ship from arc length 2300 m on the plan, each target's straight line reported at
    1 Hz; the decisions."""
    onboard = OnboardReplanner(BASE, HOME, V, ReplannerConfig(own_icao=own_icao))
    out = []
    for k in range(seconds):
        t = float(k)
        lat, lon, alt = HOME.to_geodetic(BASE.path.point_at(2300.0 + V * t))
        for d in [onboard.position(lat, lon, alt, t)] + [
                onboard.traffic(_target(icao, tuple(p[c] + v[c] * t for c in range(3)), v, t))
                for icao, p, v in targets]:
            if d is not None:
                out.append(d)
    return out


def _head_on(meet_s=40.0, speed=30.0):
    p = BASE.path.point_at(2300.0 + V * meet_s)
    tx, ty, _ = BASE.path.tangent_at(2300.0 + V * meet_s)
    return ((p[0] + tx * speed * meet_s, p[1] + ty * speed * meet_s, p[2]),
            (-tx * speed, -ty * speed, 0.0))


def test_a_head_on_intruder_gives_one_replan_and_a_well_clear_one_or_own_echo_none():
    p, v = _head_on()
    far = ((6000.0, 6000.0, 200.0), (20.0, 20.0, 0.0))
    decisions = _fly([(0xC0FFEE, p, v), (0xABCDEF, *far)])
    assert [d.kind for d in decisions] == ["replan"]
    assert "C0FFEE" in decisions[0].describe()
    assert _fly([(0xABCDEF, *far)]) == []
    # reports under own ship's ICAO (its ADS-B out heard back) are not traffic, even on a
    # collision course
    assert _fly([(0xC0FFEE, p, v)], own_icao=0xC0FFEE) == []
