"""Obstacle-aware selection (Sec. 4.2) on the urban Table 4 field, errors and the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.cli import main
from companion.errors import InfeasibleError, InputError
from companion.geometry.pieces import Line
from companion.mission.obstacle_field import load_obstacle_field
from companion.mission.problem import load_problem
from companion.planning.avoidance import Environment, plan_avoiding
from companion.planning.combined import plan
from companion.planning.fences import PolygonFence
from companion.planning.obstacles import Cylinder
from companion.planning.transitions import Kind

ROOT = Path(__file__).resolve().parent.parent
TABLE4 = ROOT / "missions" / "paper-table4.yaml"
URBAN = ROOT / "missions" / "urban-table4.yaml"
STEP_M = 0.25


@pytest.fixture(scope="module")
def problem():
    return load_problem(TABLE4)


@pytest.fixture(scope="module")
def field():
    return load_obstacle_field(URBAN)


def sampled_hits(pieces, cylinders, margin_m: float) -> set[int]:
    """Independent check: every building some sample of the path is inside (brute force)."""
    pts = np.array([p for piece in pieces for p in piece.sample(STEP_M)])
    hit = set()
    for i, c in enumerate(cylinders):
        inside = (np.hypot(pts[:, 0] - c.x_m, pts[:, 1] - c.y_m) <= c.radius_m + margin_m) & (
            pts[:, 2] <= c.height_m)
        if inside.any():
            hit.add(i)
    return hit


def test_urban_field_is_big_enough(field) -> None:
    assert len(field.cylinders) >= 200


@pytest.mark.parametrize("margin", [0.0, 5.0])
def test_plain_path_collides_and_avoiding_path_does_not(problem, field, margin: float) -> None:
    env = Environment(field.cylinders, margin)
    plain = plan(problem.waypoints, problem.vehicle, problem.sensor_range_m)
    assert sampled_hits(plain.path.pieces, field.cylinders, margin)
    assert env.first_conflict(plain.path.pieces) is not None
    safe = plan_avoiding(problem.waypoints, problem.vehicle, problem.sensor_range_m, env)
    assert not sampled_hits(safe.plan.path.pieces, field.cylinders, margin)
    assert env.first_conflict(safe.plan.path.pieces) is None
    assert safe.plan.kinds != plain.kinds
    assert any(c.rejected for c in safe.corners)
    for report in safe.corners:
        for r in report.rejected:
            assert r.reason in ("collision", "does not fit", "does not exist")
            if r.reason == "collision":
                c = field.cylinders[r.conflict.obstacle]
                p = r.conflict.contact.point
                assert math.hypot(p[0] - c.x_m, p[1] - c.y_m) <= c.radius_m + margin + 1e-6


def test_clearance_of_the_chosen_transition(problem, field) -> None:
    env = Environment(field.cylinders, 5.0)
    safe = plan_avoiding(problem.waypoints, problem.vehicle, problem.sensor_range_m, env)
    for tr, report in zip(safe.plan.transitions, safe.corners):
        c = report.clearance
        assert c is not None and c.distance_m > 0.0
        pts = np.array([p for arc in tr.pieces for p in arc.sample(STEP_M)])
        sampled = env.column(c.obstacle).distance(pts).min()
        # sampling can only overestimate the least distance, by at most half a step
        assert c.distance_m - 1e-3 <= sampled <= c.distance_m + STEP_M / 2 + 1e-9


def test_nu_and_epsilon_set_the_gamma_retries(problem, field) -> None:
    env = Environment(field.cylinders, 0.0)
    safe = plan_avoiding(problem.waypoints, problem.vehicle, problem.sensor_range_m, env)
    corner2 = safe.corners[1]  # plain γ1 at dγ = dsensor, then dsensor − ρ·dsensor/ν
    assert [r.d_gamma_m for r in corner2.rejected] == pytest.approx([80.0, 72.0, 64.0])
    assert corner2.rejected[0].to_dict()["obstacle"] == 0
    corner3 = safe.corners[2]  # after the simple turn: dsensor − ρ·ε1, none beyond ds exists
    assert [(r.kind, r.reason) for r in corner3.rejected][:2] == [
        (Kind.SIMPLE, "collision"), (Kind.GAMMA1, "does not exist")]
    for r in corner3.rejected:
        if r.kind is Kind.GAMMA1:
            assert (r.reason == "does not exist") is (r.d_gamma_m > 43.41)



def test_blocked_leg_is_an_input_error_naming_leg_and_obstacle(problem) -> None:
    a, b = problem.waypoints[2], problem.waypoints[3]
    mid = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    env = Environment([Cylinder(0.0, 900.0, 5.0, 10.0), Cylinder(mid[0], mid[1], 3.0, 400.0)])
    with pytest.raises(InputError) as e:
        plan_avoiding(problem.waypoints, problem.vehicle, problem.sensor_range_m, env)
    assert "leg 2→3" in str(e.value) and "obstacle 1" in str(e.value)
    assert e.value.field == "waypoints[2]"


def _corridor(pts, half_width: float) -> PolygonFence:
    """An inclusion polygon hugging the legs of a three-waypoint mission."""
    (x0, y0, _), (x1, y1, _), (x2, y2, _) = pts
    w = half_width
    return PolygonFence(((x0 - w, y0 - w), (x1 + w, y1 - w), (x2 + w, y2 + w),
                         (x2 - w, y2 + w), (x1 - w, y1 + w), (x0 - w, y0 + w)), inclusion=True)


CORRIDOR = [(0.0, 0.0, 50.0), (400.0, 0.0, 50.0), (400.0, 400.0, 50.0)]


@pytest.mark.parametrize("nu, eps, values", [(4, None, "20.0, 15.0, 10.0, 5.0"),
                                             (3, 1.0, "20.0, 19.0, 18.0")])
def test_corner_with_no_clear_transition_names_corner_kinds_and_d_gamma(problem, nu, eps,
                                                                        values) -> None:
    """A 2 m corridor around the legs: every transition leaves it. The simple turn would pass
    ds = 20.61 m > dsensor from the corner, so Sec. 3.4.1 picks γ1 at dγ = dsensor = 20 m and
    the retries run down from there by ε; the simple turn is never tried."""
    env = Environment(fences=[_corridor(CORRIDOR, 2.0)])
    with pytest.raises(InfeasibleError) as e:
        plan_avoiding(CORRIDOR, problem.vehicle, 20.0, env, nu=nu, epsilon_m=eps)
    msg = str(e.value)
    assert e.value.corner == 1 and "corner 1" in msg
    assert f"gamma1 dγ = {values} m (collision)" in msg
    assert f"gamma2 dγ = {values} m (collision)" in msg
    assert "simple" not in msg and "loop (collision)" in msg and "fence 0" in msg
    assert e.value.exit_code == 3


def test_forced_kind_is_checked_not_replaced(problem, field) -> None:
    env = Environment(field.cylinders)
    with pytest.raises(InfeasibleError) as e:
        plan_avoiding(problem.waypoints, problem.vehicle, problem.sensor_range_m, env,
                      kind=Kind.SIMPLE)
    assert "corner 3" in str(e.value) and "obstacle 1" in str(e.value)


def test_bad_nu_and_epsilon(problem) -> None:
    env = Environment([Cylinder(0.0, 900.0, 5.0, 10.0)])
    for kw in (dict(nu=0), dict(epsilon_m=-1.0), dict(nu=True)):
        with pytest.raises(InputError):
            plan_avoiding(problem.waypoints, problem.vehicle, 80.0, env, **kw)


def run(capsys, *argv):
    code = main(["plan", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_json_names_rejections_and_clearance(capsys, tmp_path) -> None:
    png = tmp_path / "urban.png"
    code, out, err = run(capsys, str(TABLE4), "--obstacles", str(URBAN), "--safety-margin", "5",
                         "--json", "--plot", str(png))
    assert code == 0, err
    doc = json.loads(out)
    assert doc["obstacles"] == {"cylinders": len(load_obstacle_field(URBAN).cylinders),
                                "fences": 0, "safety_margin_m": 5.0}
    t2 = doc["transitions"][1]
    assert t2["rejected"][0] == {**t2["rejected"][0], "kind": "gamma1", "reason": "collision",
                                 "obstacle": 0}
    assert all(t["clearance_m"] > 0 for t in doc["transitions"])
    assert png.stat().st_size > 10_000


def test_cli_text_summary_and_problem_file_obstacles(capsys, tmp_path) -> None:
    doc = yaml.safe_load(TABLE4.read_text())
    doc["obstacles"] = [{"x": 495.26, "y": -419.46, "radius": 15.0, "height": 250.0}]
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(doc))
    code, out, err = run(capsys, str(path))
    assert code == 0, err
    assert "rejected gamma1 dγ 80.00 m: hits obstacle 0" in out
    assert "clear m" in out and "1 buildings" in out


def test_cli_exit_codes_for_blocked_leg_and_bad_field(capsys, tmp_path) -> None:
    blocked = tmp_path / "b.yaml"
    blocked.write_text(yaml.safe_dump({"obstacles": [
        {"x": 100.0, "y": 100.0, "radius": 5.0, "height": 300.0}]}))
    code, _, err = run(capsys, str(TABLE4), "--obstacles", str(blocked))
    assert code == 2 and "leg 0→1" in err and "obstacle 0" in err
    bad = tmp_path / "f.yaml"
    bad.write_text(yaml.safe_dump({"fences": [{"type": "exclusion_circle", "center": [0, 0]}]}))
    code, _, err = run(capsys, str(TABLE4), "--obstacles", str(bad))
    assert code == 2 and str(bad) in err and "fences[0].radius" in err
    code, _, err = run(capsys, str(TABLE4), "--obstacles", str(URBAN), "--safety-margin", "-1")
    assert code == 2 and "--safety-margin" in err


def test_cli_fences_from_an_obstacle_field_file(capsys, tmp_path) -> None:
    fences = tmp_path / "fences.yaml"
    fences.write_text(yaml.safe_dump({"name": "box", "fences": [
        {"type": "inclusion_polygon",
         "points": [[-300, -800], [1200, -800], [1200, 900], [-300, 900]]},
        {"type": "exclusion_circle", "center": [495.26, -419.46], "radius": 15, "floor": 0,
         "ceiling": 300}]}))
    code, out, err = run(capsys, str(TABLE4), "--obstacles", str(fences), "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["obstacles"]["fences"] == 2
    rejected = doc["transitions"][1]["rejected"]
    assert rejected and rejected[0]["fence"] == 1 and rejected[0]["reason"] == "collision"
    code, _, err = run(capsys, str(TABLE4), "--obstacles", str(fences), "--transition", "gamma1")
    assert code == 3 and "corner 1" in err and "gamma1 dγ = 80.0 m (does not exist)" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"fences": [{"type": "keep_out", "points": []}]}))
    code, _, err = run(capsys, str(TABLE4), "--obstacles", str(bad))
    assert code == 2 and "fences[0].type" in err


def test_first_conflict_is_the_earliest_whatever_the_order() -> None:
    line = Line((0.0, 0.0, 10.0), (300.0, 0.0, 10.0))
    far, near = Cylinder(200.0, 0.0, 5.0, 50.0), Cylinder(100.0, 1.0, 5.0, 50.0)
    for cyls, want in (([far, near], 1), ([near, far], 0)):
        c = Environment(cyls).first_conflict([line])
        assert c is not None and c.obstacle == want and c.piece == 0


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 8.0))
def test_random_fields_avoiding_plans_never_collide(problem, seed: int, margin: float) -> None:
    """Either the corner is reported infeasible, or every sample of the plan is clear."""
    rng = np.random.default_rng(seed)
    n = 150
    cyls = [Cylinder(float(x), float(y), float(r), float(h)) for x, y, r, h in zip(
        rng.uniform(-200, 1000, n), rng.uniform(-700, 750, n), rng.uniform(5, 30, n),
        rng.uniform(20, 250, n))]
    legs = [Line(a, b) for a, b in zip(problem.waypoints, problem.waypoints[1:])]
    cyls = [c for c in cyls if all(c.inflated(margin).first_contact(leg) is None for leg in legs)]
    try:
        safe = plan_avoiding(problem.waypoints, problem.vehicle, problem.sensor_range_m,
                             Environment(cyls, margin))
    except InfeasibleError as e:
        assert 1 <= e.corner <= len(problem.waypoints) - 2
        return
    assert not sampled_hits(safe.plan.path.pieces, cyls, margin)
