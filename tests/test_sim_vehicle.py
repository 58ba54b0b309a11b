"""The simulated ArduPlane without sockets: the GCS-side sans-IO protocol and pymavlink
messages (packed and parsed, so addresses are real) against :class:`SimVehicle`, in simulated
time. Faults, reboots, parameters, modes and a whole flight."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.autopilot.mission_runner import AutoFlight
from companion.autopilot.predict import RIGID_BODY
from companion.autopilot.rigid_body_mission import RigidBodyFlight
from companion.errors import InputError
from companion.link import codec
from companion.mission.demo_mission import HOME, demo_mission
from companion.mission.formats import read_plan
from companion.mission.messages import MissionResult
from companion.mission.model import Cmd, Frame, Mission, MissionItem
from companion.mission.protocol import Download, Outcome, Send, Transfer, Upload
from companion.sim.scenario import parse_scenario
from companion.sim.vehicle import DEFAULT_PARAMS, REBOOT_DOWN_S, Mode, SimVehicle

mavlink = codec.mavlink
GCS = (255, 190)


class Bench:
    """A ground station on the vehicle's link, in the vehicle's simulated time."""

    def __init__(self, vehicle: SimVehicle):
        self.v = vehicle
        self.gcs = mavlink.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
        self.parser = mavlink.MAVLink(None)
        self.inbox: list = []

    def send(self, msg) -> None:
        self.v.deliver(self.parser.parse_char(bytearray(msg.pack(self.gcs))))

    def pump(self) -> list:
        out = [m for to, m in self.v.take_outbox() if to in (None, GCS)]
        self.inbox.extend(out)
        return out

    def advance(self, seconds: float) -> None:
        self.v.advance_to(self.v.now_s + seconds)
        self.pump()

    def run(self, work) -> Outcome:
        t = Transfer(work)
        self._apply(t, t.start(self.v.now_s))
        end = self.v.now_s + 120.0
        while t.outcome is None and self.v.now_s < end:
            self.v.advance_to(self.v.now_s + 0.02)
            for m in self.pump():
                msg = codec.decode(m)
                if msg is not None:
                    self._apply(t, t.receive(msg, self.v.now_s))
            self._apply(t, t.handle_timeout(self.v.now_s))
        assert t.outcome is not None
        return t.outcome

    def _apply(self, t: Transfer, events) -> None:
        for ev in events:
            if isinstance(ev, Send):
                self.send(codec.encode(self.gcs, ev.message, (1, 1)))

    def command(self, command: int, *params: float) -> int:
        p = [*params] + [0.0] * (7 - len(params))
        self.send(self.gcs.command_long_encode(1, 1, command, 0, *p))
        acks = [m for m in self.pump() if m.get_type() == "COMMAND_ACK" and m.command == command]
        assert acks, f"no COMMAND_ACK for {command}"
        return acks[-1].result


def booted(**scenario) -> Bench:
    b = Bench(SimVehicle(parse_scenario(scenario or None)))
    b.advance(3.0)  # past the NO_SPACE moments after boot
    return b


def waypoints(n: int, seq0: int = 1) -> list[MissionItem]:
    return [MissionItem(seq0 + i, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_WAYPOINT,
                        x=round((HOME.lat_deg + 0.001 * (i + 1)) * 1e7),
                        y=round(HOME.lon_deg * 1e7), z=100.0 + i) for i in range(n)]


def mission_of(items: list[MissionItem]) -> Mission:
    home = MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=round(HOME.lat_deg * 1e7),
                       y=round(HOME.lon_deg * 1e7), z=HOME.alt_amsl_m)
    return Mission((home, *items))


def test_heartbeat_is_a_fixed_wing_ardupilot_with_plane_modes() -> None:
    b = booted()
    hb = [m for m in b.inbox if m.get_type() == "HEARTBEAT"]
    assert hb and hb[-1].type == mavlink.MAV_TYPE_FIXED_WING
    assert hb[-1].autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb[-1].custom_mode == Mode.MANUAL and not hb[-1].base_mode & 128
    assert b.command(176, 1.0, Mode.LOITER) == 0
    b.advance(1.0)
    assert [m for m in b.inbox if m.get_type() == "HEARTBEAT"][-1].custom_mode == Mode.LOITER
    assert b.command(176, 1.0, 99) == mavlink.MAV_RESULT_FAILED


def test_no_space_until_boot_settles_then_upload_and_download_in_ardupilot_form() -> None:
    b = Bench(SimVehicle())
    m = mission_of(waypoints(4))
    first = b.run(Upload(m))
    assert first.ack == MissionResult.NO_SPACE
    b.advance(3.0)
    assert b.run(Upload(m)).ok
    down = b.run(Download())
    assert down.ok and len(down.mission) == len(m)
    assert [it.frame for it in list(down.mission)[1:]] == [Frame.GLOBAL_RELATIVE_ALT] * 4
    assert [(it.x, it.y, it.z) for it in list(down.mission)[1:]] == \
        [(it.x, it.y, it.z) for it in list(m)[1:]]


def test_arming_refused_until_home_is_set() -> None:
    b = Bench(SimVehicle())
    assert b.command(400, 1.0) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    b.advance(3.0)
    assert b.command(400, 1.0) == 0


def test_commanded_reboot_is_silent_then_boots_again_with_the_mission_kept() -> None:
    b = booted()
    mission = mission_of(waypoints(3))
    assert b.run(Upload(mission)).ok
    stored = b.v.mission.stored()
    assert len(stored) == 4
    assert b.command(400, 1.0) == 0  # armed: refused, as ArduPilot does
    assert b.command(246, 1.0) == mavlink.MAV_RESULT_FAILED and b.v.down_until is None
    assert b.command(400, 0.0) == 0
    assert b.command(246, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    b.inbox.clear()
    b.advance(REBOOT_DOWN_S - 0.1)
    assert b.inbox == []  # nothing while it boots
    b.advance(0.2)
    hb = [m for m in b.inbox if m.get_type() == "HEARTBEAT"]
    assert hb and b.v.time_boot_ms() < 200  # a fresh boot
    assert b.v.mission.stored() == stored
    assert b.command(246, 2.0) == mavlink.MAV_RESULT_UNSUPPORTED  # shutdown: not simulated


@settings(max_examples=15, deadline=None)
@given(n_old=st.integers(2, 12), n_new=st.integers(3, 20), cut=st.integers(1, 19))
def test_reboot_mid_upload_leaves_what_ardupilot_would_have_stored(n_old: int, n_new: int,
                                                                   cut: int) -> None:
    """Non-atomic writes: MISSION_COUNT truncated the old list; the items that arrived before
    the reboot are stored, the rest of the old list (if any was left) stays."""
    cut = min(cut, n_new)
    b = booted(reboots=[{"after_upload_items": cut, "upload": 2, "down_s": 2.0}])
    old = mission_of(waypoints(n_old))
    assert b.run(Upload(old)).ok
    new = mission_of([MissionItem(it.seq, it.frame, it.command, x=it.x, y=it.y + 500,
                                  z=it.z + 10) for it in waypoints(n_new)])
    out = b.run(Upload(new))
    assert not out.ok
    b.advance(5.0)
    stored = b.v.mission.stored()
    keep = min(n_old + 1, n_new + 1)
    assert len(stored) == keep if cut < keep else len(stored) == cut
    for seq in range(1, len(stored)):
        expect = new if seq < cut else old
        assert (stored[seq].x, stored[seq].y, stored[seq].z) == \
            (expect[seq].x, expect[seq].y, expect[seq].z)
    assert any("reboot" in e for e in b.v.events)
    assert b.run(Upload(new)).ok  # once booted again, a full upload goes through


def test_seeded_loss_is_reproducible_and_near_its_rate() -> None:
    def lost(seed: int) -> list[int]:
        v = SimVehicle(parse_scenario({"seed": seed, "link": {"drop": 0.3}}))
        v.advance_to(200.0)
        return [len(v.take_outbox())]

    assert lost(1) == lost(1)
    v = SimVehicle(parse_scenario({"seed": 3, "link": {"drop": 0.3}}), telemetry_hz=10.0)
    v.advance_to(100.0)
    sent = sum(1 for _, m in v.take_outbox() if m.get_type() == "GLOBAL_POSITION_INT")
    assert 0.62 < sent / 1000 < 0.78


def test_outage_silences_the_link() -> None:
    v = SimVehicle(parse_scenario({"outages": [{"start_s": 5.0, "end_s": 15.0}]}))
    v.advance_to(4.9)
    assert v.take_outbox()
    v.advance_to(5.0)
    v.take_outbox()
    v.advance_to(14.9)
    assert v.take_outbox() == []
    v.advance_to(16.0)
    assert v.take_outbox()


def test_params_read_set_and_unknown_ignored() -> None:
    b = booted()
    b.send(b.gcs.param_request_list_encode(1, 1))
    values = {m.param_id: m.param_value for m in b.pump() if m.get_type() == "PARAM_VALUE"}
    assert values.keys() == DEFAULT_PARAMS.keys()
    b.send(b.gcs.param_set_encode(1, 1, b"NAVL1_PERIOD", 7.3, 9))
    (pv,) = [m for m in b.pump() if m.get_type() == "PARAM_VALUE"]
    assert pv.param_id == "NAVL1_PERIOD" and math.isclose(pv.param_value, 7.3, rel_tol=1e-6)
    assert b.v.flight_params().navl1_period_s == pytest.approx(7.3)
    b.send(b.gcs.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, 9))
    assert not [m for m in b.pump() if m.get_type() == "PARAM_VALUE"]


def test_adsb_intruder_moves_at_its_velocity() -> None:
    v = SimVehicle(parse_scenario({"traffic": [{"icao": 0xABCDEF, "callsign": "T1",
                                                "start": [0, 0, 100], "velocity": [20, 0, 0]}]}))
    v.advance_to(10.5)
    reports = [m for _, m in v.take_outbox() if m.get_type() == "ADSB_VEHICLE"]
    assert len(reports) >= 10 and {m.ICAO_address for m in reports} == {0xABCDEF}
    a, z = reports[0], reports[-1]
    dlon = (z.lon - a.lon) * 1e-7 * math.cos(math.radians(HOME.lat_deg)) * 111_320.0
    assert dlon / ((len(reports) - 1) * 1.0) == pytest.approx(20.0, rel=0.02)
    assert z.heading == 9000 and z.hor_velocity == 2000


def test_flies_the_demo_mission_then_rtl() -> None:
    b = booted()
    m = demo_mission()
    assert b.run(Upload(m)).ok
    assert b.command(400, 1.0) == 0
    assert b.command(176, 1.0, Mode.AUTO) == 0
    for _ in range(600):
        b.advance(1.0)
        if b.v.mode == Mode.RTL:
            break
    reached = [m.seq for m in b.inbox if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == list(range(1, 9))  # takeoff, lead-in, w1..w6; then RTL (item 9)
    assert b.v.mode == Mode.RTL and b.v.armed
    assert b.command(400, 0.0) == mavlink.MAV_RESULT_FAILED  # no disarming in flight
    current = [m.seq for m in b.inbox if m.get_type() == "MISSION_CURRENT"]
    assert current == sorted(current) and current[-1] >= 8


def test_rigid_body_vehicle_hands_over_after_the_takeoff_and_keeps_the_mission_logic() -> None:
    """``model: rigid-body``: the point mass launches and climbs through the NAV_TAKEOFF, the
    rigid body flies AUTO from there (every item reached once, in order), an upload in AUTO
    keeps the index, LOITER and RTL are the point mass's, AUTO again is the rigid body's."""
    b = booted(model="rigid-body")
    assert b.v.scenario.model == RIGID_BODY
    assert b.run(Upload(demo_mission())).ok
    b.command(400, 1.0)
    b.command(176, 1.0, Mode.AUTO)
    kinds = set()
    while b.v.mission.current_seq < 5:
        b.advance(0.1)
        kinds.add((b.v.mission.current_seq == 1, type(b.v.flight)))
    # climbing to the takeoff's altitude the point mass, from the lead-in on the rigid body
    assert kinds == {(True, AutoFlight), (False, RigidBodyFlight)}
    assert b.run(Upload(demo_mission())).ok
    assert b.v.mode == Mode.AUTO and b.v.mission.current_seq == 5
    assert isinstance(b.v.flight, RigidBodyFlight)
    for _ in range(600):
        b.advance(1.0)
        if b.v.mode == Mode.RTL:
            break
    reached = [m.seq for m in b.inbox if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == list(range(1, 9))
    assert b.v.mode == Mode.RTL and isinstance(b.v.flight, AutoFlight)
    assert b.command(176, 1.0, Mode.AUTO) == 0 and b.command(224, 6.0) == 0
    b.advance(1.0)
    assert isinstance(b.v.flight, RigidBodyFlight) and b.v.mission.current_seq == 6
    assert b.command(176, 1.0, Mode.LOITER) == 0 and isinstance(b.v.flight, AutoFlight)


def test_upload_in_auto_keeps_the_index_and_a_short_mission_ends_in_rtl() -> None:
    b = booted()
    assert b.run(Upload(demo_mission())).ok
    b.command(400, 1.0)
    b.command(176, 1.0, Mode.AUTO)
    while b.v.mission.current_seq < 5:
        b.advance(1.0)
    assert b.run(Upload(demo_mission())).ok
    assert b.v.mode == Mode.AUTO and b.v.mission.current_seq == 5
    assert b.run(Upload(mission_of(waypoints(2)))).ok
    assert b.v.mode == Mode.RTL


def test_read_plan_of_the_bundled_demo_is_the_generated_one() -> None:
    plan = Path(__file__).resolve().parents[1] / "missions" / "demo.plan"
    assert read_plan(plan).mission == demo_mission()


@pytest.mark.parametrize("doc, key", [
    ({"link": {"loss": 0.1}}, "link.loss"),
    ({"link": {"drop": 1.5}}, "link.drop"),
    ({"outages": [{"start_s": 5, "end_s": 1}]}, "outages[0].end_s"),
    ({"reboots": [{"down_s": 1}]}, "reboots[0]"),
    ({"traffic": [{"icao": 1, "start": [0, 0], "velocity": [0, 0, 0]}]}, "traffic[0].start"),
    ({"wind": 3}, "wind"),
    ({"model": "six-dof"}, "model"),
    ({"model": ["rigid-body"]}, "model"),
])
def test_scenario_errors_name_the_file_and_key(doc: dict, key: str) -> None:
    with pytest.raises(InputError) as e:
        parse_scenario(doc, "s.yaml")
    assert "s.yaml" in str(e.value) and key in str(e.value)


def test_message_interval_is_settable_in_simulated_time() -> None:
    b = booted()
    assert b.command(511, 33.0, 200_000.0) == 0  # GLOBAL_POSITION_INT at 5 Hz
    b.inbox.clear()
    b.advance(10.0)
    assert 49 <= sum(m.get_type() == "GLOBAL_POSITION_INT" for m in b.inbox) <= 51
    assert b.command(511, 33.0, -1.0) == 0
    b.inbox.clear()
    b.advance(5.0)
    assert not any(m.get_type() == "GLOBAL_POSITION_INT" for m in b.inbox)
    assert b.command(511, 33.0, 0.0) == 0  # back to the default 10 Hz
    b.inbox.clear()
    b.advance(10.0)
    assert 99 <= sum(m.get_type() == "GLOBAL_POSITION_INT" for m in b.inbox) <= 101
    assert b.command(511, 999.0, 0.0) == mavlink.MAV_RESULT_UNSUPPORTED


def test_set_mode_loiter_circles_where_it_is_then_rtl_goes_home() -> None:
    b = booted()
    assert b.run(Upload(demo_mission())).ok
    b.command(400, 1.0)
    b.send(b.gcs.set_mode_encode(1, 1, Mode.AUTO))
    b.advance(60.0)
    assert b.v.mode == Mode.AUTO
    here = b.v.position()[1]
    b.send(b.gcs.set_mode_encode(1, 1, Mode.LOITER))
    far = 0.0
    for _ in range(90):
        b.advance(1.0)
        far = max(far, math.dist(b.v.position()[1][:2], here[:2]))
    assert b.v.mode == Mode.LOITER and far < 250.0
    assert b.command(176, 1.0, Mode.RTL) == 0
    for _ in range(120):
        b.advance(1.0)
    e, n, u = b.v.position()[1]
    assert math.hypot(e, n) < 200.0 and abs(u - 100.0) < 10.0  # ALT_HOLD_RTL 100 m


def test_scenario_mission_is_stored_at_boot(tmp_path: Path) -> None:
    from companion.mission.formats import write_plan
    from companion.mission.model import MissionSet
    from companion.sim.scenario import load_scenario

    write_plan(MissionSet(demo_mission()), tmp_path / "m.plan")
    (tmp_path / "s.yaml").write_text("mission: m.plan\n")
    b = booted()
    b.v = SimVehicle(load_scenario(tmp_path / "s.yaml"))
    b.advance(3.0)
    down = b.run(Download())
    assert down.ok and len(down.mission) == len(demo_mission())
    assert [(it.command, it.x, it.y, it.z) for it in list(down.mission)[1:]] == \
        [(it.command, it.x, it.y, it.z) for it in list(demo_mission())[1:]]


def test_flies_a_loiter_turns_by_the_circle_controller_then_goes_on() -> None:
    b = booted()
    wps = waypoints(3)
    loiter = MissionItem(2, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_LOITER_TURNS, param1=1.0,
                         param3=-120.0, param4=1.0, x=wps[1].x, y=wps[1].y, z=wps[1].z)
    assert b.run(Upload(mission_of([wps[0], loiter, wps[2]]))).ok
    assert b.command(400, 1.0) == 0 and b.command(176, 1.0, Mode.AUTO) == 0
    at_loiter = []
    for _ in range(600):
        b.advance(1.0)
        f = b.v.flight
        if b.v.mission.current_seq == 2 and f is not None:
            at_loiter.append(f.state)
        if b.v.mode == Mode.RTL:
            break
    reached = [m.seq for m in b.inbox if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1, 2, 3]  # the loiter is flown, not the end of the mission
    # a whole counter-clockwise turn (about a minute at 22 m/s on a 120 m circle)
    assert len(at_loiter) > 30
    turned = sum(math.remainder(b2.heading_rad - a.heading_rad, 2 * math.pi)
                 for a, b2 in zip(at_loiter, at_loiter[1:]))
    assert turned < -2 * math.pi * 0.9
