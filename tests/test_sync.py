"""``companion sync`` end to end over UDP on 127.0.0.1 against the scripted ArduPilot vehicle:
parameters read, mission pulled, smoothed for those guidance settings, pushed and verified;
a second sync recognises its own upload."""

from __future__ import annotations

import json
from pathlib import Path

from companion.cli import main
from companion.mission.formats import read_plan
from companion.mission.model import Cmd, MissionType

from .test_mission_cli import MISSIONS, plane, served

PARAMS = {"AIRSPEED_CRUISE": 22.0, "ROLL_LIMIT_DEG": 65.0, "NAVL1_PERIOD": 15.0,
          "NAVL1_DAMPING": 0.75, "WP_RADIUS": 50.0}


def test_sync_smooths_verifies_and_recognises_its_own_upload(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    state = ["--state-dir", str(tmp_path / "state")]
    with served(v, params=PARAMS) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}"]
        assert main(["push", str(MISSIONS / "survey.plan"), *url, *state]) == 0
        before = v.stored(MissionType.MISSION)
        capsys.readouterr()
        assert main(["sync", *url, *state, "--json", "--sensor-range", "40"]) == 0
        doc = json.loads(capsys.readouterr().out)
        after = v.stored(MissionType.MISSION)
        assert doc["verified"] is True and Path(doc["backup"]).exists()
        assert doc["original_items"] == len(before) and doc["uploaded_items"] == len(after)
        assert len(after) > len(before)
        assert doc["guidance"]["params"] == PARAMS
        # planned for the guidance: acceptance radius on every new point, within the sensor
        assert doc["waypoints"] and all(w["planned_closest_m"] <= 40 + 1e-6
                                        for w in doc["waypoints"])
        param2 = {it.param2 for it in after.items if it.command == Cmd.NAV_WAYPOINT}
        assert doc["guidance"]["acceptance_m"] in param2
        # everything but the replaced waypoints is still there, in order
        kept = [it.command for it in before.items if it.command != Cmd.NAV_WAYPOINT]
        assert [it.command for it in after.items if it.command != Cmd.NAV_WAYPOINT] == kept
        # the second sync sees its own mission and leaves it alone
        assert main(["sync", *url, *state, "--json"]) == 0
        again = json.loads(capsys.readouterr().out)
        assert again["already_synced"] is True and v.stored(MissionType.MISSION) == after
        # --force re-plans from the original, to the same result
        assert main(["sync", *url, *state, "--json", "--force", "--sensor-range", "40"]) == 0
        forced = json.loads(capsys.readouterr().out)
        assert forced["uploaded_items"] == doc["uploaded_items"]
        assert v.stored(MissionType.MISSION) == after
    plan = read_plan(MISSIONS / "survey.plan")
    assert plan.fence == v.stored(MissionType.FENCE)  # sync leaves fence and rally alone


def test_dry_run_uploads_nothing(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    with served(v, params=PARAMS) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path)]
        assert main(["push", str(MISSIONS / "survey.plan"), *url]) == 0
        before = v.stored(MissionType.MISSION)
        capsys.readouterr()
        assert main(["sync", *url, "--dry-run"]) == 0
        out = capsys.readouterr().out
        assert "nothing uploaded" in out and "NAVL1_PERIOD" in out
        assert v.stored(MissionType.MISSION) == before
