"""The paper's Tables 3 and 4 through the public CLI (algorithm.md: the numbers correct code
gives), and the vehicle model's radii."""

from __future__ import annotations

import json

import pytest

from companion.cli import main
from companion.geometry.pieces import piece_from_dict
from companion.geometry.vec import dist
from companion.planning.vehicle import Vehicle

TOL = 0.0005  # ±0.05 %


def run_json(capsys, *argv: str) -> dict:
    assert main(["plan", *argv, "--json"]) == 0
    out = capsys.readouterr().out
    return json.loads(out)


@pytest.mark.parametrize(
    ("transition", "length"),
    [("simple", 2799.98), ("gamma1", 3024.72), ("gamma2", 3024.72), ("loop", 4421.02)],
)
def test_table3(capsys, transition, length):
    doc = run_json(capsys, "missions/paper-table3.yaml", "--transition", transition)
    assert doc["length_m"] == pytest.approx(length, rel=TOL)
    assert doc["kinds"] == [transition] * 3
    assert doc["flight_time_s"] == pytest.approx(doc["length_m"] / 18.0)


@pytest.mark.parametrize(
    ("mission", "length", "kinds"),
    [
        ("missions/paper-table4.yaml", 2538.1, ["simple", "gamma1", "simple", "gamma2"]),
        ("missions/paper-table4-d40.yaml", 2708.1, ["gamma1", "gamma1", "gamma1", "gamma2"]),
    ],
)
def test_table4(capsys, mission, length, kinds):
    doc = run_json(capsys, mission)
    assert doc["length_m"] == pytest.approx(length, rel=TOL)
    assert doc["kinds"] == kinds


def test_sensor_range_option_overrides_the_file(capsys):
    doc = run_json(capsys, "missions/paper-table4.yaml", "--sensor-range", "40")
    assert doc["kinds"] == ["gamma1", "gamma1", "gamma1", "gamma2"]


def test_table2_radii(capsys):
    v = Vehicle(18.0, 1.2002)
    assert v.rh_m == pytest.approx(49.764, abs=0.01)
    assert v.rv_m == pytest.approx(164.973, abs=0.01)
    doc = run_json(capsys, "missions/paper-table4.yaml")
    assert doc["rh_m"] == pytest.approx(49.764, abs=0.01)
    assert doc["rv_m"] == pytest.approx(164.973, abs=0.01)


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
