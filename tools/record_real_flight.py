"""Fly a mission on a real ArduPlane SITL with its roll loop logged, and keep the flight as
test data: ``tests/data/real-instrumented/NAME.csv.gz`` and ``NAME.json`` (README there).

Run (an ``arduplane`` SITL binary the user built; nothing of ArduPilot is in this repository):

  ARDUPILOT_SITL=.../arduplane PYTHONPATH=. nice -n 10 python tools/record_real_flight.py \\
      fly NAME MISSION [--param NAME=VALUE ...] [--sync SENSOR_RANGE_M] [--keep DIR] [--fast]
      [--out DIR]
  PYTHONPATH=. python tools/record_real_flight.py digest STATION.tlog NAME [--sync SYNC.json]
  PYTHONPATH=. python tools/record_real_flight.py mission FLIGHT OUT.waypoints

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
demand, as last reported). The JSON has the parameters the vehicle answered (of those the
models use: :func:`_kept`), the stored mission from the first item after the takeoff
(``[command, p1, p2, p3, p4, east, north, up]``, seqs from ``first_seq``), and for a synced
flight sync's plan (``path``, ``waypoints``).

``--fast`` also logs the pitch loop at the most the SITL sends (40 Hz: ArduPlane refuses a
message interval under 25 ms at its 50 Hz loop; :data:`FAST_MESSAGES`), sets ``GCS_PID_MASK`` 3
(PID_TUNING of the roll and pitch loops, telemetry only), reads the vehicle's whole parameter
list and keeps what the models use (:data:`FAST_PARAM_PREFIXES`; the whole list goes to
``--keep``'s ``params.json``). The digest of a tlog with ATTITUDE at 40 Hz also writes
``NAME.fast.csv.gz``, one row per ATTITUDE (:data:`FAST_COLUMNS`, README there), and the
JSON's ``fast`` (its columns, rows and the rate each message came at). ``mission`` writes a
calibration flight's stored mission (``tests/data/arduplane_sitl_flights.json``) as a file to
fly again; it refuses the held-out flights.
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
#: ``--fast``: the messages raised to 40 Hz by MAV_CMD_SET_MESSAGE_INTERVAL, the most ArduPlane
#: sends (it refuses an interval under 1.25 main-loop periods, 25 ms at its 50 Hz): ATTITUDE,
#: SERVO_OUTPUT_RAW, NAV_CONTROLLER_OUTPUT, VFR_HUD,
#: RAW_IMU, SCALED_IMU, HIGHRES_IMU, AOA_SSA, PID_TUNING (with GCS_PID_MASK 3: roll, pitch),
#: SIMSTATE (the simulator's own state); GLOBAL_POSITION_INT stays at 20 Hz (``NAME.csv.gz``)
FAST_MESSAGES = {30: 40.0, 36: 40.0, 62: 40.0, 74: 40.0, 27: 40.0, 26: 40.0, 105: 40.0,
                 11020: 40.0, 194: 40.0, 164: 40.0}
#: ``--fast``: parameters kept from the vehicle's whole list, by prefix (the roll, pitch and
#: yaw loops, TECS, L1, throttle, airspeed, limits, the four surfaces' outputs, the simulator)
FAST_PARAM_PREFIXES = (
    "PTCH2SRV_", "PTCH_RATE_", "PTCH_LIM_", "PTCH_TRIM_", "RLL_RATE_", "RLL2SRV_", "ROLL_LIMIT",
    "KFF_", "YAW2SRV_", "YAW_RATE_", "TECS_", "NAVL1_", "SCALING_SPEED", "THR_", "TRIM_",
    "AIRSPEED_", "ARSPD_", "WP_", "STAB_PITCH_DOWN", "GCS_PID_MASK", "SCHED_LOOP_RATE", "TKOFF_",
    "FLIGHT_OPTIONS", "MIXING_", "ALT_", "LIM_", "PTCH_FF", "RUDD_DT_GAIN",
    *(f"SERVO{i}_{k}" for i in (1, 2, 3, 4)
      for k in ("FUNCTION", "MIN", "MAX", "TRIM", "REVERSED")),
    "SIM_SPEEDUP", "SIM_RATE_HZ", "SIM_WIND_", "SIM_SERVO_", "SIM_ENGINE_", "SIM_ARSPD_",
    "SIM_DRIFT_", "SIM_IMU_", "SIM_ACC1_", "SIM_GYR1_", "SIM_ACC_TRIM_", "SIM_LOOP_DELAY",
    "SIM_TIME_JITTER")
#: ``NAME.fast.csv.gz`` (``--fast`` flights): one row per ATTITUDE (40 Hz)
FAST_COLUMNS = ("t_ms", "roll", "pitch", "yaw", "p", "q", "r", "nav_roll", "nav_pitch", "ail",
                "ele", "thr_pwm", "rud", "ax", "ay", "az", "nz", "nz_sim", "aspd", "gspd", "thr",
                "climb", "u", "seq", "aoa", "ssa", "pq_des", "pq_ff", "pq_p", "pq_i", "pq_d",
                "pp_des", "pp_ff", "pp_p", "pp_i", "pp_d")
#: decimals kept per column of :data:`FAST_COLUMNS` after ``t_ms`` (what the source resolves)
FAST_DECIMALS = (2, 2, 2, 2, 2, 2, 2, 2, 0, 0, 0, 0, 3, 3, 3, 3, 3, 2, 2, 0, 2, 2, 0, 2, 2,
                 2, 4, 4, 4, 4, 2, 4, 4, 4, 4)
G_MPS2 = 9.80665
#: ``NAME.tecs.csv.gz`` (``--fast`` flights): AP_TECS's own log, from the SITL's dataflash log
#: (``logs/*.BIN`` in its directory; TECS, TEC2, TEC3, TEC4 at 10 Hz, same clock): per message,
#: the log's fields, named ``MSG_field`` (README)
TECS_LOG = {"TECS": ("h", "dh", "hin", "hdem", "dhdem", "spdem", "sp", "dsp", "th", "ph", "pmin",
                     "pmax", "dspdem", "f"),
            "TEC2": ("PEW", "KEW", "EBD", "EBE", "EBDD", "EBDE", "EBDDT", "Imin", "Imax", "I",
                     "KI", "tmin", "tmax"),
            "TEC3": ("KED", "PED", "KEDD", "PEDD", "TEE", "TEDE", "FFT", "Imin", "Imax", "I",
                     "Emin", "Emax"),
            "TEC4": ("P", "K", "Pdem", "Kdem")}
TECS_COLUMNS = ("t_ms", *(f"{m}_{k}" for m, ks in TECS_LOG.items() for k in ks))


def _messages(tlog: Path):
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog), robust_parsing=True)
    while True:
        m = log.recv_msg()
        if m is None:
            return
        if m.get_type() != "BAD_DATA" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
            yield m


def _kept(param: str) -> bool:
    """Whether a parameter the tlog holds goes into the flight's JSON."""
    return param in GUIDANCE_PARAMETERS["ardupilot"] or param in ROLL_LOOP or \
        param.startswith(FAST_PARAM_PREFIXES)


def calibration_mission(flight: str, out: Path) -> Path:
    """The stored mission of a calibration flight of ``tests/data/arduplane_sitl_flights.json``
    as a ``.waypoints`` file to fly again: home, ``NAV_TAKEOFF`` to 100 m (params 0, as the
    team's tracking flights), the stored items from the lead-in on (seqs from ``first_seq``;
    the place in the exact ENU frame about home the digest converted it with, the height as
    the plan's, above home), RTL.
    A held-out flight's mission is refused: held-out flights are never re-flown to fit on."""
    from companion.mission.formats import write_waypoints
    from companion.mission.model import Frame, Mission
    from tests.test_sim_calibration import HELD_OUT

    if flight in HELD_OUT:
        raise SystemExit(f"{flight} is held out of the calibration: its mission is not re-flown")
    doc = json.loads((REPO / "tests" / "data" / "arduplane_sitl_flights.json").read_text())
    f = doc["flights"][flight]
    home = Home(*doc["home"])
    rel = int(Frame.GLOBAL_RELATIVE_ALT_INT)
    lat, lon, _ = home.to_global((0.0, 0.0, 0.0), rel)
    items = [MissionItem(0, 0, int(Cmd.NAV_WAYPOINT), 0, 1, 0, 0, 0, 0, lat, lon,
                         home.alt_amsl_m),
             MissionItem(1, rel, int(Cmd.NAV_TAKEOFF), 0, 1, 0, 0, 0, 0, lat, lon, 100.0)]
    assert f["first_seq"] == len(items), f"{flight}: first_seq {f['first_seq']}"
    for cmd, p1, p2, p3, p4, e, n, u in f["items"]:
        x, y, _ = home.to_global((e, n, u), rel)  # the height as the plan's: above home
        items.append(MissionItem(len(items), rel, int(cmd), 0, 1, p1, p2, p3, p4, x, y, u))
    items.append(MissionItem(len(items), rel, int(Cmd.NAV_RETURN_TO_LAUNCH), 0, 1, 0, 0, 0, 0,
                             0, 0, 0.0))
    return write_waypoints(Mission.of(items), out)


def _stored_mission(tlog: Path) -> list[MissionItem]:
    """The last mission read back from the vehicle in the tlog (MISSION_ITEM_INTs it sent)."""
    from companion.link.flight_log import read_tlog

    return list(read_tlog(tlog).mission)


def _fast_record(m, t: str, t_last: int, fast: dict[str, list]) -> None:
    """The ``--fast`` messages of one tlog message into ``fast`` (per kind, rows of
    (time ms, values...)); the time is the message's own where it has one."""
    if t == "SERVO_OUTPUT_RAW":
        fast["servo"].append((m.time_usec / 1000.0, m.servo1_raw, m.servo2_raw, m.servo3_raw,
                              m.servo4_raw))
    elif t in ("RAW_IMU", "SCALED_IMU", "HIGHRES_IMU"):
        k = 1.0 if t == "HIGHRES_IMU" else G_MPS2 / 1000.0  # m/s², else mg
        tm = m.time_usec / 1000.0 if hasattr(m, "time_usec") else float(m.time_boot_ms)
        fast[t].append((tm, m.xacc * k, m.yacc * k, m.zacc * k))
    elif t == "AOA_SSA":
        fast["aoa"].append((m.time_usec / 1000.0, m.AOA, m.SSA))
    elif t == "PID_TUNING" and m.axis in (1, 2):
        fast[f"pid{m.axis}"].append((t_last, m.desired, m.FF, m.P, m.I, m.D))  # achieved: p, q
    elif t == "SIMSTATE":
        fast["sim"].append((t_last, -m.zacc / G_MPS2))


def _held(table: list, t: np.ndarray, cols: int) -> np.ndarray:
    """Per time of ``t``, the columns 1..``cols`` of the last row of ``table`` at or before
    it (NaN before the first, or when there is none)."""
    out = np.full((len(t), cols), np.nan)
    if table:
        a = np.array(table, dtype=float)
        a = a[np.argsort(a[:, 0], kind="stable")]
        k = np.searchsorted(a[:, 0], t, side="right") - 1
        ok = k >= 0
        out[ok] = a[k[ok], 1:cols + 1]
    return out


def _fast_rows(att: list, nav: list, hud: list, pos: list, fast: dict[str, list],
               t0: float, t1: float) -> list[tuple]:
    """The rows of ``NAME.fast.csv.gz`` (:data:`FAST_COLUMNS`): one per ATTITUDE between the
    digest's first and last row; held values, the IMU's interpolated."""
    a = np.array([r for r in att if t0 <= r[0] <= t1], dtype=float)
    t = a[:, 0]
    imu_kind = next((k for k in ("RAW_IMU", "HIGHRES_IMU", "SCALED_IMU") if fast[k]), None)
    if imu_kind is None:
        acc = np.full((len(t), 3), np.nan)
    else:
        im = np.array(fast[imu_kind], dtype=float)
        im = im[np.argsort(im[:, 0], kind="stable")]
        acc = np.column_stack([np.interp(t, im[:, 0], im[:, c]) for c in (1, 2, 3)])
    nv = _held([(r[0], r[1], r[3]) for r in nav], t, 2)
    hd = _held([(r[0], r[1], r[2], r[3], r[4]) for r in hud], t, 4)
    ps = np.array([(r[0], r[3], r[7]) for r in pos], dtype=float)
    up = np.interp(t, ps[:, 0], ps[:, 1])
    seq = _held([(r[0], r[7]) for r in pos], t, 1)[:, 0]
    sv = _held(fast["servo"], t, 4)
    aoa = _held(fast["aoa"], t, 2)
    pq, pp = _held(fast["pid2"], t, 5), _held(fast["pid1"], t, 5)
    sim = _held(fast["sim"], t, 1)[:, 0]
    rows = []
    for i in range(len(t)):
        vals = [*a[i, 1:7], *nv[i], *sv[i], *acc[i], -acc[i, 2] / G_MPS2, sim[i], hd[i, 0],
                hd[i, 1], hd[i, 2], hd[i, 3], up[i], seq[i], *aoa[i], *pq[i], *pp[i]]
        rows.append((int(t[i]), *(f"{v:.{d}f}" if np.isfinite(v) else ""
                                  for v, d in zip(vals, FAST_DECIMALS, strict=True))))
    return rows


def tecs_digest(bin_log: Path, t0_ms: float, t1_ms: float) -> list[tuple]:
    """The rows of ``NAME.tecs.csv.gz`` (:data:`TECS_COLUMNS`): one per TECS message of the
    dataflash log between ``t0_ms`` and ``t1_ms``, each other message's fields as last logged
    (TEC2 to TEC4 are written with TECS, TEC4 in another update: at most one period apart)."""
    from pymavlink import DFReader

    log = DFReader.DFReader_binary(str(bin_log))
    last: dict[str, tuple] = {}
    rows = []
    while True:
        m = log.recv_match(type=list(TECS_LOG))
        if m is None:
            return rows
        t = m.get_type()
        last[t] = tuple(float(getattr(m, k)) for k in TECS_LOG[t])
        t_ms = m.TimeUS / 1000.0
        if t == "TECS" and t0_ms <= t_ms <= t1_ms and len(last) == len(TECS_LOG):
            rows.append((int(round(t_ms)), *(f"{v:.5g}" for k in TECS_LOG for v in last[k])))


def digest(tlog: Path, name: str, params: dict[str, float], sync_doc: dict | None,
           out_dir: Path = OUT, bin_log: Path | None = None) -> Path:
    pos, att, nav, hud = [], [], [], []
    fast: dict[str, list] = {k: [] for k in ("servo", "RAW_IMU", "SCALED_IMU", "HIGHRES_IMU",
                                              "aoa", "pid1", "pid2", "sim")}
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
                        np.degrees(m.yaw), np.degrees(m.rollspeed), np.degrees(m.pitchspeed),
                        np.degrees(m.yawspeed)))
        elif t == "NAV_CONTROLLER_OUTPUT":
            nav.append((t_last, m.nav_roll, m.xtrack_error, m.nav_pitch))
        elif t == "VFR_HUD":
            hud.append((t_last, m.airspeed, m.groundspeed, m.throttle, m.climb))
        elif t == "MISSION_CURRENT":
            seq = m.seq
        elif t == "PARAM_VALUE" and _kept(m.param_id):
            params.setdefault(m.param_id, float(m.param_value))
        else:
            _fast_record(m, t, t_last, fast)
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
    csv_path = out_dir / f"{name}.csv.gz"
    _write_csv(csv_path, COLUMNS, rows)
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
    dt = np.diff([r[0] for r in att])
    if len(dt) and float(np.median(dt[dt > 0])) <= 30.0:  # ATTITUDE at 40 Hz: a --fast flight
        fast_rows = _fast_rows(att, nav, hud, pos, fast, rows[0][0], rows[-1][0])
        _write_csv(out_dir / f"{name}.fast.csv.gz", FAST_COLUMNS, fast_rows)
        t0, t1 = fast_rows[0][0], fast_rows[-1][0]
        span = max(t1 - t0, 1) / 1000.0
        doc["fast"] = {"columns": list(FAST_COLUMNS), "rows": len(fast_rows),
                       "rate_hz": {k: round(sum(t0 <= r[0] <= t1 for r in v) / span, 1)
                                   for k, v in (("ATTITUDE", att), ("NAV_CONTROLLER_OUTPUT", nav),
                                                ("VFR_HUD", hud), *fast.items())}}
        print(f"{name}.fast.csv.gz: {len(fast_rows)} rows; per second: {doc['fast']['rate_hz']}")
    if bin_log is not None:
        tecs_rows = tecs_digest(bin_log, rows[0][0], rows[-1][0])
        _write_csv(out_dir / f"{name}.tecs.csv.gz", TECS_COLUMNS, tecs_rows)
        doc["tecs"] = {"columns": list(TECS_COLUMNS), "rows": len(tecs_rows)}
        print(f"{name}.tecs.csv.gz: {len(tecs_rows)} rows")
    (out_dir / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"{csv_path}: {len(rows)} rows, t {rows[0][0] / 1000:.1f}–{rows[-1][0] / 1000:.1f} s, "
          f"{len(items)} items from seq {first}")
    return csv_path


def _write_csv(path: Path, columns: tuple[str, ...], rows: list) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows(rows)
    with gzip.GzipFile(path, "wb", mtime=0) as fh:
        fh.write(buf.getvalue().encode())


def fly(name: str, mission_path: Path, params: dict[str, float], sync_range: float | None,
        keep: Path | None, fast: bool = False, out_dir: Path = OUT) -> None:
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
        if fast:  # PID_TUNING of the roll and pitch loops, then every message at 40 Hz
            params = {"GCS_PID_MASK": 3.0, **params}
        for k, v in params.items():
            station.set_param(k, v)
        if fast:
            refused = {k: v for k, v in station.set_message_rates(FAST_MESSAGES).items() if v}
            print(f"message rates set; refused or unanswered: {refused}")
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
        if fast:
            every = station.read_all_params()
            (work / "params.json").write_text(json.dumps(every, indent=1, sort_keys=True))
            got.update({k: v for k, v in every.items() if k.startswith(FAST_PARAM_PREFIXES)})
        t0 = time.monotonic()
        station.arm_and_auto()
        assert station.poll(900.0, lambda o: last in o.reached and o.mode == RTL), \
            f"not flown to the end: reached {station.reached}"
        print(f"flown in {time.monotonic() - t0:.0f} s wall")
        station.close()
    finally:
        sitl.stop()
    logs = sorted((work / "sitl" / "logs").glob("*.BIN"))
    digest(work / "station.tlog", name, {**got, **params}, doc, out_dir,
           logs[-1] if fast and logs else None)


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
    f.add_argument("--out", type=Path, default=OUT, help=f"where the digest goes ({OUT})")
    f.add_argument("--fast", action="store_true",
                   help="also log the pitch loop at 40 Hz (NAME.fast.csv.gz) and keep every "
                        "parameter the models use")
    c = sub.add_parser("mission", help="a calibration flight's stored mission as a file")
    c.add_argument("flight")
    c.add_argument("out", type=Path)
    d = sub.add_parser("digest")
    d.add_argument("tlog", type=Path)
    d.add_argument("name")
    d.add_argument("--sync", type=Path, default=None)
    d.add_argument("--bin", type=Path, default=None,
                   help="the SITL's dataflash log of the flight: also NAME.tecs.csv.gz")
    a = ap.parse_args(argv)
    if a.what == "fly":
        fly(a.name, a.mission, dict(a.param), a.sync, a.keep, a.fast, a.out)
    elif a.what == "mission":
        print(calibration_mission(a.flight, a.out))
    else:
        doc = json.loads(a.sync.read_text()) if a.sync else None
        digest(a.tlog, a.name, {}, doc, bin_log=a.bin)


if __name__ == "__main__":
    sys.exit(main())
