"""What ``sync`` says of the flight is computed: the uploaded items flown by the ArduPlane
models (``companion/autopilot/predict.py``) with the parameters read from the vehicle, at the
mission's altitude. The point-mass forecast (``--forecast-model point-mass``) is held here
against an independent flight of the same upload by the simulated vehicle, which flies that
model (``companion/sim/vehicle.py``: its stored mission, takeoff, telemetry), and against a
change of the settings; the default, the rigid body's, against the real ArduPlane's flights of
sync's uploads in ``tests/test_real_sync_forecast.py``; a parameter that does not answer is
named with the default assumed."""

from __future__ import annotations

import asyncio
import math
import re
import socket
from functools import cache
from pathlib import Path

import pytest

from companion.autopilot.predict import POINT_MASS, RIGID_BODY
from companion.cli import main
from companion.commands.demo import sync_vehicle, upload_as_gcs
from companion.geometry.tracking import (
    CornerComparison,
    TrackComparison,
    closest_approach_m,
    compare_track,
)
from companion.link.connection import MavlinkLink
from companion.mission.convert import Home
from companion.mission.demo_mission import demo_mission
from companion.mission.formats import write_items_json
from companion.mission.model import Cmd, MissionSet
from companion.sim.scenario import Scenario
from companion.sim.vehicle import Mode, SimVehicle, VehicleServer
from tests.test_sim_vehicle import Bench

from .test_mission_cli import plane, served
from .test_sync import PARAMS


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _sync(sim: SimVehicle, state: Path, model: str = POINT_MASS) -> dict:
    port = _port()
    stop = asyncio.Event()
    async with VehicleServer(sim, [f"udpin:127.0.0.1:{port}"], speedup=20.0) as server:
        runner = asyncio.create_task(server.run(stop))
        try:
            async with MavlinkLink(f"udpout:127.0.0.1:{port}") as link:
                await link.wait_vehicle(10.0)
                await upload_as_gcs(link, demo_mission())
            return await sync_vehicle(f"udpout:127.0.0.1:{port}", 40.0, state, model)
        finally:
            stop.set()
            await asyncio.wait_for(runner, 5.0)


@cache
def synced_and_flown(period_s: float, tmp: Path, heading_deg: float | None = None,
                     model: str = POINT_MASS) -> tuple[dict, TrackComparison]:
    """``sync`` (its forecast flying ``model``) against the simulated vehicle (flying
    ``model``: the scenario's) at NAVL1_PERIOD ``period_s`` (standing at
    ``heading_deg``, else facing the first waypoint); then the vehicle
    flies what it stored (arm, AUTO, until RTL), measured from its own reports as ``companion
    demo`` measures a flight: GLOBAL_POSITION_INT as ENU; cross-track from the
    MISSION_ITEM_REACHED of the stored waypoint nearest the first corner to that of the one
    nearest the path's end; closest approaches over the track up to there."""
    sim = SimVehicle(Scenario(params={"NAVL1_PERIOD": period_s}, heading_deg=heading_deg,
                              model=model))
    doc = asyncio.run(_sync(sim, tmp / f"state{period_s:g}-{heading_deg}-{model}", model))
    bench = Bench(sim)
    bench.pump()
    bench.inbox.clear()
    assert bench.command(400, 1.0) == 0 and bench.command(176, 1.0, Mode.AUTO) == 0
    while sim.mode == Mode.AUTO and sim.now_s < 2000.0:
        bench.advance(5.0)
    track: list[tuple[float, float, float]] = []
    reached: dict[int, list[int]] = {}
    for m in bench.inbox:
        if m.get_type() == "GLOBAL_POSITION_INT":
            track.append(sim.home.frame.to_local(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3))
        elif m.get_type() == "MISSION_ITEM_REACHED":
            reached.setdefault(m.seq, []).append(len(track) - 1)
    nav = [(it.seq, sim.home.to_local(it)) for it in list(sim.mission.stored())[1:]
           if it.command == Cmd.NAV_WAYPOINT]
    home = Home.of(demo_mission()[0])
    corners = [home.to_local(demo_mission()[w["index"]]) for w in doc["waypoints"]]
    a = min(nav, key=lambda sp: math.dist(sp[1], corners[0]))[0]
    b = min(nav, key=lambda sp: math.dist(sp[1], doc["path"][-1]["end"]))[0]
    i = reached[a][0]
    j = next(k for k in reached[b] if k >= i)
    cmp = compare_track(track[i:j + 1], doc["path"], corners)
    closest = [closest_approach_m(track[:j + 1], c) for c in corners]
    return doc, TrackComparison(tuple(CornerComparison(c.index, c.planned_m, f)
                                      for c, f in zip(cmp.corners, closest)),
                                cmp.crosstrack_max_m, cmp.crosstrack_rms_m)


@pytest.fixture(scope="module")
def tmp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("prediction")


@pytest.mark.parametrize("period_s", [15.0, 7.0])
def test_prediction_matches_the_simulated_vehicle_flight(period_s: float, tmp: Path) -> None:
    doc, flown = synced_and_flown(period_s, tmp)
    for w, c in zip(doc["waypoints"], flown.corners):
        assert abs(w["predicted_closest_m"] - c.flown_m) <= 1.0, (w, c.flown_m)
    # the simulated vehicle flies the models: held to the models' part of the forecast (the
    # rest is the models' own error against the real plane, which this vehicle has not)
    forecast = doc["predicted_cross_track_m"]
    rms = forecast["models_rms"]
    assert abs(rms - flown.crosstrack_rms_m) <= 0.1 * flown.crosstrack_rms_m + 0.2
    assert forecast["rms"] == pytest.approx(math.hypot(rms, forecast["real_gap_m"]), abs=2e-3)
    assert abs(forecast["models_max"] - flown.crosstrack_max_m) <= 3.0
    assert forecast["max"] == pytest.approx(forecast["models_max"] + forecast["real_gap_m"],
                                            abs=2e-3)


@pytest.mark.parametrize("period_s", [15.0, 7.0])
def test_rigid_body_prediction_matches_the_rigid_body_vehicle_flight(period_s: float,
                                                                      tmp: Path) -> None:
    """The rigid-body forecast (sync's default) against the simulated vehicle flying the
    rigid body (scenario ``model: rigid-body``: the point mass to the takeoff's end, then
    ``rigid_body_mission.RigidBodyFlight``) the same upload: the same model from the same
    handover, so held far closer than the point mass's pair: the corners to 0.1 m, the RMS to
    2 %, the max to 0.5 m (measured 0.017 m, 0.001 m and 0.003 m at both periods; a vehicle
    that went on flying the point mass is 0.25–1.84 m off at the corners, 14 % at the RMS)."""
    doc, flown = synced_and_flown(period_s, tmp, model=RIGID_BODY)
    assert doc["prediction"]["model"] == RIGID_BODY
    for w, c in zip(doc["waypoints"], flown.corners):
        assert abs(w["predicted_closest_m"] - c.flown_m) <= 0.1, (w, c.flown_m)
    forecast = doc["predicted_cross_track_m"]
    assert abs(forecast["models_rms"] - flown.crosstrack_rms_m) <= 0.02 * flown.crosstrack_rms_m
    assert abs(forecast["models_max"] - flown.crosstrack_max_m) <= 0.5


def test_verdict_follows_the_settings(tmp: Path) -> None:
    d15, _ = synced_and_flown(15.0, tmp)
    d7, _ = synced_and_flown(7.0, tmp)
    r15, r7 = (d["predicted_cross_track_m"]["models_rms"] for d in (d15, d7))
    # a shorter look-ahead follows the arcs more closely (at 15 the encoder's pre-compensated
    # points make up most of the difference: 12 m RMS with points on the plan)
    assert r15 > r7
    for doc, period, rms in ((d15, 15, r15), (d7, 7, r7)):
        verdict = doc["prediction"]["verdict"]
        # the document's numbers are rounded to the millimetre, the verdict's from the exact
        # ones: either side of a rounding edge (1.5497 m says 1.5, its 1.550 says 1.6)
        assert f"NAVL1_PERIOD {period}," in verdict
        expected = doc["predicted_cross_track_m"]["rms"]
        assert any(f"RMS {expected + d:.1f} m" in verdict for d in (-5e-4, 0.0, 5e-4))
        if doc["predicted_cross_track_m"]["real_gap_m"]:  # and the models' part, named
            assert any(f"(the models {rms + d:.1f} m, with their" in verdict
                       for d in (-5e-4, 0.0, 5e-4))
        worst = max(abs(w["predicted_closest_m"] - w["planned_closest_m"])
                    for w in doc["waypoints"])
        assert any(f"corners within {worst + d:.1f} m" in verdict for d in (-1e-3, 0.0, 1e-3))
        assert doc["prediction"]["model"] == POINT_MASS and verdict.endswith(
            "m AMSL, point-mass model)")
        # simulated and planned at the mission's own altitude, not at sea level
        amsl = float(re.search(r"(\d+) m AMSL", verdict).group(1))
        assert 700.0 < amsl < 900.0 and doc["guidance"]["altitude_amsl_m"] == pytest.approx(
            doc["prediction"]["altitude_amsl_m"])
        assert "within about" not in doc["guidance"]["verdict"]
        assert not doc["guidance"]["assumed"]  # the simulated vehicle answers them all


def test_missing_guidance_parameters_are_named_with_the_default_assumed(tmp_path: Path,
                                                                        capsys) -> None:
    v = plane(boot_busy_s=0.0)
    demo = tmp_path / "demo.json"
    with served(v, params=PARAMS) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}"]
        write_items_json(MissionSet(demo_mission()), demo)
        assert main(["push", str(demo), *url, "--state-dir", str(tmp_path / "s")]) == 0
        capsys.readouterr()
        assert main(["sync", *url, "--state-dir", str(tmp_path / "s"), "--dry-run"]) == 0
        text = capsys.readouterr().out
    assert "warning: parameter NAVL1_XTRACK_I did not answer; assumed the firmware default " \
           "0.02" in text
    assert "warning: parameter RLL2SRV_TCONST did not answer; assumed the firmware default " \
           "0.5" in text
    assert "warning: parameter NAVL1_PERIOD" not in text  # it answered
    # the default forecast: the rigid body's, which carries no gap to the real plane
    assert re.search(r"expected: corners within [\d.]+ m, cross-track RMS [\d.]+ m "
                     r"\(simulated at NAVL1_PERIOD 15, \d+ m AMSL, rigid-body model\)",
                     text), text
    doc_line = [line for line in text.splitlines() if line.startswith("  item")]
    assert doc_line and all("expected" in line for line in doc_line)
