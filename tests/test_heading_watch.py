"""The launch heading as part of what an upload was planned for: ``serve``'s watch of the
heading on the ground (no I/O), the heading recorded with an upload and ``sync`` of its own
upload re-planning once the vehicle was turned, the configuration keys, and the simulated
vehicle turned on the ground by its scenario (``turns:``)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from companion.cli import main
from companion.errors import InputError
from companion.mission.demo_mission import demo_mission
from companion.mission.formats import write_items_json
from companion.mission.model import Cmd, Mission, MissionSet
from companion.mission.protocol import Upload
from companion.service.config import load_config
from companion.service.heading_watch import HeadingWatch
from companion.service.launch_heading import LaunchHeading, heading_change
from companion.service.state import VehicleState
from companion.sim.scenario import Scenario, Turn, parse_scenario

from .test_mission_cli import plane, served
from .test_sim_vehicle import booted
from .test_sync import ANSWERED

#: settled on the ground, disarmed (ArduPlane's EKF flags once aligned)
GROUND = VehicleState(armed=False, heading_deg=135.0, up_m=0.0, ground_speed_mps=0.0,
                      ekf_flags=167, time_boot_ms=0)


def at(t_s: float, heading_deg: float | None, **kw) -> VehicleState:
    return replace(GROUND, time_boot_ms=round(t_s * 1000), heading_deg=heading_deg, **kw)


def feed(watch: HeadingWatch, samples, planned: float | None = 135.0) -> list[tuple]:
    """Each (t, heading, state fields) sample observed; the (t, heading) re-plans asked."""
    out = []
    for t, h, *kw in samples:
        asked = watch.observe(at(t, h, **(kw[0] if kw else {})), planned)
        if asked is not None:
            out.append((t, asked))
    return out


def test_a_turn_held_for_the_hold_time_asks_once() -> None:
    w = HeadingWatch(10.0, hold_s=5.0)
    samples = [(t / 10, 135.0) for t in range(20)] + \
        [(2.0 + t / 10, 225.0 + (t % 3)) for t in range(100)]  # within the 5° band
    asked = feed(w, samples)
    assert [t for t, _ in asked] == [pytest.approx(7.0)]  # 5 s after the turn, once
    assert 225.0 <= asked[0][1] <= 227.0  # the heading it holds now
    assert w.describe(135.0)["watch"].startswith("re-plan asked")


@pytest.mark.parametrize("kw, why", [
    ({"armed": True}, "armed"),
    ({"up_m": 40.0}, "not on the ground"),
    ({"ground_speed_mps": 8.0}, "not on the ground"),  # carried at a run, or rolling
    ({"ekf_flags": 1024}, "EKF attitude not settled"),
])
def test_nothing_is_asked_armed_in_the_air_or_unsettled(kw: dict, why: str) -> None:
    w = HeadingWatch(10.0, hold_s=5.0)
    assert feed(w, [(t / 10, 225.0, kw) for t in range(200)]) == []
    assert why in w.describe(135.0)["watch"]
    # and the hold starts again once it is watched: 5 s more, not at once
    assert feed(w, [(20.0 + t / 10, 225.0) for t in range(60)]) == \
        [(pytest.approx(25.0), 225.0)]


def test_a_swinging_heading_never_holds_and_a_small_one_is_not_a_turn() -> None:
    w = HeadingWatch(10.0, hold_s=5.0)
    swing = [(t / 10, 225.0 if (t // 30) % 2 == 0 else 45.0) for t in range(600)]
    assert feed(w, swing) == []
    assert feed(w, [(60.0 + t / 10, 143.0) for t in range(200)]) == []  # 8°: within 10°
    assert w.describe(135.0)["watch"] == "at the planned heading"
    # across north: 355° is 20° from 15°
    assert feed(HeadingWatch(10.0, hold_s=1.0), [(t / 10, 355.0) for t in range(20)],
                planned=15.0) == [(pytest.approx(1.0), 355.0)]


def test_no_upload_of_ours_or_a_reboot_restarts_the_hold() -> None:
    w = HeadingWatch(10.0, hold_s=5.0)
    assert feed(w, [(t / 10, 225.0) for t in range(100)], planned=None) == []
    assert "not our upload" in w.describe(135.0)["watch"]
    feed(w, [(t / 10, 225.0) for t in range(40)])  # 3.9 s held, then the autopilot reboots
    assert feed(w, [(t / 10, 225.0) for t in range(40)]) == []  # its clock went back
    assert feed(w, [(4.0 + t / 10, 225.0) for t in range(20)]) == \
        [(pytest.approx(5.0), 225.0)]


def test_heading_change_beyond_the_threshold_only_from_the_vehicle() -> None:
    planned = {"deg": 135.0, "source": "vehicle", "why": "x"}
    turned = LaunchHeading(math.radians(225.0), "the vehicle's")
    assert heading_change(planned, turned, 10.0) == "launch heading 135° → 225°"
    assert heading_change(planned, LaunchHeading(math.radians(144.0), "v"), 10.0) is None
    assert heading_change(planned, LaunchHeading(None, "no answer"), 10.0) is None
    assert heading_change(None, turned, 10.0) is None  # the plan does not depend on it
    assert heading_change(planned, turned, None) is None  # off


def test_the_configuration_keys(tmp_path: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("connect: udpin:127.0.0.1:1\nheading_replan_deg: 20\nheading_hold_s: 2\n")
    c = load_config(cfg, {})
    assert (c.heading_replan_deg, c.heading_hold_s) == (20.0, 2.0)
    for off in ("off", "null"):
        cfg.write_text(f"connect: udpin:127.0.0.1:1\nheading_replan_deg: {off}\n")
        assert load_config(cfg, {}).heading_replan_deg is None
    assert load_config(None, {"connect": "x", "heading_replan_deg": "off"}
                       ).heading_replan_deg is None
    assert load_config(None, {"connect": "x"}).heading_replan_deg == 10.0
    for bad in ("0", "181", "north"):
        cfg.write_text(f"connect: udpin:127.0.0.1:1\nheading_replan_deg: {bad}\n")
        with pytest.raises(InputError) as e:
            load_config(cfg, {})
        assert e.value.field == "heading_replan_deg"


def test_the_simulated_vehicle_is_turned_on_the_ground_by_its_scenario() -> None:
    b = booted(home={"lat": -35.3632622, "lon": 149.1652374, "alt": 584.0, "heading": 135},
               turns=[{"at_s": 10, "heading": 200}, {"at_s": 2, "by": 90, "clock": "uploaded"}])
    assert math.degrees(b.v.ground_heading_rad()) == pytest.approx(135.0)
    b.advance(8.0)  # 11 s after boot: the first turn
    assert math.degrees(b.v.ground_heading_rad()) == pytest.approx(200.0)
    assert b.run(Upload(demo_mission())).ok
    b.advance(1.0)
    assert math.degrees(b.v.ground_heading_rad()) == pytest.approx(200.0)
    b.advance(1.5)  # 2 s after the upload was stored: 90° more
    assert math.degrees(b.v.ground_heading_rad()) == pytest.approx(290.0)
    b.inbox.clear()
    assert b.command(512, 33.0) == 0
    assert [m.hdg for m in b.inbox if m.get_type() == "GLOBAL_POSITION_INT"][-1] == 29000
    assert any("turned on the ground to 290.0°" in e for e in b.v.events)


@pytest.mark.parametrize("turn, field", [
    ({"at_s": 1}, "turns[0]"),  # neither heading nor by
    ({"at_s": 1, "heading": 1, "by": 2}, "turns[0]"),
    ({"at_s": 1, "by": 2, "clock": "noon"}, "turns[0].clock"),
    ({"at_s": 1, "by": 2, "upload": 2}, "turns[0].upload"),  # only with clock: uploaded
    ({"by": 2}, "turns[0].at_s"),
])
def test_a_bad_turn_is_named(turn: dict, field: str) -> None:
    with pytest.raises(InputError) as e:
        parse_scenario({"turns": [turn]}, "s.yaml")
    assert e.value.field == field
    assert parse_scenario({"turns": [{"at_s": 3, "by": -90, "clock": "uploaded", "upload": 2}]}
                          ).turns == (Turn(3.0, None, -90.0, "uploaded", 2),)


def without_takeoff(m: Mission) -> Mission:
    items = [it for it in m.items if it.command != Cmd.NAV_TAKEOFF]
    return Mission(tuple(replace(it, seq=k) for k, it in enumerate(items)))


def _sync_turned(tmp_path: Path, capsys, mission: Mission) -> tuple[dict, dict, str]:
    """Push ``mission`` to a vehicle at 135°, sync (the vehicle is turned 90° once that upload
    is stored), sync again; (the record after each sync, the second sync's output)."""
    path = tmp_path / "m.json"
    write_items_json(MissionSet(mission), path)
    state = tmp_path / "state"
    turn = Turn(0.5, None, 90.0, "uploaded", 2)  # just after sync's upload
    with served(plane(boot_busy_s=0.0), params=ANSWERED,
                scenario=Scenario(heading_deg=135.0, turns=(turn,))) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(state)]
        assert main(["push", str(path), *url]) == 0
        assert main(["sync", *url]) == 0
        first = json.loads((state / "synced" / "sys1-uploaded.json").read_text())
        capsys.readouterr()
        assert main(["sync", *url]) == 0
        out = capsys.readouterr().out
        second = json.loads((state / "synced" / "sys1-uploaded.json").read_text())
        assert main(["sync", *url, "--json"]) == 0  # ours, planned for the heading it has
        third = json.loads(capsys.readouterr().out)
        assert third["already_synced"] is True
        assert third["planned_launch_heading"] == second["launch_heading"]
    return first, second, out


def test_sync_records_the_heading_and_re_plans_its_upload_once_turned(tmp_path: Path,
                                                                      capsys) -> None:
    first, second, out = _sync_turned(tmp_path, capsys, demo_mission())
    assert first["launch_heading"]["deg"] == 135.0
    assert first["launch_heading"]["source"] == "vehicle"
    assert "settings changed since the last sync (launch heading 135° → 225°): re-planning " \
           "the original mission" in out
    assert second["launch_heading"]["deg"] == 225.0
    assert second["mission"] != first["mission"]


def test_a_mission_without_a_takeoff_at_home_does_not_depend_on_the_heading(
        tmp_path: Path, capsys) -> None:
    first, second, out = _sync_turned(tmp_path, capsys, without_takeoff(demo_mission()))
    assert first["launch_heading"] is None
    assert "nothing to do" in out and "launch heading" not in out
    assert second == first
