"""The flyable γ (issue 14 item 1): a straight between the two arcs, as long as the roll
controller needs to reverse the bank, with the paper's closest approach dγ kept; without roll
dynamics (the paper's vehicle) exactly algorithm.md's γ."""

from __future__ import annotations

import math

import pytest

from companion.geometry.pieces import Line, max_joint_error
from companion.geometry.vec import dist, dot
from companion.planning.combined import plan
from companion.planning.transitions import Corner, Kind, gamma1, gamma2
from companion.planning.vehicle import Vehicle

#: the Tracking mission's γ corner (Table 4 ×2, +100 m): 188° then 48° in the paper's γ1
W = ((400.0, 400.0, 200.0), (1000.0, -1000.0, 250.0), (1600.0, 1000.0, 250.0))
ETA = 1.0 / math.cos(math.radians(55.0))


def _vehicle(t_c: float = 0.25, p_max: float = 90.0) -> Vehicle:
    return Vehicle(22.0, ETA, roll_time_const_s=t_c, roll_rate_max_deg_s=p_max)


def _reversal_by_integration(v: Vehicle, dt: float = 1e-5) -> float:
    """The roll law stepped: rate = error/T inside ±p, from +φ until within 10 % of −φ."""
    phi = v.bank_rad
    p = math.radians(v.roll_rate_max_deg_s) if v.roll_rate_max_deg_s > 0 else math.inf
    roll, t = phi, 0.0
    while abs(roll + phi) > 0.2 * phi:
        roll += max(-p, min(p, (-phi - roll) / v.roll_time_const_s)) * dt
        t += dt
    return t


@pytest.mark.parametrize("t_c,p_max", [(0.25, 90.0), (0.5, 0.0), (0.5, 60.0), (1.0, 400.0)])
def test_roll_reversal_time_matches_the_roll_law_stepped(t_c: float, p_max: float) -> None:
    v = _vehicle(t_c, p_max)
    assert v.roll_reversal_s == pytest.approx(_reversal_by_integration(v), abs=1e-3)
    assert v.neck_m == pytest.approx(22.0 * v.roll_reversal_s)


def test_the_papers_vehicle_has_no_neck() -> None:
    assert Vehicle(22.0, ETA).neck_m == 0.0


@pytest.mark.parametrize("make", [gamma1, gamma2])
@pytest.mark.parametrize("d_gamma_m", [20.0, 40.0])
def test_neck_keeps_the_closest_approach_and_is_tangent(make, d_gamma_m: float) -> None:
    v = _vehicle()
    corner = Corner.make(*W, v)
    tr = make(corner, d_gamma_m)
    assert tr is not None and [type(p).__name__ for p in tr.pieces] == ["Arc", "Line", "Arc"]
    neck = tr.pieces[1]
    assert isinstance(neck, Line) and neck.length == pytest.approx(v.neck_m)
    gap, kink = max_joint_error(tr.pieces)
    assert gap < 1e-9 and kink < 1e-9
    assert min(p.closest(corner.w2).distance for p in tr.pieces) == pytest.approx(d_gamma_m,
                                                                                  abs=1e-6)
    # on the legs, tangent to them, where the leads say
    assert dist(tr.pieces[0].start, tr.x0) < 1e-9 and dist(tr.pieces[-1].end, tr.xf) < 1e-9
    assert dot(tr.pieces[0].start_tangent, corner.q1) == pytest.approx(1.0)
    assert dot(tr.pieces[-1].end_tangent, corner.q2) == pytest.approx(1.0)
    # the arcs turn opposite ways: the neck is where the curvature changes sign
    a, b = tr.pieces[0], tr.pieces[2]
    assert dot(a.normal, b.normal) == pytest.approx(-1.0)


@pytest.mark.parametrize("make", [gamma1, gamma2])
def test_without_roll_dynamics_the_papers_gamma_is_unchanged(make) -> None:
    paper = make(Corner.make(*W, Vehicle(22.0, ETA)), 40.0)
    assert paper is not None and len(paper.pieces) == 2
    legs = Corner.make(*W, Vehicle(22.0, ETA)).gamma_legs(40.0)
    assert legs is not None
    d1, d2 = legs
    assert (paper.lead_in_m, paper.lead_out_m) == ((d1, d2) if make is gamma1 else (d2, d1))


def test_a_neck_that_does_not_fit_the_legs_falls_back_to_the_papers_gamma() -> None:
    v = _vehicle(t_c=3.0, p_max=5.0)  # a very slow roll: a neck of hundreds of metres
    corner = Corner.make(W[0], W[1], (1063.0, -810.0, 250.0), v)
    paper = gamma1(Corner.make(W[0], W[1], (1063.0, -810.0, 250.0), Vehicle(22.0, ETA)), 20.0)
    tr = gamma1(corner, 20.0)
    assert v.neck_m > 300.0
    assert paper is not None and paper.fits() and tr is not None and len(tr.pieces) == 2
    assert (tr.lead_in_m, tr.lead_out_m) == (paper.lead_in_m, paper.lead_out_m)
    assert all(dist(a.start, b.start) < 1e-9 for a, b in zip(tr.pieces, paper.pieces))


def test_a_planned_mission_flies_necked_gammas_where_the_paper_has_gammas() -> None:
    pts = [(0.0, 0.0, 100.0), *W, (600.0, 940.0, 300.0), (800.0, 860.0, 315.0)]
    with_neck = plan(pts, _vehicle(), 40.0)
    paper = plan(pts, Vehicle(22.0, ETA), 40.0)
    assert with_neck.kinds == paper.kinds
    for a, b in zip(with_neck.transitions, paper.transitions):
        assert a.closest_m == pytest.approx(b.closest_m)
        if a.kind in (Kind.GAMMA1, Kind.GAMMA2):
            assert len(a.pieces) == 3


def test_plan_transition_shape_flyable_keeps_every_closest_approach(capsys) -> None:
    """``plan --transition-shape flyable``: every transition passes its waypoint at the
    distance its kind promises (measured on its own pieces), equal to the paper's where the
    kinds agree (a flyable γ's longer lead-out can leave the next corner too short a leg for
    its γ: then the paper's rules give that corner a loop, through the waypoint)."""
    import json

    from companion.cli import main
    from companion.geometry.pieces import piece_from_dict

    docs = {}
    for shape in ("paper", "flyable"):
        assert main(["plan", "missions/paper-table4-d40.yaml", "--json",
                     "--transition-shape", shape]) == 0
        docs[shape] = json.loads(capsys.readouterr().out)
    paper, flyable = docs["paper"], docs["flyable"]
    necks = 0
    for a, b in zip(paper["transitions"], flyable["transitions"]):
        pieces = [piece_from_dict(p) for p in b["pieces"]]
        w2 = tuple(b["w2"])
        assert min(p.closest(w2).distance for p in pieces) == pytest.approx(b["closest_m"],
                                                                           abs=1e-6)
        if a["kind"] == b["kind"]:
            assert a["closest_m"] == pytest.approx(b["closest_m"], abs=1e-6)
        if b["kind"] == "loop":
            assert b["closest_m"] == pytest.approx(0.0, abs=1e-6)
        necks += [p["type"] for p in b["pieces"]] == ["arc", "line", "arc"]
    assert necks >= 2


def test_a_loop_radius_sizes_the_reversal_loop_and_nothing_else() -> None:
    """A flyable plan at a low load factor (its arcs at the guidance's look-ahead) loops at
    the vehicle's ``loop_radius_m`` rather than Eq. 2's rv at that load factor (276 m for the
    SITL plane at 82 m arcs); level turns keep Eq. 1."""
    slow = Vehicle(22.9, math.sqrt(1.0 + (22.9**2 / (9.80665 * 82.0)) ** 2))
    assert slow.rv_m > 250.0 and slow.loop_rv_m == slow.rv_m
    looped = Vehicle(slow.airspeed_mps, slow.max_load_factor, loop_radius_m=82.0)
    back = [(0.0, 0.0, 100.0), (0.0, 600.0, 100.0), (0.0, 0.0, 100.0)]  # an exact reversal
    for v, r in ((slow, slow.rv_m), (looped, 82.0)):
        p = plan(back, v, 40.0)
        assert p.kinds == (Kind.LOOP,)
        assert all(pc.radius == pytest.approx(r) for pc in p.transitions[0].pieces)
    level = [(0.0, 0.0, 100.0), (0.0, 600.0, 100.0), (600.0, 600.0, 100.0)]
    assert plan(level, looped, 80.0).transitions[0].radius_m == pytest.approx(slow.rh_m)


@pytest.mark.parametrize("period_s", [15.0, 7.0])
def test_syncs_loops_turn_at_1_5_times_the_arcs_radius_or_rv_at_the_bank_limit(period_s: float
                                                                               ) -> None:
    """``sync``'s flyable plan of the Tracking mission: its lead-in loop turns at 1.5 × the
    arcs' radius where that is larger than Eq. 2's rv at the bank limit (the defaults: arcs
    at the 82 m look-ahead, loop 123 m; at the arcs' own radius the real plane swung 10–14 m
    off it, README), else at that rv (NAVL1_PERIOD 7: arcs 38 m, loop 72 m); its other arcs
    stay at the planning radius or above."""
    from companion.autopilot.guidance_plan import GuidanceSettings
    from companion.autopilot.parameters import GUIDANCE_PARAMETERS, SITL_PLANE, resolve
    from companion.autopilot.storage import Dialect
    from companion.mission.demo_mission import demo_mission
    from companion.mission.model import MissionSet
    from companion.service.mission_sync import SyncOptions, plan_upload

    read = {n: SITL_PLANE[n] for n in GUIDANCE_PARAMETERS["ardupilot"]} | {
        "NAVL1_PERIOD": period_s}
    resolved = resolve("ardupilot", read)
    up = plan_upload(MissionSet(demo_mission()), GuidanceSettings.from_ardupilot(resolved.values),
                     read, resolved, SyncOptions(sensor_range_m=40.0, encoding="points",
                                                 forecast=False), Dialect.ARDUPILOT, True)
    radius = up.document["guidance"]["planning_radius_m"]
    assert up.document["waypoints"][0]["kind"] == "loop"
    arcs = [p["radius"] for p in up.document["path"] if p["type"] == "arc"]
    loop = arcs[:3]  # the lead-in's reversal: right, left through 300°, right
    expected = {15.0: 1.5 * radius, 7.0: 71.7}[period_s]
    assert radius == pytest.approx({15.0: 81.9, 7.0: 38.0}[period_s], abs=0.5)
    assert loop == pytest.approx([expected] * 3, abs=0.5)
    assert min(arcs[3:]) >= radius - 1e-6
