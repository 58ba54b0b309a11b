"""``companion replay``: a tlog recorded from the simulated vehicle (every message in and out,
as the vehicle process writes it) read back into the mission that was uploaded and the track
that was flown."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from companion.cli import main
from companion.link import codec
from companion.link.flight_log import read_tlog
from companion.mission.demo_mission import HOME
from companion.mission.model import Cmd, Frame, Mission, MissionItem
from companion.mission.protocol import Download, Upload
from companion.sim.vehicle import Mode, SimVehicle, TlogWriter
from tests.test_sim_vehicle import Bench

REL = Frame.GLOBAL_RELATIVE_ALT_INT
POINTS = [(0.0, 400.0, 80.0), (400.0, 500.0, 100.0), (600.0, 100.0, 100.0), (200.0, -200.0, 90.0)]


def short_mission() -> Mission:
    home = MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=round(HOME.lat_deg * 1e7),
                       y=round(HOME.lon_deg * 1e7), z=HOME.alt_amsl_m)
    items = [home, MissionItem(1, REL, Cmd.NAV_TAKEOFF, z=60.0)]
    for p in POINTS:
        lat, lon, z = HOME.to_global(p, REL)
        items.append(MissionItem(len(items), REL, Cmd.NAV_WAYPOINT, x=lat, y=lon, z=z))
    return Mission(tuple(items))


class LoggedBench(Bench):
    """The bench, logging what the vehicle received and sent as the vehicle process does."""

    def __init__(self, vehicle: SimVehicle, tlog: TlogWriter):
        super().__init__(vehicle)
        self.tlog = tlog
        self.vmav = codec.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.positions: list[tuple[float, float, float]] = []

    def send(self, msg) -> None:
        m = self.parser.parse_char(bytearray(msg.pack(self.gcs)))
        if self.v.deliver(m):
            self.tlog.write(self.v.now_s, m)

    def pump(self) -> list:
        out = []
        for _, m in self.v.take_outbox():
            m.pack(self.vmav)
            self.tlog.write(self.v.now_s, m)
            if m.get_type() == "GLOBAL_POSITION_INT":
                self.positions.append(self.v.position()[1])
            out.append(m)
        self.inbox.extend(out)
        return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, LoggedBench]:
    path = tmp_path_factory.mktemp("replay") / "flight.tlog"
    with open(path, "wb") as fh:
        b = LoggedBench(SimVehicle(), TlogWriter(fh))
        for _ in range(150):
            b.advance(0.02)
        assert b.run(Upload(short_mission())).ok
        assert b.run(Download()).ok
        b.command(400, 1.0)
        b.command(176, 1.0, Mode.AUTO)
        while b.v.mode == Mode.AUTO and b.v.now_s < 600.0:
            b.advance(0.02)
        for _ in range(50):
            b.advance(0.02)
    return path, b


def test_mission_and_track_read_back(recorded) -> None:
    path, bench = recorded
    flight = read_tlog(path)
    assert flight.vehicle == (1, 1)
    assert [rm.source for rm in flight.missions] == ["upload", "download"]
    assert flight.missions[0].mission == short_mission()
    assert len(flight.missions[-1].mission) == len(short_mission())
    assert flight.home == pytest.approx((HOME.lat_deg, HOME.lon_deg, HOME.alt_amsl_m), abs=1e-6)
    assert len(flight.track) == len(bench.positions)
    worst = max(math.dist(a, b) for a, b in zip(flight.track, bench.positions))
    assert worst < 0.05  # 1e-7° and millimetres on the wire
    assert [s for _, s in flight.reached] == [1, 2, 3, 4, 5]


def test_replay_json_reports_every_waypoint(recorded, capsys: pytest.CaptureFixture) -> None:
    path, _ = recorded
    assert main(["replay", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [w["index"] for w in doc["waypoints"]] == [2, 3, 4, 5]
    assert all(w["planned_closest_m"] < 1e-6 for w in doc["waypoints"])
    # corners are flown inside, within the acceptance radius; the leg ends are reached
    assert all(w["flown_closest_m"] < 60.0 for w in doc["waypoints"])
    assert doc["cross_track_m"]["max"] >= doc["cross_track_m"]["rms"] > 0.0


def test_replay_text_and_plot(recorded, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path, _ = recorded
    plot = tmp_path / "t.png"
    assert main(["replay", str(path), "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "cross-track: max" in out and plot.stat().st_size > 0


def test_replay_with_a_plan_document(recorded, tmp_path: Path,
                                     capsys: pytest.CaptureFixture) -> None:
    path, _ = recorded
    doc = {"path": [{"type": "line", "start": list(a), "end": list(b)}
                    for a, b in zip(POINTS, POINTS[1:])],
           "transitions": [{"waypoint": i + 1, "w2": list(p)} for i, p in enumerate(POINTS[1:-1])]}
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(doc))
    assert main(["replay", str(path), "--plan", str(plan), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [w["index"] for w in out["waypoints"]] == [1, 2]


def test_not_a_tlog_is_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "x.tlog"
    bad.write_bytes(b"\x00" * 64)
    assert main(["replay", str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing.tlog")]) == 2


def test_positions_before_the_vehicle_has_one_are_not_track(tmp_path: Path) -> None:
    """ArduPlane (SITL, sitl_tests/real) sends GLOBAL_POSITION_INT about latitude and longitude
    0 for its first seconds, before its EKF has an origin; they are not points of the flight."""
    mav = codec.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    lat, lon = round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7)
    path = tmp_path / "boot.tlog"
    with open(path, "wb") as fh:
        log = TlogWriter(fh)
        for t_s, msg in [
                (0.0, mav.heartbeat_encode(1, 3, 0, 0, 0)),
                (0.1, mav.global_position_int_encode(2045, 0, 0, -230, -232, 0, 0, 0, 0)),
                (0.2, mav.global_position_int_encode(3584, 1024, -224, 20, 20, 0, 0, 0, 0)),
                (1.0, mav.global_position_int_encode(3000, lat, lon, 584_000, 0, 0, 0, 0, 0)),
                (2.0, mav.global_position_int_encode(4000, lat + 900, lon, 584_000, 0, 0, 0, 0,
                                                     0))]:
            msg.pack(mav)
            log.write(t_s, msg)
    flight = read_tlog(path)
    assert len(flight.track) == 2
    assert flight.home[:2] == pytest.approx((HOME.lat_deg, HOME.lon_deg))
    assert max(math.hypot(e, n) for e, n, _ in flight.track) < 20.0


def test_a_log_in_which_the_vehicle_never_flew_is_refused(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "ground.tlog"
    with open(path, "wb") as fh:
        b = LoggedBench(SimVehicle(), TlogWriter(fh))
        for _ in range(150):
            b.advance(0.02)
        assert b.run(Upload(short_mission())).ok
        for _ in range(500):  # 10 s on the ground, never armed
            b.advance(0.02)
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "never flew" in err[0]


def test_a_plan_of_another_mission_is_refused(recorded, tmp_path: Path,
                                              capsys: pytest.CaptureFixture) -> None:
    path, _ = recorded
    other = [(x + 150.0, y - 80.0, z) for x, y, z in POINTS]
    doc = {"path": [{"type": "line", "start": list(a), "end": list(b)}
                    for a, b in zip(other, other[1:])],
           "transitions": [{"waypoint": i + 1, "w2": list(p)} for i, p in enumerate(other[1:-1])]}
    plan = tmp_path / "other.json"
    plan.write_text(json.dumps(doc))
    assert main(["replay", str(path), "--plan", str(plan)]) == 2
    assert "another mission" in capsys.readouterr().err
    # a sync-shaped document: the corners are the logged mission's items, but its path is not
    # at the distances it claims from them
    sync_doc = {"path": doc["path"],
                "waypoints": [{"index": 3, "planned_closest_m": 0.0, "kind": "simple"}]}
    plan.write_text(json.dumps(sync_doc))
    assert main(["replay", str(path), "--plan", str(plan)]) == 2
    err = capsys.readouterr().err
    assert "item 3" in err and "another mission" in err
    # and the right plan is still accepted
    sync_doc["path"] = [{"type": "line", "start": list(a), "end": list(b)}
                        for a, b in zip(POINTS, POINTS[1:])]
    plan.write_text(json.dumps(sync_doc))
    assert main(["replay", str(path), "--plan", str(plan)]) == 0
