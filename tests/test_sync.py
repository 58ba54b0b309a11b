"""``companion sync`` end to end over UDP on 127.0.0.1 against the scripted ArduPilot vehicle:
parameters read, mission pulled, smoothed for those guidance settings, pushed and verified;
a second sync recognises its own upload."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from companion.autopilot.parameters import ARDUPLANE_DEFAULTS, GUIDANCE_PARAMETERS
from companion.cli import main
from companion.mission.formats import read_plan
from companion.mission.model import Cmd, MissionType, f32

from .test_mission_cli import MISSIONS, plane, served

PARAMS = {"AIRSPEED_CRUISE": 22.0, "ROLL_LIMIT_DEG": 65.0, "NAVL1_PERIOD": 15.0,
          "NAVL1_DAMPING": 0.75, "WP_RADIUS": 50.0}
#: what the served plane answers: the PARAMS, and the firmware default of every other guidance
#: parameter (the values sync would assume; not answering costs read_params' 4 s of re-asking
#: per sync, tests/test_sync_prediction.py holds that path)
ANSWERED = {**{n: ARDUPLANE_DEFAULTS[n] for n in GUIDANCE_PARAMETERS["ardupilot"]}, **PARAMS}


def test_sync_smooths_verifies_and_recognises_its_own_upload(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    state = ["--state-dir", str(tmp_path / "state")]
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}"]
        assert main(["push", str(MISSIONS / "survey.plan"), *url, *state]) == 0
        before = v.stored(MissionType.MISSION)
        fence = v.stored(MissionType.FENCE)
        capsys.readouterr()
        assert main(["sync", *url, *state, "--json", "--sensor-range", "40"]) == 0
        doc = json.loads(capsys.readouterr().out)
        after = v.stored(MissionType.MISSION)
        assert doc["verified"] is True and Path(doc["backup"]).exists()
        assert doc["original_items"] == len(before) and doc["uploaded_items"] == len(after)
        assert len(after) > len(before)
        assert doc["guidance"]["params"] == {n: f32(x) for n, x in ANSWERED.items()}
        assert doc["fence_items"] == len(read_plan(MISSIONS / "survey.plan").fence)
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
    assert v.stored(MissionType.FENCE) == fence  # sync leaves fence and rally alone


def test_dry_run_uploads_nothing(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path)]
        assert main(["push", str(MISSIONS / "survey.plan"), *url]) == 0
        before = v.stored(MissionType.MISSION)
        capsys.readouterr()
        assert main(["sync", *url, "--dry-run"]) == 0
        out = capsys.readouterr().out
        assert "nothing uploaded" in out and "NAVL1_PERIOD" in out
        assert v.stored(MissionType.MISSION) == before


def test_pull_plan_push_round_trip_keeps_every_item_and_jump(tmp_path: Path, capsys) -> None:
    """The ground-station workflow: pull the vehicle's mission to a file, smooth the file with
    `companion plan -o`, push the result. Every item that was not a replaced waypoint is on the
    vehicle as it was (ArduPilot's stored form), in order, and the jump lands on the same item."""
    from companion.autopilot.storage import ardupilot_stored_form
    from companion.mission.formats import read_file

    v = plane(boot_busy_s=0.0)
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}"]
        state = ["--state-dir", str(tmp_path / "state")]
        assert main(["push", str(MISSIONS / "survey.plan"), *url, *state]) == 0
        before = v.stored(MissionType.MISSION)
        assert main(["pull", *url, "-o", str(tmp_path / "pulled.plan")]) == 0
        assert main(["plan", str(tmp_path / "pulled.plan"), "-o", str(tmp_path / "smooth.plan"),
                     "--sensor-range", "40"]) == 0
        assert main(["push", str(tmp_path / "smooth.plan"), *url, *state]) == 0
        after = v.stored(MissionType.MISSION)
    capsys.readouterr()
    smoothed = read_file(tmp_path / "smooth.plan").mission
    assert len(after) == len(smoothed) > len(before)

    def key(it):  # the item as stored, whatever its seq (MissionItem equality: NaN alike)
        return ardupilot_stored_form(it).with_seq(0)

    kept = [it for it in before.items if it.command != Cmd.NAV_WAYPOINT or it.seq in (0,)]
    on_vehicle = [it for it in after.items if it.command != Cmd.NAV_WAYPOINT or it.seq == 0]
    jumps_before = [it for it in kept if it.command == Cmd.DO_JUMP]
    jumps_after = [it for it in on_vehicle if it.command == Cmd.DO_JUMP]
    assert [key(it) for it in kept if it.command != Cmd.DO_JUMP] == [
        key(it) for it in on_vehicle if it.command != Cmd.DO_JUMP]
    assert len(jumps_before) == len(jumps_after) >= 1
    for a, b in zip(jumps_before, jumps_after):
        assert key(before[int(a.param1)]) == key(after[int(b.param1)])
        assert a.param2 == b.param2  # repeat count


def test_a_changed_setting_is_a_reason_to_plan_again(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    state = ["--state-dir", str(tmp_path / "state")]
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}"]
        assert main(["push", str(MISSIONS / "survey.plan"), *url, *state]) == 0
        capsys.readouterr()
        assert main(["sync", *url, *state, "--json", "--sensor-range", "40"]) == 0
        at40 = json.loads(capsys.readouterr().out)
        assert at40["uploaded_items"] == at40["smoothed_items"] == len(v.stored())
        assert main(["sync", *url, *state, "--sensor-range", "80"]) == 0
        out = capsys.readouterr().out
        assert "settings changed since the last sync (sensor_range_m 40.0 → 80.0)" in out
        assert "nothing to do" not in out
        assert main(["sync", *url, *state, "--json", "--sensor-range", "80"]) == 0
        again = json.loads(capsys.readouterr().out)
        assert again["already_synced"] is True and again["uploaded_items"] == 0


def test_dry_run_counts_what_it_would_upload(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path)]
        assert main(["push", str(MISSIONS / "survey.plan"), *url]) == 0
        capsys.readouterr()
        assert main(["sync", *url, "--dry-run", "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert doc["uploaded_items"] == 0 and doc["smoothed_items"] > doc["original_items"]


@pytest.mark.parametrize("model", ["rigid-body", "point-mass"])
def test_sync_tells_its_long_steps_on_stderr_and_names_the_forecast_model(
        tmp_path: Path, capsys, model: str) -> None:
    """Planning and the forecast take seconds: each is told on stderr as it starts, stdout
    stays the one JSON document; the forecast is flown by the model asked for (the rigid body
    by default) and says so."""
    v = plane(boot_busy_s=0.0)
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path)]
        assert main(["push", str(MISSIONS / "survey.plan"), *url]) == 0
        capsys.readouterr()
        chosen = [] if model == "rigid-body" else ["--forecast-model", model]
        assert main(["sync", *url, "--dry-run", "--json", *chosen]) == 0
        out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["prediction"]["model"] == model and doc["prediction"]["verdict"].endswith(
        f", {model} model)")
    steps = err.splitlines()
    planning = next(i for i, line in enumerate(steps) if line.startswith("planning "))
    forecast = steps.index(f"forecasting: the {model} model flies the "
                           f"{doc['smoothed_items']} items …")
    assert planning < forecast
    # the rigid body adds no gap to its RMS; the point mass its own against the real plane
    xt = doc["predicted_cross_track_m"]
    assert (xt["real_gap_m"] == 0.0 and xt["rms"] == xt["models_rms"]) == (model == "rigid-body")


class _BrokenStream:
    """A stderr whose reader has gone (``2> >(head -0)``): every write raises."""

    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


@pytest.mark.parametrize("stderr", [None, _BrokenStream()], ids=["closed", "broken"])
def test_sync_json_stays_one_document_without_a_usable_stderr(tmp_path: Path, capsys,
                                                               monkeypatch, stderr) -> None:
    """``companion sync --json 2>&-`` (Python's ``sys.stderr`` is then None, and ``print``
    writes to stdout instead) or with a broken stderr: the progress lines are dropped, stdout
    is the one JSON document and the sync succeeds. They used to go to stdout ahead of the
    document (closed), or to end the sync with a traceback from the planning's thread."""
    v = plane(boot_busy_s=0.0)
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path)]
        assert main(["push", str(MISSIONS / "survey.plan"), *url]) == 0
        capsys.readouterr()
        monkeypatch.setattr("sys.stderr", stderr)
        code = main(["sync", *url, "--dry-run", "--json", "--forecast-model", "point-mass"])
        monkeypatch.undo()
        out, _ = capsys.readouterr()
    assert code == 0
    doc = json.loads(out)
    assert doc["prediction"]["model"] == "point-mass"


def test_sync_json_prints_the_error_document(tmp_path: Path, capsys) -> None:
    from tests.ports import free_udp_port

    code = main(["sync", "--connect", f"udpout:127.0.0.1:{free_udp_port()}", "--json",
                 "--heartbeat-timeout", "0.3", "--state-dir", str(tmp_path)])
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert code == 4 == doc["exit_code"] and doc["kind"] == "LinkError"
    assert "no vehicle heartbeat" in doc["error"] and "no vehicle heartbeat" in err
    code = main(["sync", "--connect", "udpout:127.0.0.1:9", "--json", "--chord", "0"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 2 == doc["exit_code"] and "--chord" in doc["error"]


def test_no_advice_for_a_plan_that_was_not_made(tmp_path: Path, capsys) -> None:
    one = tmp_path / "one.waypoints"
    one.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.3632622\t149.1652374\t584\t1\n"
                   "1\t0\t3\t16\t0\t0\t0\t0\t-35.3612622\t149.1652374\t100\t1\n")
    v = plane(boot_busy_s=0.0)
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path)]
        assert main(["push", str(one), *url]) == 0
        capsys.readouterr()
        assert main(["sync", *url]) == 0
        out = capsys.readouterr().out
    assert "nothing uploaded" in out and "to fix" not in out


def test_nonsense_guidance_parameters_are_the_vehicles_fault_named(tmp_path: Path,
                                                                   capsys) -> None:
    """fuzz-repro ``normal P_AIRSPEED_CRUISE=1e38`` / ``P_NAVL1_DAMPING=1e-30``: tracebacks, or
    exit 2 naming internal fields; now exit 4 naming the vehicle's parameter, nothing written."""
    for name, value, said in (("AIRSPEED_CRUISE", 1e38, "1e+38, outside [1, 150]"),
                              ("NAVL1_DAMPING", 1e-30, "1e-30, outside [0.1, 2]")):
        v = plane(boot_busy_s=0.0)
        with served(v, params={**PARAMS, name: value}) as port:
            url = ["--connect", f"udpout:127.0.0.1:{port}"]
            assert main(["push", str(MISSIONS / "survey.plan"), *url]) == 0
            before = v.stored(MissionType.MISSION)
            capsys.readouterr()
            assert main(["sync", *url, "--state-dir", str(tmp_path / name)]) == 4
            err = capsys.readouterr().err
            assert err == (f"companion sync: the vehicle's parameter {name} is {said} (the "
                           "vehicle's fault: set it on the vehicle); nothing was written to "
                           "it\n")
            assert v.stored(MissionType.MISSION) == before


def test_guidance_parameters_at_a_bound_with_float32_noise_are_planned(tmp_path: Path,
                                                                       capsys) -> None:
    """fuzz-repro ``normal P_ROLL_LIMIT_DEG=10.000001``: a roll limit a float32 ulp above the
    10° bank margin planned at a bank of 1e-6° (a traceback); 89 (the top of the plausible
    range) was refused by the flight model with an internal field. Both are planned now."""
    # (at 89° the L1 authority allows 36.2 m; the flyable plan's arcs are the L1 look-ahead)
    for value, radius in ((10.000001, "602.7 m (bank limit)"),
                          (89.0, "81.4 m (the L1 look-ahead, which the guidance follows; the "
                                 "L1 authority allows 36.2 m)")):
        v = plane(boot_busy_s=0.0)
        with served(v, params={**ANSWERED, "ROLL_LIMIT_DEG": value}) as port:
            url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir",
                   str(tmp_path / str(value))]
            assert main(["push", str(MISSIONS / "survey.plan"), *url]) == 0
            capsys.readouterr()
            assert main(["sync", *url, "--dry-run"]) == 0
            assert f"planning radius {radius}" in capsys.readouterr().out


def test_float32_noise_at_a_bound_is_not_a_cliff() -> None:
    from companion.autopilot.guidance_plan import GuidanceSettings, derive
    from companion.autopilot.parameters import implausible

    radii = [derive(GuidanceSettings("ardupilot", 22.0, f32(r), 15.0, 0.75)).turn_radius_m
             for r in (9.999999, 10.0, 10.000001)]
    assert max(radii) / min(radii) < 1.0 + 1e-5  # 5° planning bank on either side of 10
    assert derive(GuidanceSettings("ardupilot", 22.0, 45.0, 15.0, 0.75)).bank_accel_mps2 == \
        pytest.approx(9.80665 * math.tan(math.radians(35.0)))  # the 10° margin above 20°
    assert implausible({"ROLL_LIMIT_DEG": f32(0.99999994)}) is None
    assert implausible({"ROLL_LIMIT_DEG": f32(89.00001)}) is None
    assert "ROLL_LIMIT_DEG is 0.9999, outside [1, 89]" in implausible({"ROLL_LIMIT_DEG": 0.9999})
