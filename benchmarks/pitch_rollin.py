"""The pitch side of steep roll-ins on the real flights logged at 40 Hz
(``tests/data/real-instrumented/``: ``test_real_instrumented.PITCH_FAST``, the
``NAME.fast.csv.gz`` and ``NAME.tecs.csv.gz`` logs; in no fit).

Prints:

- per steep roll-in (``|roll|`` through 10° and on to ``STEEP_DEG`` within 1.5 s; t = 0 at the
  10° crossing): its peaks (load factor, pitch rate, the nose above TECS's demand, elevator,
  throttle) and what the airspeed and height gained;
- per NAVL1_PERIOD, the mean time course over them of the fast log's quantities and of TECS's
  own;
- the pitch controller's rate demand (PID_TUNING) fitted as ``(nav_pitch − pitch)/TCONST +
  k·cosθ·(g/V)·tanφ·sinφ``: TCONST, k, residual; and the delay and lag of the logged pitch rate
  behind it;
- in steady banks, the turn rate and ``nz·cosφ`` over the coordinated turn's; and the course
  turned after the roll-ins against the coordinated turn's at the logged roll;
- for the recordings of a planned mission (``PLANNED``: the plan's ``path`` in their JSON), the
  model's flight of the stored mission from the logged start (``Airframe()``), measured as the
  calibration measures its flights (``tests/sitl_flights.measure``: every corner's closest
  approach, cross-track RMS from w1 to the last waypoint) against the real one's.

Run: PYTHONPATH=. nice python benchmarks/pitch_rollin.py     (prints numbers)
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from companion.autopilot.flight_model import AircraftState
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import fly_mission
from companion.autopilot.predict import between
from companion.geometry.tracking import TrackComparison, compare_track
from companion.mission.convert import Home
from companion.mission.formats import read_file
from companion.planning.atmosphere import G_MPS2, eas2tas
from tests import instrumented_flights as fl
from tests import sitl_flights as sf
from tests.test_real_instrumented import PITCH_FAST

#: recordings of a planned mission: the waypoints it was planned through (the mission file
#: ``companion plan`` smoothed, relative to the README's directory)
PLANNED = {"octo_d40_period7_pitch": "missions/octo.waypoints",
           "gamma_d40_period7_pitch": "missions/gamma.waypoints",
           "gamma_d80_period7_pitch": "missions/gamma.waypoints"}

STEEP_DEG = 55.0
#: the times after the 10° crossing the mean course is printed at (s)
OFFSETS_S = np.round(np.arange(-0.4, 3.01, 0.2), 2)
FAST = ("roll", "nav_roll", "nose", "nav_pitch", "q", "pq_des", "nz", "ele", "thr", "aspd",
        "climb", "aoa")
TECS = ("TECS_h-hdem", "TECS_dh", "TECS_ph", "TECS_th", "TECS_sp-spdem", "TEC2_EBDE",
        "TEC2_EBDDT", "TEC2_I", "TEC3_TEE", "TEC3_FFT")


def rollins(c: dict[str, np.ndarray]) -> list[float]:
    """Times (s) where ``|roll|`` crosses 10° upward and reaches ``STEEP_DEG`` within 1.5 s,
    at least 3 s apart."""
    t, a = c["t_ms"] / 1000.0, np.abs(c["roll"])
    out: list[float] = []
    for i in np.flatnonzero((a[:-1] < 10.0) & (a[1:] >= 10.0)) + 1:
        w = (t >= t[i]) & (t <= t[i] + 1.5)
        if a[w].max() >= STEEP_DEG and (not out or t[i] - out[-1] > 3.0):
            out.append(float(t[i]))
    return out


def _fast_series(c: dict[str, np.ndarray], k: str) -> np.ndarray:
    if k == "nose":
        return c["pitch"] - c["nav_pitch"]
    return np.abs(c[k]) if k in ("roll", "nav_roll") else c[k]


def _tecs_series(tc: dict[str, np.ndarray], k: str) -> np.ndarray:
    if "-" in k:
        a, b = k.split("-")
        return tc[a] - tc["TECS_" + b]
    return np.degrees(tc[k]) if k == "TECS_ph" else tc[k]


def rate_law(c: dict[str, np.ndarray]) -> tuple[float, float, float]:
    """Least squares of the logged rate demand on the angle error and the turn offset:
    (TCONST s, the offset's gain, residual RMS deg/s)."""
    bank = np.radians(np.clip(c["roll"], -80.0, 80.0))
    tas = c["aspd"] * np.array([eas2tas(fl.HOME_AMSL_M + u) for u in c["u"]])
    offset = np.cos(np.radians(c["pitch"])) * np.degrees(
        np.abs(G_MPS2 / np.maximum(tas, 10.0) * np.tan(bank) * np.sin(bank)))
    x = np.column_stack([c["nav_pitch"] - c["pitch"], offset])
    keep = np.abs(c["pq_des"]) < 85.0  # inside PTCH2SRV_RMAX
    coef = np.linalg.lstsq(x[keep], c["pq_des"][keep], rcond=None)[0]
    resid = x[keep] @ coef - c["pq_des"][keep]
    return 1.0 / coef[0], coef[1], float(np.sqrt(np.mean(resid ** 2)))


def rate_response(c: dict[str, np.ndarray], dt: float = 0.01) -> tuple[float, float, float]:
    """The logged pitch rate as the rate demand delayed and through a first-order lag, on a
    ``dt`` grid: (delay s, lag s, residual RMS deg/s) of the best pair."""
    t = c["t_ms"] / 1000.0
    tt = np.arange(t[0], t[-1], dt)
    want, q = np.interp(tt, t, c["pq_des"]), np.interp(tt, t, c["q"])
    best = (np.inf, 0.0, 0.0)
    for k in range(0, 30):
        x = np.r_[np.full(k, want[0]), want[:len(want) - k]]
        for lag in np.arange(0.02, 0.30, 0.01):
            a = 1.0 - np.exp(-dt / lag)
            y = lfilter([a], [1.0, a - 1.0], x, zi=[(1.0 - a) * q[0]])[0]
            e = float(np.sqrt(np.mean((y - q) ** 2)))
            if e < best[0]:
                best = (e, k * dt, float(lag))
    return best[1], best[2], best[0]


def steady_banks(c: dict[str, np.ndarray], lo: float, hi: float) -> tuple[int, float, float]:
    """In banks of ``lo``–``hi``° with |p| < 5°/s: (samples, median yaw rate over
    g·tanφ/V_tas, median nz·cosφ)."""
    t = c["t_ms"] / 1000.0
    tt = np.arange(t[0], t[-1], 0.025)
    yaw = np.interp(tt, t, np.unwrap(np.radians(c["yaw"])))
    rate = np.gradient(yaw, tt)
    roll = np.radians(np.interp(tt, t, c["roll"]))
    tas = np.interp(tt, t, c["aspd"]) * np.array(
        [eas2tas(fl.HOME_AMSL_M + u) for u in np.interp(tt, t, c["u"])])
    sel = (np.abs(np.degrees(roll)) > lo) & (np.abs(np.degrees(roll)) < hi) & \
        (np.abs(np.interp(tt, t, c["p"])) < 5.0)
    ratio = rate[sel] / (G_MPS2 * np.tan(roll[sel]) / tas[sel])
    nz = np.interp(tt, t, c["nz"])[sel] * np.cos(roll[sel])
    return int(sel.sum()), float(np.median(ratio)), float(np.median(nz))


def turned(f: fl.Flight, c: dict[str, np.ndarray], t0: float, spans_s: tuple[float, ...]
           ) -> tuple[np.ndarray, np.ndarray]:
    """After the roll-in at ``t0``: the course turned (deg, from the 20 Hz log's ground
    velocity) and the coordinated turn's at the logged roll and TAS (∫g·tanφ/V), at each span,
    signed toward the turn."""
    t = c["t_ms"] / 1000.0
    tt = t0 + np.arange(0.0, max(spans_s) + 1e-9, 0.05)
    sign = np.sign(np.interp(t0 + 0.5, t, c["roll"]))
    course = np.degrees(np.unwrap(np.arctan2(f.cols["ve"], f.cols["vn"])))
    real = sign * (np.interp(tt, f.t_s, course) - np.interp(t0, f.t_s, course))
    roll = np.radians(np.interp(tt, t, c["roll"]))
    tas = np.interp(tt, t, c["aspd"]) * np.array(
        [eas2tas(fl.HOME_AMSL_M + u) for u in np.interp(tt, t, c["u"])])
    rate = sign * np.degrees(G_MPS2 * np.tan(roll) / tas)
    coordinated = np.r_[0.0, np.cumsum((rate[1:] + rate[:-1]) / 2.0 * np.diff(tt))]
    k = [int(round(s / 0.05)) for s in spans_s]
    return real[k], coordinated[k]


TURN_SPANS_S = (1.0, 1.5, 2.0, 3.0)


class Pool:
    """The roll-ins of the flights at one NAVL1_PERIOD: their courses and turns."""

    def __init__(self) -> None:
        self.turns: list[tuple[np.ndarray, np.ndarray]] = []
        self.fast: dict[str, list[np.ndarray]] = {k: [] for k in FAST}
        self.tecs: dict[str, list[np.ndarray]] = {k: [] for k in TECS}

    def print(self, period: float) -> None:
        print(f"NAVL1_PERIOD {period:g}: mean over {len(self.turns)} steep roll-ins (nose: "
              "pitch − nav_pitch; TECS_ph in deg), t after the 10° crossing (s):")
        print(f"{'':14s}" + "".join(f"{o:7.1f}" for o in OFFSETS_S))
        for course in (self.fast, self.tecs):
            for k, rows in course.items():
                print(f"{k:14s}" + "".join(f"{v:7.1f}" if abs(v) < 1000 else f"{v:7.0f}"
                                           for v in np.mean(rows, axis=0)))
        real = np.mean([r for r, _ in self.turns], axis=0)
        coordinated = np.mean([c for _, c in self.turns], axis=0)
        spans = ", ".join(f"{s:.1f} s {r:.1f}° / {c:.1f}° ({r / c:.2f})"
                          for s, r, c in zip(TURN_SPANS_S, real, coordinated, strict=True))
        print(f"course turned after the 10° crossing, real / coordinated at the logged roll: "
              f"{spans}")


def planned_waypoints(path: str) -> list[tuple[float, float, float]]:
    """East and north (m about home) and the height above home of a mission file's items."""
    items = list(read_file(fl.DATA / path).mission)
    home = Home.of(items[0])
    return [(*home.east_north(it), float(it.z)) for it in items[1:]]


def calibration(name: str) -> tuple[TrackComparison, TrackComparison]:
    """The model's flight of the recording's stored mission from its logged start, and the
    real track, each measured against the plan's path (corners w2..w(n−1))."""
    f = fl.flight(name)
    c, meta = f.cols, f.meta
    k = int(np.flatnonzero(c["seq"] == meta["first_seq"])[0])
    start = AircraftState(t_s=c["t_ms"][k] / 1000.0, east_m=c["e"][k], north_m=c["n"][k],
                          up_m=c["u"][k], heading_rad=math.atan2(c["ve"][k], c["vn"][k]),
                          eas_mps=meta["params"]["AIRSPEED_CRUISE"],
                          climb_rate_mps=c["vu"][k], roll_rad=math.radians(c["roll"][k]))
    result = fly_mission(sf.mission_items(meta), start, ArduPlaneParams.from_autopilot(
        meta["params"]), None, seq_offset=meta["first_seq"], max_time_s=900.0)
    assert result.completed, f"{name}: the model did not fly the mission to its end"
    w = planned_waypoints(PLANNED[name])
    real = list(zip(c["e"], c["n"], c["u"], strict=True))
    model = [s.position for s in result.track]
    return tuple(compare_track(between(tr, w[0], w[-1]), meta["path"], w[1:-1])
                 for tr in (model, real))


def main() -> None:
    pools: dict[float, Pool] = {}
    for name in PITCH_FAST:
        f, c, tc = fl.flight(name), fl.fast(name), fl.tecs(name)
        pool = pools.setdefault(f.meta["params"]["NAVL1_PERIOD"], Pool())
        t, tt = c["t_ms"] / 1000.0, tc["t_ms"] / 1000.0
        events = rollins(c)
        tconst, gain, resid = rate_law(c)
        delay, lag, qres = rate_response(c)
        print(f"{name}: {len(events)} steep roll-ins; rate demand = error/{tconst:.3f} s + "
              f"{gain:.3f}·offset (residual {resid:.2f}°/s); q = demand {delay:.2f} s late "
              f"through a {lag:.2f} s lag (residual {qres:.1f}°/s, q sd {c['q'].std():.1f})")
        for lo, hi in ((25.0, 40.0), (55.0, 75.0)):
            n, ratio, nz = steady_banks(c, lo, hi)
            print(f"  steady banks {lo:.0f}–{hi:.0f}°: {n} samples, turn rate {ratio:.2f} of "
                  f"coordinated, nz·cosφ {nz:.2f}")
        print("      t0 seq |roll| nz max (at s)  q max  nose max (at s) ele max thr max "
              "Δaspd 2 s  Δu 3 s")
        for t0 in events:
            w = (t >= t0) & (t <= t0 + 2.5)
            nose = (c["pitch"] - c["nav_pitch"])[w]
            print(f"  {t0:6.1f} {int(np.interp(t0, t, c['seq'])):3d} "
                  f"{np.abs(c['roll'][w]).max():6.1f} {c['nz'][w].max():6.2f} "
                  f"({t[w][np.argmax(c['nz'][w])] - t0:4.2f}) {c['q'][w].max():6.1f} "
                  f"{nose.max():8.1f} ({t[w][np.argmax(nose)] - t0:4.2f}) "
                  f"{c['ele'][w].max():7.0f} {c['thr'][w].max():7.0f} "
                  f"{np.interp(t0 + 2, t, c['aspd']) - np.interp(t0, t, c['aspd']):9.2f} "
                  f"{np.interp(t0 + 3, t, c['u']) - np.interp(t0, t, c['u']):7.1f}")
            pool.turns.append(turned(f, c, t0, TURN_SPANS_S))
            for k in FAST:
                pool.fast[k].append(np.interp(t0 + OFFSETS_S, t, _fast_series(c, k)))
            for k in TECS:
                pool.tecs[k].append(np.interp(t0 + OFFSETS_S, tt, _tecs_series(tc, k)))
    for period, pool in sorted(pools.items()):
        if pool.turns:
            pool.print(period)
    for name in PLANNED:
        model, real = calibration(name)
        worst = max(abs(m.flown_m - r.flown_m) for m, r in zip(model.corners, real.corners,
                                                                strict=True))
        print(f"{name}, the model's flight (Airframe()) against the real one: corners "
              + " ".join(f"{m.flown_m:.2f}/{r.flown_m:.2f}"
                         for m, r in zip(model.corners, real.corners, strict=True))
              + f" m (worst {worst:.2f} m); cross-track RMS {model.crosstrack_rms_m:.2f} m "
              f"against {real.crosstrack_rms_m:.2f} m "
              f"({model.crosstrack_rms_m / real.crosstrack_rms_m - 1:+.0%})")

if __name__ == "__main__":
    main()
