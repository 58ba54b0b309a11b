"""What is planned is what is flown: the smoother plans for the autopilot that stores the
mission. Every new point carries the values ArduPlane keeps (whole centimetres, truncated,
1e-7°, whole metres), the closest approach reported per corner is measured on the
items as the vehicle stores them, and an item Plane refuses stops plan, push and sync before
anything is written."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.autopilot.storage import (
    Dialect,
    Refusal,
    ardupilot_stored_form,
    ardupilot_stored_list,
    ardupilot_upload_form,
    refusal,
    stored_z,
    upload_form,
)
from companion.cli import main
from companion.errors import InfeasibleError, InputError
from companion.mission.convert import Home, mission_from_waypoints
from companion.mission.formats import write_items_json
from companion.mission.model import Cmd, Frame, Mission, MissionItem, MissionSet
from companion.pipeline import SmoothingSettings, smooth

from .strategies import waypoint_sets
from .test_convert import HOME, survey
from .test_mission_cli import plane, served


def _settings(dialect: Dialect) -> SmoothingSettings:
    return SmoothingSettings(40.0, 18.0, 1.6, acceptance_radius_m=7, dialect=dialect)


def _new_points(original: Mission, smoothed: Mission) -> list[MissionItem]:
    old = {(it.x, it.y) for it in original}
    return [it for it in smoothed if it.command == Cmd.NAV_WAYPOINT and (it.x, it.y) not in old]


def test_new_points_carry_what_ardupilot_keeps() -> None:
    original = survey()
    smoothed, _ = smooth(MissionSet(original), _settings(Dialect.ARDUPILOT))
    new = _new_points(original, smoothed.mission)
    assert len(new) > 10
    for it in new:  # uploaded as companion uploads (ardupilot_upload_form)
        stored = ardupilot_stored_form(ardupilot_upload_form(it))
        assert not isinstance(stored, Refusal)
        assert (stored.x, stored.y, stored.z, stored.params) == (it.x, it.y, it.z, it.params)
        assert it.frame == Frame.GLOBAL_RELATIVE_ALT_INT  # as sent; stored without _INT
        assert stored.frame == Frame.GLOBAL_RELATIVE_ALT
    # not vacuous: planned for an exact vehicle, the same points are not all kept as they are
    exact, _ = smooth(MissionSet(original), _settings(Dialect.EXACT))
    assert any(stored_z(it.z) != it.z for it in _new_points(original, exact.mission))


def _segment_distance(w: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = 0.0 if not ab.any() else float(np.clip(np.dot(w - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(w - (a + t * ab)))


def test_reported_closest_approaches_are_measured_on_the_stored_items() -> None:
    original = survey()
    smoothed, result = smooth(MissionSet(original), _settings(Dialect.ARDUPILOT))
    home_item = smoothed.mission[0]
    stored = ardupilot_stored_list(upload_form(smoothed.mission, Dialect.ARDUPILOT), home_item)
    assert not isinstance(stored, Refusal)
    home = Home.of(home_item)
    nav = [it.seq for it in stored if it.command < 95]
    assert result.waypoints
    for w in result.waypoints:
        rep = result.seq_map[w["index"]]
        k = nav.index(rep)
        corner = np.array(home.to_local(original[w["index"]]))
        points = [np.array(home.to_local(stored[s])) for s in nav[k - 1:k + 2]]
        d = min(_segment_distance(corner, a, b) for a, b in zip(points, points[1:]))
        assert abs(w["planned_closest_m"] - d) <= 5e-4, (w, d)
    planned = [tr.closest_m for sr in result.runs for tr in sr.plan.transitions]
    reported = [w["planned_closest_m"] for w in result.waypoints]
    assert max(abs(a - b) for a, b in zip(planned, reported, strict=True)) < 0.1


@settings(max_examples=25)
@given(waypoint_sets(min_size=3, max_size=7), st.floats(50.0, 150.0))
def test_the_converter_never_emits_an_item_plane_refuses(points, base_m: float) -> None:
    home = Home(HOME[0] / 1e7, HOME[1] / 1e7, HOME[2])
    lifted = [(e, n, z + base_m) for e, n, z in points]
    mission = mission_from_waypoints(lifted, home)
    try:
        smoothed, _ = smooth(MissionSet(mission), _settings(Dialect.ARDUPILOT))
    except InfeasibleError:  # an infeasible corner is another test's business
        return
    assert refusal(smoothed.mission, Dialect.ARDUPILOT) is None


def _with_spline(tmp_path: Path) -> Path:
    items = list(survey())
    items[6] = replace(items[6], command=Cmd.NAV_SPLINE_WAYPOINT)
    return write_items_json(MissionSet(Mission.of(items)), tmp_path / "spline.json")


def test_plan_refuses_a_mission_with_an_item_plane_refuses(tmp_path: Path, capsys) -> None:
    path = _with_spline(tmp_path)
    assert main(["plan", str(path), "-o", str(tmp_path / "out.json")]) == 2
    err = capsys.readouterr().err
    assert "item 6" in err and "NAV_SPLINE_WAYPOINT" in err and "UNSUPPORTED" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out.json").exists()


def test_push_refuses_before_anything_is_written(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    seen: list[str] = []
    receive = v.receive

    def recording(msg, sender, now):
        seen.append(type(msg).__name__)
        return receive(msg, sender, now)

    v.receive = recording  # type: ignore[method-assign]
    items = list(survey())
    items[9] = MissionItem(9, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.CONDITION_CHANGE_ALT,
                           param1=2.0, x=HOME[0], y=HOME[1], z=120.0)
    path = write_items_json(MissionSet(Mission.of(items)), tmp_path / "change_alt.json")
    before = v.stored()
    with served(v) as port:
        code = main(["push", str(path), "--connect", f"udpout:127.0.0.1:{port}",
                     "--state-dir", str(tmp_path / "state")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "item 9" in err and "CONDITION_CHANGE_ALT" in err and "nothing was written" in err
    assert v.stored() == before and v.upload is None
    assert "Count" not in seen and "WritePartialList" not in seen and "ClearAll" not in seen
    assert not (tmp_path / "state").exists() or not any((tmp_path / "state").rglob("*.json"))


def test_a_jump_outside_the_mission_is_refused_before_planning() -> None:
    items = list(survey())
    items[11] = replace(items[11], param1=float(len(items)))
    with pytest.raises(InputError, match="DO_JUMP.*ERROR"):
        smooth(MissionSet(Mission.of(items)), _settings(Dialect.ARDUPILOT))
