"""`companion replay FILE.tlog --replanner`: the traffic replanner's decisions from a log, the
same every time, and none where the traffic stays clear."""

import json
import math
import struct

from companion.cli import main
from companion.geometry.geodesy import LocalFrame
from companion.link.codec import mavlink  # MAVLink 2, as companion speaks it
from companion.planning.combined import plan
from companion.planning.encounters import TRACKING_WAYPOINTS
from companion.planning.vehicle import Vehicle

HOME = LocalFrame(-35.363262, 149.165237, 584.0)
V = 22.0
EPOCH_US = 1_767_225_600_000_000


def _write_tlog(path, intruder):
    """A log of a vehicle flying the Tracking mission from arc length 2300 m at 1 Hz, with
    the mission's download and, if given, one ADS-B target's reports."""
    base = plan(TRACKING_WAYPOINTS, Vehicle(V, 1.0 / math.cos(math.radians(45.0))), 40.0)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out = bytearray()

    def put(t_s, msg):
        out.extend(struct.pack(">Q", EPOCH_US + round(t_s * 1e6)) + msg.pack(mav))

    put(0.0, mav.heartbeat_encode(1, 3, 0, 10, 4))  # fixed wing, ArduPilot, AUTO
    put(0.0, mav.home_position_encode(round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7),
                                      round(HOME.alt_m * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
    items = [(0.0, 0.0, 0.0)] + list(TRACKING_WAYPOINTS)
    put(0.1, mav.mission_count_encode(255, 190, len(items), 0))
    for seq, p in enumerate(items):
        lat, lon, _ = HOME.to_geodetic(p)
        put(0.2, mav.mission_item_int_encode(255, 190, seq, 6 if seq else 0, 16, 0, 1, 0, 0, 0,
                                             0, round(lat * 1e7), round(lon * 1e7), p[2], 0))
    for k in range(1, 60):
        t = float(k)
        lat, lon, alt = HOME.to_geodetic(base.path.point_at(2300.0 + V * t))
        put(t, mav.global_position_int_encode(k * 1000, round(lat * 1e7), round(lon * 1e7),
                                              round(alt * 1000),
                                              round((alt - HOME.alt_m) * 1000), 0, 0, 0, 0))
        if intruder is not None:
            (p0, v) = intruder
            q = tuple(p0[c] + v[c] * t for c in range(3))
            qlat, qlon, qalt = HOME.to_geodetic(q)
            put(t + 0.5, mav.adsb_vehicle_encode(
                0xC0FFEE, round(qlat * 1e7), round(qlon * 1e7), 1, round(qalt * 1000),
                round(math.degrees(math.atan2(v[0], v[1])) % 360.0 * 100) % 36000,
                round(math.hypot(v[0], v[1]) * 100), round(v[2] * 100), b"INTRUDR", 1, 1,
                0x1F, 1200))
    path.write_bytes(bytes(out))
    return base


def _head_on(base, meet_s=40.0, speed=30.0):
    p = base.path.point_at(2300.0 + V * meet_s)
    tx, ty, _ = base.path.tangent_at(2300.0 + V * meet_s)
    return ((p[0] + tx * speed * meet_s, p[1] + ty * speed * meet_s, p[2]),
            (-tx * speed, -ty * speed, 0.0))


def _replay(capsys, path):
    assert main(["replay", str(path), "--replanner", "--json"]) == 0
    return json.loads(capsys.readouterr().out)["replanner"]


def test_replay_makes_the_replanners_decisions_from_the_log_the_same_each_time(tmp_path,
                                                                                capsys):
    base = plan(TRACKING_WAYPOINTS, Vehicle(V, 1.0 / math.cos(math.radians(45.0))), 40.0)
    log = tmp_path / "encounter.tlog"
    _write_tlog(log, _head_on(base))
    first = _replay(capsys, log)
    assert [d["kind"] for d in first] == ["replan"]
    assert first[0]["text"].startswith("traffic C0FFEE conflict in ")
    # acted on ahead of the meeting at 40 s: dead ahead, so once it is due within 35 s
    assert 0.0 < first[0]["t_s"] < 40.0
    assert _replay(capsys, log) == first


def test_replay_of_clear_traffic_or_none_decides_nothing(tmp_path, capsys):
    far = ((6000.0, 6000.0, 300.0), (15.0, 15.0, 0.0))
    for name, intruder in (("clear.tlog", far), ("quiet.tlog", None)):
        log = tmp_path / name
        _write_tlog(log, intruder)
        assert _replay(capsys, log) == []
