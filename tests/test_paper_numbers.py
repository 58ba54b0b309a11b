"""The paper's Tables 3 and 4 through the public CLI (algorithm.md: the numbers correct code
gives), and the vehicle model's radii."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from companion.cli import main
from companion.geometry.pieces import piece_from_dict
from companion.geometry.vec import dist
from companion.planning.vehicle import Vehicle

TOL = 0.0005  # ±0.05 %
G_STANDARD = 9.80665  #: m/s², what companion plans with (the paper's Table 2 radii use 9.81)


# --- the lengths in closed form (algorithm.md; nothing here calls the planner) ----------------
def _sub(a, b):
    return [x - y for x, y in zip(a, b)]


def _unit(a):
    n = math.sqrt(sum(x * x for x in a))
    return [x / n for x in a]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def corner_radius_and_beta(w1, w2, w3, va: float, eta: float) -> tuple[float, float]:
    """Eq. 5 on the corner's own plane, and β, the angle between the legs at w2."""
    q1, q2 = _unit(_sub(w2, w1)), _unit(_sub(w3, w2))
    u = _unit(_cross(q1, q2))
    s = math.sin(math.acos(min(1.0, abs(u[2]))))
    r = va * va / (G_STANDARD * (math.sqrt(eta * eta - 1.0 + s * s) - s))
    beta = math.acos(-sum(a * b for a, b in zip(q1, q2)))
    return r, beta


def simple_m(r: float, beta: float) -> tuple[float, float, float]:
    """Sec. 3.1: (arc length, leg used before w2, leg used after): the arc r(π−β) from
    t = r/tan(β/2) before w2 to t after it."""
    t = r / math.tan(beta / 2.0)
    return r * (math.pi - beta), t, t


def gamma1_m(r: float, beta: float, d_gamma: float) -> tuple[float, float, float]:
    """Sec. 3.2: (arc length, d1, d2): arcs through π−β+θγ and θγ from d1 before w2 to d2
    after it."""
    big_d = d_gamma + r
    beta1 = math.asin(r / big_d)
    d1 = math.sqrt(d_gamma * d_gamma + 2.0 * r * d_gamma)
    theta = math.acos((big_d * math.sin(beta - beta1) + r) / (2.0 * r))
    d2 = big_d * math.cos(beta - beta1) + 2.0 * r * math.sin(theta)
    return r * (math.pi - beta + 2.0 * theta), d1, d2


def closed_form_length_m(problem: str, kinds: list[str]) -> float:
    """The legs' length plus, at each corner, the arcs less the legs they replace, for the kind
    flown there. dγ is the file's sensor range, or dmax(L) = √(L² + r²) − r where d1 would not
    fit on the leg of length L left to it (steps 7(b), 7(c)); a corner's first leg starts where
    the previous transition joined it."""
    doc = yaml.safe_load(Path(problem).read_text(encoding="utf-8"))
    w = [[float(c) for c in p] for p in doc["waypoints"]]
    va, eta = doc["vehicle"]["airspeed"], doc["vehicle"]["max_load_factor"]
    total = sum(math.dist(a, b) for a, b in zip(w, w[1:]))
    used_after = 0.0  # of the leg into this corner, by the previous transition
    for (w1, w2, w3), kind in zip(zip(w, w[1:], w[2:]), kinds, strict=True):
        r, beta = corner_radius_and_beta(w1, w2, w3, va, eta)
        d12, d23 = math.dist(w1, w2) - used_after, math.dist(w2, w3)
        if kind == "simple":
            arcs, before, after = simple_m(r, beta)
        else:
            d1_leg = d12 if kind == "gamma1" else d23
            d_gamma = doc["sensor_range"]
            if math.sqrt(d_gamma * d_gamma + 2.0 * r * d_gamma) > d1_leg:
                d_gamma = math.sqrt(d1_leg * d1_leg + r * r) - r
            arcs, d1, d2 = gamma1_m(r, beta, d_gamma)
            before, after = (d1, d2) if kind == "gamma1" else (d2, d1)  # γ2 flies γ1 backwards
        total += arcs - before - after
        used_after = after
    return total


def run_json(capsys, *argv: str) -> dict:
    assert main(["plan", *argv, "--json"]) == 0
    out = capsys.readouterr().out
    return json.loads(out)


@pytest.mark.parametrize(
    ("transition", "length"),
    [("simple", 2799.87), ("gamma1", 3024.78), ("gamma2", 3024.78), ("loop", 4421.47)],
)
def test_table3(capsys, transition, length):
    doc = run_json(capsys, "missions/paper-table3.yaml", "--transition", transition)
    assert doc["length_m"] == pytest.approx(length, rel=TOL)
    assert doc["kinds"] == [transition] * 3
    if transition != "loop":
        closed = closed_form_length_m("missions/paper-table3.yaml", [transition] * 3)
        assert doc["length_m"] == pytest.approx(closed, rel=1e-7)
    assert doc["flight_time_s"] == pytest.approx(doc["length_m"] / 18.0)


@pytest.mark.parametrize(
    ("mission", "length", "kinds"),
    [
        ("missions/paper-table4.yaml", 2538.20, ["simple", "gamma1", "simple", "gamma2"]),
        ("missions/paper-table4-d40.yaml", 2708.26, ["gamma1", "gamma1", "gamma1", "gamma2"]),
    ],
)
def test_table4(capsys, mission, length, kinds):
    doc = run_json(capsys, mission)
    assert doc["length_m"] == pytest.approx(length, rel=TOL)
    assert doc["kinds"] == kinds
    assert doc["length_m"] == pytest.approx(closed_form_length_m(mission, kinds), rel=1e-7)


def test_sensor_range_option_overrides_the_file(capsys):
    doc = run_json(capsys, "missions/paper-table4.yaml", "--sensor-range", "40")
    assert doc["kinds"] == ["gamma1", "gamma1", "gamma1", "gamma2"]


def test_table2_radii(capsys):
    paper = Vehicle(18.0, 1.2002, g=9.81)  # Table 2's g
    assert paper.rh_m == pytest.approx(49.764, abs=0.001)
    assert paper.rv_m == pytest.approx(164.973, abs=0.001)
    doc = run_json(capsys, "missions/paper-table4.yaml")  # standard gravity
    assert doc["rh_m"] == pytest.approx(49.781, abs=0.001)
    assert doc["rv_m"] == pytest.approx(165.029, abs=0.001)


def test_json_document_matches_the_contract(capsys):
    doc = run_json(capsys, "missions/paper-table4.yaml")
    assert set(doc) >= {"length_m", "flight_time_s", "kinds", "transitions", "path"}
    first = doc["transitions"][0]
    assert first["waypoint"] == 1 and first["kind"] == "simple"
    assert first["w1"] == [0, 0, 0] and first["w2"] == [200, 200, 100]
    assert first["d_gamma_m"] is None and first["planar"] is True
    assert doc["transitions"][1]["d_gamma_m"] == pytest.approx(80.0)
    # every corner's first leg starts where the previous transition joined
    for prev, tr in zip(doc["transitions"], doc["transitions"][1:]):
        joined = piece_from_dict(prev["pieces"][-1]).end
        assert dist(joined, tuple(tr["w1"])) < 1e-5
    path = doc["path"]
    assert path[0]["start"] == [0, 0, 0]
    # the last γ2 (dγ = dmax(d23), step 7(c)) joins the last leg exactly at w6
    assert dist(piece_from_dict(path[-1]).end, (400, 430, 215)) < 1e-6
    for piece in path:
        assert piece["type"] in ("line", "arc")
        if piece["type"] == "arc":
            assert piece["angle"] >= 0 and piece["radius"] > 0
