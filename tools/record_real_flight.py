"""Fly a mission on a real ArduPlane SITL with its roll loop logged, and keep the flight as
test data: ``tests/data/real-instrumented/NAME.csv.gz`` and ``NAME.json`` (README there).

Run (an ``arduplane`` SITL binary the user built; nothing of ArduPilot is in this repository):

  ARDUPILOT_SITL=.../arduplane PYTHONPATH=. nice -n 10 python tools/record_real_flight.py \\
      fly NAME MISSION [--param NAME=VALUE ...] [--sync SENSOR_RANGE_M] [--keep DIR]
  PYTHONPATH=. python tools/record_real_flight.py digest STATION.tlog NAME [--sync SYNC.json]

``fly`` boots the SITL (``plane`` model, its defaults, CMAC, speedup 10: ``sitl_tests/real``'s
own :func:`~sitl_tests.real.ardupilot.start_sitl`), sets the parameters given, uploads
``MISSION`` (any file ``companion`` reads) with the test tier's own ground station, optionally
runs ``companion sync --sensor-range R`` on it, arms, flies AUTO to the mission's RTL while the
station records a tlog with ATTITUDE and GLOBAL_POSITION_INT at 20 Hz, NAV_CONTROLLER_OUTPUT and
VFR_HUD at 10 Hz; then digests it. ``digest`` does the second half on a tlog (e.g. one the real
tier's flying scenarios left in ``sitl_tests/artifacts/``).

The digest (simulated time, from the autopilot's ``time_boot_ms``), one row per
GLOBAL_POSITION_INT after the takeoff's climb through 50 m: ``t_ms``, ENU position ``e n u`` (m
about home, the simulated vehicle's flat-earth conversion), ground velocity ``ve vn vu`` (m/s),
``roll pitch yaw`` (deg, interpolated to the row's time) and ``p`` (roll rate, deg/s),
``nav_roll`` (deg, the L1/loiter controller's roll demand, as last reported), ``xtrack`` (m,
NAV_CONTROLLER_OUTPUT.xtrack_error), ``aspd gspd`` (m/s, VFR_HUD), ``thr`` (%), ``seq`` (the
current mission item), ``q`` (body pitch rate, deg/s) and ``nav_pitch`` (deg, TECS's pitch
demand, as last reported). The JSON has the parameters the vehicle answered, the stored mission from
the first item after the takeoff (``[command, p1, p2, p3, p4, east, north, up]``, seqs from
``first_seq``), and for a synced flight sync's plan (``path``, ``waypoints``).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from companion.autopilot.parameters import GUIDANCE_PARAMETERS
from companion.mission.convert import Home
from companion.mission.formats import read_file
from companion.mission.model import Cmd, MissionItem

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "tests" / "data" / "real-instrumented"
#: parameters kept with each flight besides sync's guidance parameters (the roll loop)
ROLL_LOOP = ("RLL_RATE_P", "RLL_RATE_I", "RLL_RATE_D", "RLL_RATE_FF", "KFF_RDDRMIX",
             "PTCH2SRV_RLL", "PTCH2SRV_TCONST", "TECS_PTCH_DAMP", "TECS_INTEG_GAIN",
             "TECS_RLL2THR", "TRIM_THROTTLE")
COLUMNS = ("t_ms", "e", "n", "u", "ve", "vn", "vu", "roll", "pitch", "yaw", "p", "nav_roll",
           "xtrack", "aspd", "gspd", "thr", "seq", "q", "nav_pitch")


def _messages(tlog: Path):
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog), robust_parsing=True)
    while True:
        m = log.recv_msg()
        if m is None:
            return
        if m.get_type() != "BAD_DATA" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
            yield m


def _stored_mission(tlog: Path) -> list[MissionItem]:
    """The last mission read back from the vehicle in the tlog (MISSION_ITEM_INTs it sent)."""
    from companion.link.flight_log import read_tlog

    return list(read_tlog(tlog).mission)


def digest(tlog: Path, name: str, params: dict[str, float], sync_doc: dict | None,
           out_dir: Path = OUT) -> Path:
    pos, att, nav, hud = [], [], [], []
    seq, t_last = -1, 0
    for m in _messages(tlog):
        t = m.get_type()
        if hasattr(m, "time_boot_ms"):
            t_last = m.time_boot_ms
        if t == "GLOBAL_POSITION_INT":
            pos.append((m.time_boot_ms, m.lat, m.lon, m.relative_alt / 1000.0, m.vx / 100.0,
                        m.vy / 100.0, -m.vz / 100.0, seq))
        elif t == "ATTITUDE":
            att.append((m.time_boot_ms, np.degrees(m.roll), np.degrees(m.pitch),
                        np.degrees(m.yaw), np.degrees(m.rollspeed), np.degrees(m.pitchspeed)))
        elif t == "NAV_CONTROLLER_OUTPUT":
            nav.append((t_last, m.nav_roll, m.xtrack_error, m.nav_pitch))
        elif t == "VFR_HUD":
            hud.append((t_last, m.airspeed, m.groundspeed, m.throttle))
        elif t == "MISSION_CURRENT":
            seq = m.seq
        elif t == "PARAM_VALUE":
            params.setdefault(m.param_id, float(m.param_value))
    mission = _stored_mission(tlog)
    home = Home.of(mission[0])
    takeoff = next((i for i, it in enumerate(mission) if it.command == Cmd.NAV_TAKEOFF), 0)
    first = takeoff + 1
    nan = float("nan")
    a = np.array(att)
    nv = np.array(nav) if nav else np.array([[0.0, nan, nan, nan]])
    h = np.array(hud) if hud else np.array([[0.0, nan, nan, 0.0]])
    rows = []
    climbed = False
    for t_ms, lat, lon, up, vn, ve, vu, s in pos:
        climbed = climbed or up > 50.0
        if not climbed or s < first:
            continue
        e, n, _ = home.frame.to_local(lat * 1e-7, lon * 1e-7, home.alt_amsl_m)
        k = max(0, int(np.searchsorted(nv[:, 0], t_ms, side="right")) - 1)
        j = max(0, int(np.searchsorted(h[:, 0], t_ms, side="right")) - 1)
        roll, pitch, p, q = (float(np.interp(t_ms, a[:, 0], a[:, c])) for c in (1, 2, 4, 5))
        yaw = float(np.degrees(np.angle(np.interp(t_ms, a[:, 0], np.cos(np.radians(a[:, 3])))
                                        + 1j * np.interp(t_ms, a[:, 0],
                                                         np.sin(np.radians(a[:, 3]))))))
        rows.append((t_ms, round(e, 2), round(n, 2), round(up, 2), ve, vn, vu, round(roll, 2),
                     round(pitch, 2), round(yaw, 2), round(p, 2), float(nv[k, 1]),
                     round(float(nv[k, 2]), 2), round(float(h[j, 1]), 2),
                     round(float(h[j, 2]), 2), int(h[j, 3]), s, round(q, 2), float(nv[k, 3])))
    out_dir.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    w.writerows(rows)
    csv_path = out_dir / f"{name}.csv.gz"
    with gzip.GzipFile(csv_path, "wb", mtime=0) as fh:
        fh.write(buf.getvalue().encode())
    items = []
    for it in mission[first:]:
        if it.command == Cmd.NAV_RETURN_TO_LAUNCH:
            break
        items.append([int(it.command), it.param1, it.param2, it.param3, it.param4,
                      *(round(c, 3) for c in home.to_local(it))])
    doc = {"params": dict(sorted(params.items())), "first_seq": first, "items": items,
           "home": [home.lat_deg, home.lon_deg, home.alt_amsl_m]}
    if sync_doc is not None:
        doc["path"] = sync_doc["path"]
        doc["waypoints"] = sync_doc["waypoints"]
    (out_dir / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"{csv_path}: {len(rows)} rows, t {rows[0][0] / 1000:.1f}–{rows[-1][0] / 1000:.1f} s, "
          f"{len(items)} items from seq {first}")
    return csv_path


def fly(name: str, mission_path: Path, params: dict[str, float], sync_range: float | None,
        keep: Path | None) -> None:
    from sitl_tests.harness import run_companion
    from sitl_tests.real.ardupilot import RTL, Station, start_sitl

    work = keep or Path(tempfile.mkdtemp(prefix=f"flight-{name}-"))
    work.mkdir(parents=True, exist_ok=True)
    sitl = start_sitl(work)
    try:
        station = Station(sitl.url(1), tlog=work / "station.tlog")
        station.connect()
        for stream, hz in ((2, 10), (11, 10)):  # EXTENDED_STATUS (NAV_CONTROLLER_OUTPUT), VFR_HUD
            station.conn.mav.request_data_stream_send(1, 1, stream, hz, 1)
        for k, v in params.items():
            station.set_param(k, v)
        mission = read_file(mission_path).mission
        assert station.upload(mission) == 0, "the upload was refused"
        station.download()
        doc = None
        if sync_range is not None:
            done: list = []
            t = threading.Thread(target=lambda: done.append(run_companion(
                work, "sync", ["sync", "--connect", sitl.url(0), "--json", "--sensor-range",
                               str(sync_range), "--state-dir", str(work / "state")],
                timeout_s=300.0)))
            t.start()
            while t.is_alive():  # keep reading: the telemetry must not back up meanwhile
                station.poll(0.5, lambda o: False)
            res = done[0]
            assert res.returncode == 0, res.stderr
            doc = json.loads(res.stdout)
            (work / "sync.json").write_text(res.stdout)
            print(f"sync: {doc['prediction']['verdict']}")
        stored = station.download()
        last = max(it.seq for it in stored if it.command in (Cmd.NAV_WAYPOINT,
                                                              Cmd.NAV_LOITER_TURNS))
        for n in GUIDANCE_PARAMETERS["ardupilot"] + ROLL_LOOP:
            station.conn.mav.param_request_read_send(1, 1, n.encode(), -1)
            station.poll(0.2, lambda o: False)
        got = dict(station.params)
        t0 = time.monotonic()
        station.arm_and_auto()
        assert station.poll(900.0, lambda o: last in o.reached and o.mode == RTL), \
            f"not flown to the end: reached {station.reached}"
        print(f"flown in {time.monotonic() - t0:.0f} s wall")
        station.close()
    finally:
        sitl.stop()
    digest(work / "station.tlog", name, {**got, **params}, doc)


def _param(text: str) -> tuple[str, float]:
    k, _, v = text.partition("=")
    return k, float(v)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    f = sub.add_parser("fly")
    f.add_argument("name")
    f.add_argument("mission", type=Path)
    f.add_argument("--param", type=_param, action="append", default=[])
    f.add_argument("--sync", type=float, default=None)
    f.add_argument("--keep", type=Path, default=None)
    d = sub.add_parser("digest")
    d.add_argument("tlog", type=Path)
    d.add_argument("name")
    d.add_argument("--sync", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.what == "fly":
        fly(a.name, a.mission, dict(a.param), a.sync, a.keep)
    else:
        doc = json.loads(a.sync.read_text()) if a.sync else None
        digest(a.tlog, a.name, {}, doc)


if __name__ == "__main__":
    sys.exit(main())
