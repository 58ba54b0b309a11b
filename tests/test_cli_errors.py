"""Bad input through `companion plan`: one line naming the file and the field, exit 2;
infeasible corners exit 3 naming the corner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from companion.cli import main

GOOD = {
    "name": "t",
    "vehicle": {"airspeed": 18.0, "max_load_factor": 1.2002},
    "sensor_range": 40.0,
    "waypoints": [[0, 0, 0], [200, 200, 100], [500, -500, 150], [800, 500, 150]],
}


def write(tmp_path: Path, doc, name="p.yaml") -> str:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc), encoding="utf-8")
    return str(p)


def run(capsys, *argv):
    code = main(["plan", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def edited(**changes):
    doc = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        target = doc
        *path, last = key.split("__")
        for k in path:
            target = target[k]
        if value is KeyError:
            del target[last]
        else:
            target[last] = value
    return doc


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        (edited(waypoints=[[0, 0, 0], [0, 0, 0], [100, 0, 0]]), "waypoints[1]"),
        (edited(waypoints=[[0, 0, 0], [100, 0, 0]]), "waypoints"),
        (edited(waypoints=[[0, 0, 0], [100, float("nan"), 0], [100, 100, 0]]), "waypoints[1]"),
        (edited(waypoints=[[0, 0, 0], [100, 0, 0], [100, 100]]), "waypoints[2]"),
        (edited(waypoints=[[0.0, 0.0, 0.0], [1e8, 0.0, 0.0], [9.0, 9.0, 9.0]]),
         "waypoints[1][0]"),
        (edited(waypoints=[[0.0, 0.0, 0.0], [1.0, True, 0.0], [9.0, 9.0, 9.0]]),
         "waypoints[1][1]"),
        (edited(waypoints=[[0.0, 0.0, 0.0], [1.0, 0.0, "up"], [9.0, 9.0, 9.0]]),
         "waypoints[1][2]"),
        (edited(vehicle__max_load_factor=1.0), "vehicle.max_load_factor"),
        (edited(vehicle__max_load_factor=0.5), "vehicle.max_load_factor"),
        (edited(vehicle__airspeed=float("inf")), "vehicle.airspeed"),
        (edited(vehicle__airspeed=KeyError), "vehicle.airspeed"),
        (edited(sensor_range=-1.0), "sensor_range"),
        (edited(sensor_range=KeyError), "sensor_range"),
        (edited(colour="red"), "colour"),
        (edited(frame="polar"), "frame"),
        (edited(obstacles=[{"x": 0, "y": 0, "radius": -3, "height": 10}]), "obstacles[0].radius"),
    ],
)
def test_bad_problem_is_exit_2_naming_file_and_field(tmp_path, capsys, doc, field):
    path = write(tmp_path, doc)
    code, out, err = run(capsys, path)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert path in lines[0] and field in lines[0]


def test_malformed_yaml_names_the_file_and_line(tmp_path, capsys):
    path = write(tmp_path, "vehicle: {airspeed: 18\nwaypoints: [[0, 0, 0]\n")
    code, _, err = run(capsys, path)
    assert code == 2 and path in err and "line" in err and len(err.strip().splitlines()) == 1


def test_missing_file(tmp_path, capsys):
    code, _, err = run(capsys, str(tmp_path / "nope.yaml"))
    assert code == 2 and "nope.yaml" in err


def test_negative_sensor_range_argument(capsys):
    code, _, err = run(capsys, "missions/paper-table4.yaml", "--sensor-range", "-5")
    assert code == 2 and "--sensor-range" in err


def test_forced_simple_that_does_not_fit_is_exit_3_naming_the_corner(tmp_path, capsys):
    doc = edited(waypoints=[[0, 0, 0], [300, 0, 0], [300, 20, 0], [600, 20, 0]])
    code, out, err = run(capsys, write(tmp_path, doc), "--transition", "simple")
    assert code == 3 and out == ""
    assert "corner 1" in err


def test_global_frame_converts_about_the_origin(tmp_path, capsys):
    doc = edited(frame="global", origin={"lat": -35.3632622, "lon": 149.1652374, "alt": 584.0},
                 waypoints=[[-35.3632622, 149.1652374, 0], [-35.3614605, 149.1674393, 100],
                            [-35.3677665, 149.1707436, 150]])
    code, out, _ = run(capsys, write(tmp_path, doc), "--json")
    assert code == 0
    t = json.loads(out)["transitions"][0]
    assert t["w2"] == pytest.approx([200, 200, 100], abs=0.5)


def test_plot_and_output_files(tmp_path, capsys):
    png, js = tmp_path / "p.png", tmp_path / "p.json"
    code, out, _ = run(capsys, "missions/paper-table4.yaml", "--plot", str(png), "-o", str(js))
    assert code == 0 and "simple" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    from companion.mission.formats import read_file

    items = read_file(js).mission  # the smoothed mission, as the lossless item dump
    assert len(items) > 7 and items[0].frame == 0  # home, then the densified waypoints


def test_output_needs_an_origin_and_a_known_suffix(tmp_path, capsys):
    doc = edited()
    code, _, err = run(capsys, write(tmp_path, doc), "-o", str(tmp_path / "x.plan"))
    assert code == 2 and "origin" in err
    code, _, err = run(capsys, "missions/paper-table4.yaml", "-o", str(tmp_path / "x.kml"))
    assert code == 2 and "-o" in err
