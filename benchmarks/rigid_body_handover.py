"""Where the rigid-body forecast's error at NAVL1_PERIOD 7 comes from (a measurement, not used
by the product; ``benchmarks/rigid_body_forecast.py`` is the forecast itself).

1. Per flight of sync's uploads (``tests/data/real-sync``): the window's cross-track RMS of
   the point mass and of the rigid body handed over at the takeoff (as the forecast does),
   split into the window's first 20 s (the entry into the pattern at its first item, where
   the plane arrives 21–23° off the planned lead-in: the loop and the first corners) and
   the rest; the course the rigid body approaches the first item on; and the rigid body
   handed over at the window's start instead (``first-item``, the point mass's navigation
   handed over with its state): if the takeoff or the flight to the pattern were the cause,
   this would remove it.
2. ``--spread``: the rigid body's RMS with the takeoff's end nudged by what no forecast can
   know (1 m along, 0.5 m across, 0.17° of heading) and moved to where and how fast the real
   SITL ends its takeoff on the FIT calibration flight ``B40_c2_wpr50_L1p7`` (300.8 m along the
   launch course at 27.3 m/s EAS, climbing 8.6 m/s, where the point mass's takeoff ends at
   292 m at 22 m/s, 8.2 m/s): how much of the error is the start.
3. The instrumented real flights of sync's uploads (``tests/data/real-instrumented``, the
   same pattern and first loop; the calibration's ``sync_period7`` and the closed-loop ones
   are held out: measured here, nothing fitted): the real track's cross-track RMS over the
   same window split the same way, beside the rigid body's and the point mass's flown from
   the logged start (the takeoff's end, ``instrumented_flights.start_state``).
4. ``--roll-steps``: is the rigid body's roll response late? On the fittable 40 Hz flights,
   the time from each step of the autopilot's roll-rate demand (PID_TUNING) to the real roll
   rate reaching 25/50/75 °/s, beside the rigid body's after a nav_roll step.

Run: PYTHONPATH=. nice python benchmarks/rigid_body_handover.py [--spread] [--roll-steps] [NAME ...]
(prints numbers; the 23 flights in ~3 min wall on 2 workers, ``--spread`` four more rigid-body
flights each)
"""

from __future__ import annotations

import copy
import json
import math
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from companion.autopilot import rigid_body as rb
from companion.autopilot import rigid_body_mission as rm
from companion.autopilot.flight_model import AircraftState
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import AutoFlight, ItemReached, TrackSample, nav_item
from companion.autopilot.parameters import ARDUPLANE_DEFAULTS, resolve
from companion.autopilot.predict import (
    POINT_MASS,
    _window,
    flight_items,
    forecast_flight,
    nav_waypoints,
    time_limit_s,
)
from companion.autopilot.storage import ardupilot_stored_form
from companion.geometry.pieces import Piece
from companion.geometry.tracking import as_pieces, crosstrack_m
from companion.geometry.vec import Vec3
from companion.mission.convert import Home
from companion.mission.formats import read_items_json
from companion.mission.model import Mission
from tests import instrumented_flights as fl
from tests.test_real_sync_forecast import DATA, FLIGHTS, LAUNCH_HEADING_RAD, _forecast

#: SIM_RATE_HZ: the rigid body's physics, as the forecast flies it
RATE_HZ = 1200.0
#: the window's first stretch (s): the entry into the pattern
ENTRY_S = 20.0
#: the real takeoff's end on the FIT flight B40_c2_wpr50_L1p7 (its log, ``Takeoff complete at
#: 100.29m``): distance along the launch course (m), EAS (m/s; ground speed 28.3 m/s at a TAS
#: 1.035 × EAS at 684 m), climb rate (m/s)
REAL_TAKEOFF_END = (300.8, 27.3, 8.6)
NUDGES = {
    "1 m along": lambda s: replace(s, north_m=s.north_m + math.cos(s.heading_rad),
                                   east_m=s.east_m + math.sin(s.heading_rad)),
    "0.5 m across": lambda s: replace(s, north_m=s.north_m - 0.5 * math.sin(s.heading_rad),
                                      east_m=s.east_m + 0.5 * math.cos(s.heading_rad)),
    "-0.17 deg": lambda s: replace(s, heading_rad=s.heading_rad - math.radians(0.17)),
}


@dataclass(frozen=True)
class Handed:
    """One flight of sync's uploads, as the point mass forecasts it and as the rigid body flies
    it from a handover: the tracks and items reached of both, and what the window needs."""

    point: tuple[list[TrackSample], list[ItemReached]]
    rigid: tuple[list[TrackSample], list[ItemReached]] | None  #: None: it did not finish
    hand: AircraftState  #: the state handed over
    nav: list[tuple[int, Vec3]]
    corners: list[Vec3]
    pieces: list[Piece]

    def window(self, rigid: bool) -> tuple[np.ndarray, np.ndarray]:
        """The window's cross-track errors (m) and times (s from its start), as the forecast
        measures them (``predict._window``, ``crosstrack_m``)."""
        track, reached = self.rigid if rigid else self.point
        w = _window(track, reached, self.nav, self.corners[0], self.pieces)
        t = np.array([p[3] for p in w])
        return crosstrack_m([p[:3] for p in w], self.pieces), t - t[0]

    def rms(self, rigid: bool) -> float:
        if rigid and self.rigid is None:
            return float("nan")
        xt, _ = self.window(rigid)
        return float(np.sqrt(np.mean(xt * xt)))


def hand_over(name: str, handover: str = "takeoff",
              nudge: Callable[[AircraftState], AircraftState] | None = None) -> Handed:
    """Flight ``name`` forecast by the point mass and handed over to the rigid body at
    ``handover`` ("takeoff": the NAV_TAKEOFF reached, the navigation fresh as after a takeoff,
    as ``predict.forecast_flight`` hands over; "first-item": the first item after it, the
    navigation handed over with the state), the state handed over changed by ``nudge`` if
    given (a measurement of the sensitivity)."""
    d = DATA / name
    doc = json.loads((d / "sync.json").read_text())
    original = read_items_json(d / "original.json").mission
    uploaded = read_items_json(d / "stored.json").mission
    raw = doc["guidance"]["params"]
    resolved = resolve("ardupilot", raw)
    home = Home.of(original[0])
    stored = Mission([ardupilot_stored_form(it) for it in uploaded.items])
    params = replace(ArduPlaneParams.from_autopilot(resolved.values, ARDUPLANE_DEFAULTS),
                     home_amsl_m=home.alt_amsl_m)
    corners = [home.to_local(original[w["index"]]) for w in doc["waypoints"]]
    pieces = as_pieces(doc["path"])
    takeoffs = flight_items(stored, home)[1]
    hand = None

    def watch(flight: AutoFlight, n_samples: int) -> None:
        nonlocal hand
        if hand is None and flight.reached and (
                (flight.reached[-1].seq in takeoffs) == (handover == "takeoff" and bool(takeoffs))):
            # mid-mission (``first-item``) the navigation is handed over with the state (a
            # copy: the point mass flies on); after the takeoff it starts afresh, as
            # ArduPlane's first leg after a takeoff does
            carried = copy.deepcopy(flight) if handover == "first-item" else None
            hand = (flight.state, flight.current, n_samples, len(flight.reached), carried)

    # the point mass, as predict flies it, watched for the handover
    items, takeoffs, point = forecast_flight(stored, home, params,
                                             launch_heading_rad=LAUNCH_HEADING_RAD,
                                             watch=watch, model=POINT_MASS)
    limit = time_limit_s(items, params)
    state, first, n_samples, n_reached, carried = hand
    if nudge is not None:
        state = nudge(state)
        if carried is not None:
            carried.state = state
    result = rm.fly_mission(items, state, params, raw, first=first, navigation=carried,
                            model=replace(rb.PLANE, physics_rate_hz=RATE_HZ),
                            max_time_s=limit - state.t_s)
    samples, reached = list(point.track), list(point.reached)
    rigid = ((samples[:n_samples] + list(result.track[1:]),
              reached[:n_reached] + list(result.reached)) if result.completed else None)
    return Handed((samples, reached), rigid, state, nav_waypoints(items, takeoffs),
                  corners, list(pieces))


def real_takeoff_end(s: AircraftState) -> AircraftState:
    along, eas, climb = REAL_TAKEOFF_END
    return replace(s, north_m=along * math.cos(s.heading_rad),
                   east_m=along * math.sin(s.heading_rad), eas_mps=eas, climb_rate_mps=climb)


def split(xt: np.ndarray, t: np.ndarray) -> tuple[float, float, float]:
    """RMS of the whole window, of its first ENTRY_S and of the rest."""
    def rms(a: np.ndarray) -> float:
        return float(np.sqrt(np.mean(a * a))) if a.size else float("nan")
    return rms(xt), rms(xt[t <= ENTRY_S]), rms(xt[t > ENTRY_S])


def approach_deg(track, first_seq: int) -> float:
    """The course (deg) 1.5 s before the first item is reached, on the leg to it."""
    leg = [s for s in track if s.seq == first_seq]
    s = leg[max(0, len(leg) - 16)]
    return math.degrees(math.atan2(s.v_east_mps, s.v_north_mps))


def forecast_row(args: tuple[str, bool]) -> tuple:
    name, spread = args
    h = hand_over(name)
    first_seq = h.nav[0][0]
    pm = split(*h.window(False))
    rbt = split(*h.window(True)) if h.rigid else (math.nan,) * 3
    course = approach_deg(h.rigid[0], first_seq) if h.rigid else math.nan
    at_window = hand_over(name, "first-item").rms(True)
    nudged = {k: hand_over(name, nudge=f).rms(True) for k, f in NUDGES.items()} if spread else {}
    if spread:
        nudged["real takeoff end"] = hand_over(name, nudge=real_takeoff_end).rms(True)
    return name, pm, rbt, course, at_window, nudged


INSTRUMENTED = ("sync_period7", "closedloop_period7", "sync_defaults", "after_defaults",
                "closedloop_defaults", "l1radius_defaults")


def instrumented_row(name: str) -> tuple:
    f = fl.flight(name)
    pieces = as_pieces(f.meta["path"])
    first = f.meta["first_seq"]

    def cut(t, pts, seq) -> tuple[float, float, float]:
        t, seq = np.asarray(t, float), np.asarray(seq)
        i0 = int(np.argmax(seq > first))  # the first item reached: the window's start
        end = pieces[-1].end
        i1 = i0 + int(np.argmin([math.dist(p, end) for p in pts[i0:]]))
        return split(crosstrack_m(pts[i0:i1 + 1], pieces), t[i0:i1 + 1] - t[i0])

    real = cut(f.t_s, [tuple(map(float, p)) for p in zip(f.cols["e"], f.cols["n"], f.cols["u"])],
               f.cols["seq"])
    items = [nav_item(int(r[0]), r[1], r[2], r[3], r[4], r[5:8]) for r in f.meta["items"]]
    rigid = rm.fly_mission(items, fl.start_state(f), f.params(), f.meta["params"],
                           seq_offset=first, model=replace(rb.PLANE, physics_rate_hz=RATE_HZ),
                           max_time_s=1200.0).track
    point = fl.closed_loop(f).track
    return (name, f.params().navl1_period_s, real,
            *(cut([s.t_s for s in r], [s.position for s in r], [s.seq for s in r])
              for r in (rigid, point)))


STEP_FLIGHTS = ("B40_L1p7_pitch", "zigzag_period7_pitch", "gamma_d40_period7_pitch",
                "gamma_d80_period7_pitch", "octo_d40_period7_pitch", "B40_defaults_pitch")
RATE_LEVELS = (25.0, 50.0, 75.0)


def _crossing(samples: list[tuple[float, float]], level: float) -> float:
    for (t0, a), (t1, b) in zip(samples, samples[1:]):
        if a < level <= b:
            return t0 + (t1 - t0) * (level - a) / (b - a)
    return math.nan


def rigid_roll_rise(bank_deg: float) -> list[float]:
    """The rigid body's roll rate rise after a nav_roll step from trimmed level flight (22 m/s,
    100 m): the time (s) from the first loop that sees it to each of RATE_LEVELS (°/s)."""
    trim = rb.level_trim(22.0, fl.HOME_AMSL_M + 100.0)
    body = trim.state(altitude_m=100.0, home_amsl_m=fl.HOME_AMSL_M)
    level = rb.AttitudeDemand(0.0, trim.alpha_rad, trim.throttle)
    body, ctrl = rb.trimmed(body, level)
    for _ in range(25):
        body, ctrl, _ = rb.fly(body, ctrl, level)
    step = replace(level, roll_rad=math.radians(bank_deg))
    rates = []
    for i in range(40):
        rates.append((0.02 * i, math.degrees(body.gyro_rad_s[0]) * math.copysign(1.0, bank_deg)))
        body, ctrl, _ = rb.fly(body, ctrl, step)
    return [_crossing(rates, v) for v in RATE_LEVELS]


def real_roll_rise(name: str) -> tuple[str, list[list[float]], list[list[float]]]:
    """The real plane's roll rate rise after each step of the roll rate demand the autopilot
    logged (PID_TUNING ``pp_des``, from under 20 °/s to RLL2SRV_RMAX, the roll under 10°):
    the time from the step's row to each of RATE_LEVELS, rightward and leftward. Timed from
    the rate demand, not from NAV_CONTROLLER_OUTPUT's nav_roll, which the telemetry reports
    ~60 ms after it (a replay fed the logged nav_roll starts each roll-in that much late)."""
    c = fl.fast(name)
    t, demand, p, roll = c["t_ms"] / 1000.0, c["pp_des"], c["p"], c["roll"]
    out: dict[bool, list[list[float]]] = {True: [], False: []}
    for i in range(1, len(t) - 30):
        if abs(demand[i - 1]) < 20.0 and abs(demand[i]) >= 89.0 and abs(roll[i]) < 10.0:
            sign = 1.0 if demand[i] > 0 else -1.0
            rates = [(t[k] - t[i], sign * p[k]) for k in range(i - 1, i + 30)]
            out[sign > 0].append([_crossing(rates, v) for v in RATE_LEVELS])
    return name, out[True], out[False]


def main() -> None:
    args = sys.argv[1:]
    spread = "--spread" in args
    names = [a for a in args if not a.startswith("--")] or FLIGHTS
    with ProcessPoolExecutor(2) as ex:
        rows = list(ex.map(forecast_row, [(n, spread) for n in names]))
        twins = list(ex.map(instrumented_row, INSTRUMENTED)) if not args or spread else []
        steps = list(ex.map(real_roll_rise, STEP_FLIGHTS)) if "--roll-steps" in args else []
    print(f"1. sync's uploads: cross-track RMS (m) of the window / its first {ENTRY_S:g} s / "
          "the rest; rigid body handed over at the takeoff (the forecast), its error against "
          "the flown RMS, its approach course to the first item; the rigid body handed over "
          "at the window's start (navigation carried)")
    errs: dict[float, list[tuple[float, float]]] = {}
    for name, pm, rbt, course, at_window, nudged in rows:
        p, _, flown = _forecast(name)
        real = flown["cross_track_m"]["rms"]
        e, e_w = 100.0 * (rbt[0] - real) / real, 100.0 * (at_window - real) / real
        errs.setdefault(p.period_s, []).append((abs(e), abs(e_w)))
        print(f"  {name:26s} flown {real:5.2f} | point {pm[0]:5.2f} / {pm[1]:5.2f} / "
              f"{pm[2]:5.2f} | rigid {rbt[0]:5.2f} ({e:+5.1f} %) / {rbt[1]:5.2f} / "
              f"{rbt[2]:5.2f} course {course:6.1f} | at the window {at_window:5.2f} "
              f"({e_w:+5.1f} %)")
        if nudged:
            print("      nudged: " + ", ".join(
                f"{k} {v:5.2f} ({100.0 * (v - real) / real:+5.1f} %)" for k, v in nudged.items()))
    for period, e in sorted(errs.items()):
        print(f"  NAVL1_PERIOD {period:g} ({len(e)}): mean |error| handed over at the takeoff "
              f"{sum(a for a, _ in e) / len(e):.1f} %, at the window's start "
              f"{sum(b for _, b in e) / len(e):.1f} %")
    if twins:
        print(f"3. instrumented real flights of sync's uploads: RMS (m) window / first "
              f"{ENTRY_S:g} s / rest, real, rigid body and point mass from the logged start")
        for name, period, real, rigid, point in twins:
            print(f"  {name:20s} {period:4g} s | real {real[0]:5.2f} / {real[1]:5.2f} / "
                  f"{real[2]:5.2f} | rigid {rigid[0]:5.2f} / {rigid[1]:5.2f} / {rigid[2]:5.2f} "
                  f"| point {point[0]:5.2f} / {point[1]:5.2f} / {point[2]:5.2f}")


    if steps:
        levels = "/".join(f"{v:g}" for v in RATE_LEVELS)
        print(f"4. roll rate rise after a roll-rate demand step: s to {levels} °/s (median; "
              "the real's rows are 20–25 ms apart)")
        for bank in (40.0, -40.0):
            rise = " / ".join(f"{x:.3f}" for x in rigid_roll_rise(bank))
            print(f"  rigid body, nav_roll step to {bank:+g}° from level: {rise}")
        for name, right, left in steps:
            cells = [f"{side} {len(r):2d}: " + (" / ".join(
                f"{x:.3f}" for x in np.nanmedian(np.array(r), axis=0)) if r else "-")
                for side, r in (("right", right), ("left", left))]
            print(f"  real {name:24s} " + "   ".join(cells))

if __name__ == "__main__":
    main()
