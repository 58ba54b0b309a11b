"""No transition of a mission goes below the ground: exact arc tests, and the mission pipeline
keeping a near-reversal sharp where every transition would dive."""

import json
import math
from pathlib import Path

import pytest

from companion.cli import main
from companion.geometry.pieces import Arc, Line, piece_from_dict
from companion.geometry.pieces import Path as Path_
from companion.mission.formats import read_file
from companion.pipeline import SmoothingSettings, ground_floor, smooth
from companion.planning.fences import GroundFloor

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def test_an_arc_that_dips_below_the_floor_is_caught_at_its_first_contact():
    # a vertical circle of radius 50 about (0, 0, 60), from its top, descending first
    arc = Arc((0.0, 0.0, 60.0), (0.0, 1.0, 0.0), 50.0, (0.0, 0.0, 110.0), 2 * math.pi)
    floor = GroundFloor(20.0)
    c = floor.first_breach(arc)
    assert c is not None
    # z = 60 + 50 cos φ reaches 20 at cos φ = −0.8
    assert c.s_m == pytest.approx(50.0 * math.acos(-0.8), abs=1e-4)
    assert c.point[2] == pytest.approx(20.0, abs=1e-5)
    assert GroundFloor(9.0).first_breach(arc) is None
    assert GroundFloor(9.0).clearance(arc) == pytest.approx(1.0, abs=2e-3)
    assert floor.first_breach(Line((0.0, 0.0, 30.0), (100.0, 0.0, 25.0))) is None


@pytest.mark.parametrize("bank_deg", [20.0, 30.0, 45.0])
def test_the_demo_mission_never_plans_below_home(bank_deg):
    ms = read_file(MISSIONS / "demo.plan")
    assert ground_floor(ms.mission).z_m == 0.0
    eta = 1.0 / math.cos(math.radians(bank_deg))
    _, result = smooth(ms, SmoothingSettings(sensor_range_m=40.0, airspeed_mps=22.0,
                                             max_load_factor=eta))
    lowest = min(p[2] for piece in result.pieces() for p in piece.sample(1.0))
    assert lowest >= 0.0
    assert len(result.waypoints) >= 5  # w1..w5 are smoothed whatever the lead-in gets


def test_the_demo_lead_in_near_reversal_gets_a_level_loop(capsys):
    # the lead-in reverses the takeoff's course within the Earth's curvature of 180° (level
    # legs tilt in a local frame); its corner plane was near-vertical and its loop went 123 m
    # below home. It flies the exact reversal's level loop instead.
    assert main(["plan", str(MISSIONS / "demo.plan"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    path = Path_([piece_from_dict(p) for p in doc["path"]])
    assert min(p[2] for p in path.sample(1.0)) >= 0.0
    lead = next(w for w in doc["waypoints"] if w["index"] == 2)
    assert lead["kind"] == "loop"
    loop = [piece_from_dict(p) for p in doc["path"] if p["type"] == "arc"][:3]
    zs = [a.point_at(k * a.length / 32)[2] for a in loop for k in range(33)]
    assert max(zs) - min(zs) < 1.0  # level, as the legs are
