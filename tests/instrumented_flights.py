"""The instrumented real ArduPlane SITL flights of ``tests/data/real-instrumented/`` (README
there: how they were flown) as model inputs, and the model held to them three ways:

- **roll loop** (:func:`roll_replay`): the airframe's roll (``flight_model.step``) driven by the
  roll demand the real autopilot logged (``NAV_CONTROLLER_OUTPUT.nav_roll``), against the roll
  it flew (``ATTITUDE.roll``);
- **turn** (:func:`turn_replay`): the airframe's course driven by the roll the real plane flew,
  at the speed it flew, over windows of ``TURN_WINDOW_S`` from the logged course, against the
  course it flew;
- **speed** (:func:`speed_replay`): the speed the airframe gains in a bank (the energy TECS's
  bank compensation puts in, :func:`energy_track`) at the logged roll, against the speed the
  real plane gained;
- **pitch** (:func:`pitch_replay`): the nose the airframe raises above TECS's pitch demand (the
  pitch controller's turn offset beyond the turn flown, ``flight_model.pitch_step``) at the
  logged roll and speed, against the logged pitch less the logged TECS demand
  (``NAV_CONTROLLER_OUTPUT.nav_pitch``, on the flights that log it);
- **whole flight** (:func:`closed_loop`): the stored mission flown by the models (guidance and
  airframe) from the logged state at its first item, against the real track;
- **guidance** (:func:`guidance_replay`): the L1 law (``guidance.l1_waypoint``, the leg as
  ``set_next_WP`` sets it) fed the real state, against the roll demand and cross-track the
  real autopilot reported.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

import numpy as np

from companion.autopilot import guidance as gd
from companion.autopilot.flight_model import (
    AircraftState,
    Airframe,
    Command,
    induced_drag_power,
    step,
    throttle_flown,
)
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import (
    LOITER_RADIUS_DEFAULT_M,
    NAV_LOITER_TURNS,
    AutoFlight,
    FlightResult,
    LoiterTurns,
    fly_mission,
    nav_item,
)
from companion.planning.atmosphere import G_MPS2, eas2tas

DATA = Path(__file__).resolve().parent / "data" / "real-instrumented"
HOME_AMSL_M = 584.0
#: the step of the replays (s): the prediction's physics rate
DT_S = 0.02
#: the turn replay's window (s): long enough for a roll-in and its settling
TURN_WINDOW_S = 4.0


def names() -> list[str]:
    return sorted(p.name[:-len(".json")] for p in DATA.glob("*.json"))


@dataclass(frozen=True)
class Flight:
    name: str
    meta: dict
    cols: dict[str, np.ndarray]

    @property
    def t_s(self) -> np.ndarray:
        return self.cols["t_ms"] / 1000.0

    def params(self) -> ArduPlaneParams:
        return ArduPlaneParams.from_autopilot(self.meta["params"], home_amsl_m=HOME_AMSL_M)


@cache
def flight(name: str) -> Flight:
    with gzip.open(DATA / f"{name}.csv.gz", "rt") as fh:
        rows = list(csv.DictReader(fh))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    keep = np.r_[True, np.diff(cols["t_ms"]) > 0]
    cols = {k: v[keep] for k, v in cols.items()}
    return Flight(name, json.loads((DATA / f"{name}.json").read_text()), cols)


@cache
def fast(name: str) -> dict[str, np.ndarray]:
    """The 40 Hz pitch-side log of a ``--fast`` flight (``NAME.fast.csv.gz``, README there),
    per column; NaN where the message never came."""
    return _columns(DATA / f"{name}.fast.csv.gz")


@cache
def tecs(name: str) -> dict[str, np.ndarray]:
    """AP_TECS's own 10 Hz log of a ``--fast`` flight (``NAME.tecs.csv.gz``), per column."""
    return _columns(DATA / f"{name}.tecs.csv.gz")


def _columns(path: Path) -> dict[str, np.ndarray]:
    with gzip.open(path, "rt") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) if r[k] != "" else math.nan for r in rows])
            for k in rows[0]}


def _grid(f: Flight) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    t = f.t_s
    tt = np.arange(t[0], t[-1], DT_S)
    out = {k: np.interp(tt, t, f.cols[k]) for k in ("roll", "u", "gspd", "e", "n")}
    held = np.clip(np.searchsorted(t, tt, side="right") - 1, 0, None)
    out["nav_roll"] = f.cols["nav_roll"][held]
    out["course"] = np.unwrap(np.arctan2(np.interp(tt, t, f.cols["ve"]),
                                         np.interp(tt, t, f.cols["vn"])))
    return tt, out


def roll_replay(f: Flight, airframe: Airframe) -> np.ndarray:
    """Per step, the model's roll minus the real one (deg), the model driven by the logged
    nav_roll through ArduPlane's roll loop parameters."""
    p = f.params()
    tt, g = _grid(f)
    state = AircraftState(tt[0], 0.0, 0.0, 100.0, 0.0, p.airspeed_cruise_mps,
                          roll_rad=math.radians(g["roll"][0]))
    err = np.empty(len(tt))
    for i in range(len(tt)):
        err[i] = math.degrees(state.roll_rad) - g["roll"][i]
        cmd = Command(math.radians(g["nav_roll"][i]), 0.0, p.airspeed_cruise_mps,
                      p.roll_time_const_s, p.roll_rate_max_rad_s, p.tecs_time_const_s,
                      p.climb_max_mps)
        state = replace(step(state, cmd, DT_S, airframe, p.home_amsl_m), up_m=100.0)
    return err


def energy_track(f: Flight, airframe: Airframe) -> list[AircraftState]:
    """Per step of the grid, the airframe's state (``flight_model.step``) flown through the
    whole flight at the logged roll, height and speed, with no climb commanded: the energy
    the bank's throttle puts in (``energy_step``), where TECS's pitch loop moves it
    (``height_rate_step``) and the nose the pitch controller's turn offset raises
    (``pitch_step``), the course the model's own."""
    p = f.params()
    tt, g = _grid(f)
    state = AircraftState(tt[0], 0.0, 0.0, g["u"][0], 0.0, p.airspeed_cruise_mps)
    out = []
    for i in range(len(tt)):
        out.append(state)
        roll = math.radians(g["roll"][i])
        tas_per_eas = airframe.airspeed_ratio * eas2tas(p.home_amsl_m + g["u"][i])
        # the logged speed is the flown one, the energy the bank put into speed included
        kinetic = state.energy_m2s2 - state.energy_height_m2s2
        tas = math.sqrt(max(g["gspd"][i] ** 2 - 2.0 * kinetic, 1.0))
        state = replace(state, roll_rad=roll, roll_rate_rad_s=0.0, up_m=g["u"][i],
                        eas_mps=max(1.0, tas / tas_per_eas), climb_rate_mps=0.0)
        cmd = Command(roll, 0.0, state.eas_mps, p.roll_time_const_s, p.roll_rate_max_rad_s,
                      p.tecs_time_const_s, p.climb_max_mps)
        state = step(state, cmd, DT_S, airframe, p.home_amsl_m)
    return out


#: the high-pass of :func:`speed_replay` (s): longer than a turn, shorter than a climb
SPEED_HIGHPASS_S = 8.0


def speed_replay(f: Flight, airframe: Airframe) -> tuple[np.ndarray, np.ndarray]:
    """The real plane's kinetic energy (``gspd²/2``, m²/s²) and the part of the bank's energy
    the model holds in speed (:func:`energy_track`) at the logged roll, each less its running
    mean over ``SPEED_HIGHPASS_S`` (what the turns do to the speed, not the mission's climbs),
    the ends of the flight left out."""
    _, g = _grid(f)
    model = np.array([s.energy_m2s2 - s.energy_height_m2s2 for s in energy_track(f, airframe)])
    real = 0.5 * g["gspd"] ** 2
    w = int(round(SPEED_HIGHPASS_S / DT_S))
    kernel = np.ones(w) / w
    keep = slice(w, -w)
    return ((real - np.convolve(real, kernel, "same"))[keep],
            (model - np.convolve(model, kernel, "same"))[keep])


#: the bank beyond which :func:`pitch_replay` compares the nose (deg): where the turn offset
#: is more than a degree
PITCH_BANK_DEG = 20.0


def pitch_replay(f: Flight, airframe: Airframe) -> tuple[np.ndarray, np.ndarray]:
    """Per step banked beyond ``PITCH_BANK_DEG``, the logged pitch less the logged nav_pitch
    and the airframe's nose less TECS's pitch demand (``pitch_rad − pitch_demand_rad``,
    :func:`energy_track`), in degrees."""
    _, g = _grid(f)
    tt = np.arange(f.t_s[0], f.t_s[-1], DT_S)
    held = np.clip(np.searchsorted(f.t_s, tt, side="right") - 1, 0, None)
    real = np.interp(tt, f.t_s, f.cols["pitch"]) - f.cols["nav_pitch"][held]
    model = np.degrees([s.pitch_rad - s.pitch_demand_rad for s in energy_track(f, airframe)])
    banked = np.abs(g["roll"]) > PITCH_BANK_DEG
    return real[banked], model[banked]


def throttle_replay(f: Flight, airframe: Airframe) -> tuple[np.ndarray, np.ndarray]:
    """Per step of the grid, the real plane's logged throttle and the one the model's TECS
    commands at the logged roll and speed (:func:`energy_track`), in % (the model's from the
    trim throttle: the mission's climbs, which the real one also answers, are not in it)."""
    p = f.params()
    tt, _ = _grid(f)
    gain = (p.climb_max_mps + airframe.tecs_sink_min_mps) * G_MPS2
    model = np.array([throttle_flown(s.throttle_pdff, s.energy_integrator_m2s3, gain, airframe)
                      for s in energy_track(f, airframe)])
    return np.interp(tt, f.t_s, f.cols["thr"]), 100.0 * model


#: :func:`turn_drag`: the energy rate from the logged state differenced over ±0.5 s, and the
#: samples kept where it is below this (steady flight, not a roll-in's transient)
DRAG_STEADY_M2S3 = 10.0


def turn_drag(f: Flight, roll_deg: tuple[float, float], airframe: Airframe
              ) -> tuple[float, float, float]:
    """The real plane's drag beyond its level flight's at banks within ``roll_deg`` (m/s², the
    mean, its standard error over 1 s blocks) and SIM_Plane's induced drag the model adds
    there (:func:`flight_model.induced_drag_power`). The drag per unit mass is the logged
    throttle's thrust (``thrust_to_weight·g`` at full) less the specific energy's rate over
    the speed; the flight's level stretches (|roll| < 10°) give its parasitic part ``c·V²``."""
    c = f.cols
    t = f.t_s
    speed = np.hypot(c["gspd"], c["vu"])
    energy = 0.5 * speed ** 2 + G_MPS2 * c["u"]
    w = 10  # samples either side, 0.5 s at the log's 20 Hz
    rate = np.full(len(t), np.inf)
    rate[w:-w] = (energy[2 * w:] - energy[:-2 * w]) / (t[2 * w:] - t[:-2 * w])
    thrust = np.convolve(c["thr"], np.ones(5) / 5, "same") / 100.0 \
        * airframe.thrust_to_weight * G_MPS2
    drag = thrust - rate / speed
    bank = np.abs(c["roll"])
    steady = np.abs(rate) < DRAG_STEADY_M2S3
    level = steady & (bank < 10.0)
    parasitic = float(np.mean(drag[level] / speed[level] ** 2))
    keep = steady & (bank >= roll_deg[0]) & (bank < roll_deg[1])
    extra = drag[keep] - parasitic * speed[keep] ** 2
    n2 = 1.0 / np.cos(np.radians(c["roll"][keep])) ** 2 - 1.0
    induced = [induced_drag_power(x, v, e, airframe) / v if airframe.induced_drag else 0.0
               for x, v, e in zip(n2, speed[keep], c["aspd"][keep])]
    return (float(extra.mean()), float(extra.std() / math.sqrt(keep.sum() / 20.0)),
            float(np.mean(induced)))


def turn_replay(f: Flight, airframe: Airframe, window_s: float = TURN_WINDOW_S
                ) -> np.ndarray:
    """Per window (started every half window), the course the model turned through minus the
    real one (deg) at the window's end: the model's airframe flown from the logged course with
    the logged roll imposed at every step and its airspeed set to the logged ground speed, the
    energy its bank puts in carried from the flight's start (:func:`energy_track`): its climb
    and the lift that carries it are the model's."""
    p = f.params()
    tt, g = _grid(f)
    energy = energy_track(f, airframe)
    n = int(round(window_s / DT_S))
    errs = []
    for i0 in range(0, len(tt) - n, n // 2):
        bank = 9.80665 * math.tan(math.radians(g["roll"][i0]))
        state = replace(energy[i0], t_s=tt[i0], up_m=g["u"][i0],
                        roll_rad=math.radians(g["roll"][i0]),
                        turn_deficit_mps2=airframe.excess_gain * bank,
                        bank_accel_mps2=bank)  # a steady turn at the window's start
        heading = 0.0
        for i in range(i0, i0 + n):
            tas_per_eas = airframe.airspeed_ratio * eas2tas(p.home_amsl_m + g["u"][i])
            roll = math.radians(g["roll"][i])
            # the logged speed is the flown one, the energy the bank put into speed included
            kinetic = state.energy_m2s2 - state.energy_height_m2s2
            tas = math.sqrt(max(g["gspd"][i] ** 2 - 2.0 * kinetic, 1.0))
            state = replace(state, roll_rad=roll, roll_rate_rad_s=0.0, heading_rad=heading,
                            eas_mps=max(1.0, tas / tas_per_eas), up_m=g["u"][i],
                            climb_rate_mps=0.0)
            cmd = Command(roll, 0.0, state.eas_mps, p.roll_time_const_s, p.roll_rate_max_rad_s,
                          p.tecs_time_const_s, p.climb_max_mps)
            nxt = step(state, cmd, DT_S, airframe, p.home_amsl_m)
            heading += math.remainder(nxt.heading_rad - state.heading_rad, 2.0 * math.pi)
            state = nxt
        real = g["course"][i0 + n] - g["course"][i0]
        errs.append(math.degrees(heading - real))
    return np.array(errs)


def start_state(f: Flight) -> AircraftState:
    """The logged state at the first row of the first stored item after the takeoff."""
    c = f.cols
    k = int(np.argmax(c["seq"] >= f.meta["first_seq"]))
    p = f.params()
    return AircraftState(c["t_ms"][k] / 1000.0, c["e"][k], c["n"][k], c["u"][k],
                         math.atan2(c["ve"][k], c["vn"][k]), p.airspeed_cruise_mps,
                         climb_rate_mps=c["vu"][k], roll_rad=math.radians(c["roll"][k]))


def closed_loop(f: Flight, airframe: Airframe | None = None) -> FlightResult:
    """The stored mission (from the first item after the takeoff) flown by the models."""
    items = [nav_item(int(r[0]), r[1], r[2], r[3], r[4], r[5:8]) for r in f.meta["items"]]
    return fly_mission(items, start_state(f), f.params(), airframe,
                       seq_offset=f.meta["first_seq"], max_time_s=1200.0)


def forecast_window(f: Flight) -> tuple[int, int]:
    """For a synced flight (its plan in ``meta["path"]``), the seqs of the stored
    NAV_WAYPOINTs nearest the path's start and its end: the stretch the forecast and
    ``companion replay`` compare (``predict._window``; the path starts at its first corner's
    lead-in)."""
    path = f.meta["path"]
    nav = [(f.meta["first_seq"] + i, (r[5], r[6])) for i, r in enumerate(f.meta["items"])
           if int(r[0]) == 16]
    a = min(nav, key=lambda sp: math.dist(sp[1], path[0]["start"][:2]))[0]
    b = min(nav, key=lambda sp: math.dist(sp[1], path[-1]["end"][:2]))[0]
    return a, b


def track_gap_m(f: Flight, result: FlightResult, window: tuple[int, int] | None = None
                ) -> np.ndarray:
    """Per real sample (horizontal) after the first item after the takeoff is reached (or,
    given ``window`` = (a, b), after item a is reached up to reaching item b), the distance to
    the nearest point of the simulated track: how far apart the two tracks lie, whatever their
    timing."""
    sim = np.array([(s.east_m, s.north_m) for s in result.track])
    seq = f.cols["seq"]
    # from reaching the first item after the takeoff (the climb-out to it is the takeoff's, not
    # the airframe's) to reaching the last
    first, last = window or (f.meta["first_seq"], f.meta["first_seq"] + len(f.meta["items"]) - 1)
    flown = (seq > first) & (seq <= last)
    real = np.c_[f.cols["e"], f.cols["n"]][flown]
    a, b = sim[:-1], sim[1:]
    ab = b - a
    den = np.maximum((ab * ab).sum(axis=1), 1e-9)
    out = np.empty(len(real))
    for i, q in enumerate(real):
        s = np.clip(((q - a) * ab).sum(axis=1) / den, 0.0, 1.0)
        d = a + s[:, None] * ab - q
        out[i] = math.sqrt(float((d * d).sum(axis=1).min()))
    return out


#: NAV_CONTROLLER_OUTPUT lags a waypoint switch (the L1 update and the report run at 10 Hz):
#: samples this soon after the current item changed are not compared
SWITCH_SETTLE_S = 0.25


def _log(f: Flight) -> tuple[ArduPlaneParams, dict[str, np.ndarray], list, int, np.ndarray,
                             np.ndarray]:
    """The flight's parameters, columns, stored items and first seq, times and seqs."""
    return (f.params(), f.cols, f.meta["items"], f.meta["first_seq"], f.t_s,
            f.cols["seq"].astype(int))


def _against_the_log(f: Flight, k: int, lateral_accel_mps2: float, crosstrack_m: float,
                     roll_err: list[float], xtrack_err: list[float]) -> None:
    """Append the roll demand for ``lateral_accel_mps2`` (at the logged pitch and airspeed of
    row ``k``) minus the logged nav_roll, and ``crosstrack_m`` minus the logged xtrack."""
    c = f.cols
    roll = gd.roll_command_rad(lateral_accel_mps2, math.radians(c["pitch"][k]), c["aspd"][k],
                               f.params())
    roll_err.append(math.degrees(roll) - c["nav_roll"][k])
    xtrack_err.append(crosstrack_m - c["xtrack"][k])


def guidance_replay(f: Flight) -> tuple[np.ndarray, np.ndarray]:
    """Per sample on a NAV_WAYPOINT leg after the takeoff's, the L1 law's roll demand minus the
    logged nav_roll (deg) and its cross-track minus the logged xtrack_error (m): the guidance
    fed the real position, ground velocity, yaw and pitch, its leg from the previous item's
    point (``set_next_WP``: from here after a jump or when already past the finish line) to
    the current one, its integrator and indecision state carried from sample to sample."""
    p, c, items, first, t, seq = _log(f)
    state = gd.L1State()
    current: int | None = None
    prev_ne = next_ne = (0.0, 0.0)
    t_switch = last_t = -math.inf
    roll_err: list[float] = []
    xtrack_err: list[float] = []
    for k in range(len(t)):
        s = int(seq[k])
        if not first < s < first + len(items) or int(items[s - first][0]) != 16:
            current = None  # the takeoff's leg, or not a waypoint
            continue
        pos = (c["n"][k], c["e"][k])
        if s != current:
            prev_ne = next_ne if current is not None and s == current + 1 else pos
            current, t_switch = s, t[k]
            next_ne = (items[s - first][6], items[s - first][5])
            if gd.past_finish_line(prev_ne, next_ne, pos):
                prev_ne = pos
        dt = min(0.1, t[k] - last_t)
        last_t = t[k]
        out, state = gd.l1_waypoint(prev_ne, next_ne, pos, (c["vn"][k], c["ve"][k]),
                                    math.radians(c["yaw"][k]), state, p, dt)
        if t[k] - t_switch < SWITCH_SETTLE_S:
            continue
        _against_the_log(f, k, out.lateral_accel_mps2, out.crosstrack_m, roll_err, xtrack_err)
    return np.array(roll_err), np.array(xtrack_err)


def loiter_guidance_replay(f: Flight, radius_scale: bool = True
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Per sample on a NAV_LOITER_TURNS item flown by the circle controller, its roll demand
    minus the logged nav_roll (deg) and its cross-track (distance outside the scaled circle)
    minus the logged xtrack_error (m): ``guidance.l1_loiter`` fed the real position, ground
    velocity, yaw and pitch, about the item's centre at its radius as ArduPlane keeps it
    (whole metres, WP_LOITER_RAD when ≤ 1 m) times EAS2TAS² at the real altitude
    (``radius_scale=False``: unscaled, a wrong model the tolerance must catch), its indecision
    state carried from sample to sample. As ``update_loiter_update_nav``, the loiter flies the
    waypoint law (not compared here) until it is within three radii or has started (the circle
    reached, or past the centre along the leg); samples within ``SWITCH_SETTLE_S`` of either
    switch are left out (the report lags the update)."""
    p, c, items, first, t, seq = _log(f)
    state = gd.L1State()
    current: int | None = None
    started = False
    prev_ne = center = (0.0, 0.0)
    t_switch = -math.inf
    roll_err: list[float] = []
    xtrack_err: list[float] = []
    for k in range(len(t)):
        s = int(seq[k])
        if not first <= s < first + len(items) or int(items[s - first][0]) != NAV_LOITER_TURNS:
            current = None
            continue
        pos = (c["n"][k], c["e"][k])
        if s != current:
            item = items[s - first]
            prev_ne = ((items[s - first - 1][6], items[s - first - 1][5]) if s > first
                       else pos)
            loiter = LoiterTurns.from_params(item[5:8], item[1], item[3], item[4])
            center = (loiter.position[1], loiter.position[0])
            radius = loiter.radius_m
            direction = -1 if loiter.ccw else 1
            if radius <= 1.0:
                radius = abs(p.wp_loiter_radius_m)
                radius = radius if radius > 1.0 else LOITER_RADIUS_DEFAULT_M
                direction = -1 if loiter.ccw or p.wp_loiter_radius_m < 0.0 else 1
            current, started, t_switch, state = s, False, t[k], gd.L1State()
        scale = eas2tas(p.home_amsl_m + c["u"][k]) if radius_scale else 1.0
        scaled = gd.loiter_radius_m(radius, scale, p.airspeed_cruise_mps, p)
        if not started and math.dist(pos, center) > 3.0 * scaled:
            t_switch = t[k]
            continue  # the waypoint law
        out, state = gd.l1_loiter(center, scaled, direction, pos, (c["vn"][k], c["ve"][k]),
                                  math.radians(c["yaw"][k]), state, p)
        if not started and (out.circling or gd.line_proportion(prev_ne, center, pos) > 1.0):
            started, t_switch = True, t[k]
        if t[k] - t_switch < SWITCH_SETTLE_S:
            continue
        _against_the_log(f, k, out.lateral_accel_mps2, out.crosstrack_m, roll_err, xtrack_err)
    return np.array(roll_err), np.array(xtrack_err)


def logged_state(f: Flight, k: int, airframe: Airframe | None = None) -> AircraftState:
    """The logged state at row ``k`` as the models' state: position, roll, the course and
    speed over the ground (the airspeed set so that the airframe's true airspeed is it), the
    climb rate."""
    c = f.cols
    af = airframe or Airframe()
    p = f.params()
    speed = math.sqrt(c["ve"][k] ** 2 + c["vn"][k] ** 2 + c["vu"][k] ** 2)
    tas_per_eas = af.airspeed_ratio * eas2tas(p.home_amsl_m + c["u"][k])
    return AircraftState(c["t_ms"][k] / 1000.0, c["e"][k], c["n"][k], c["u"][k],
                         math.atan2(c["ve"][k], c["vn"][k]), max(1.0, speed / tas_per_eas),
                         climb_rate_mps=c["vu"][k], roll_rad=math.radians(c["roll"][k]))


#: how long after the real autopilot left a loiter its replay may go on looking (s)
EXIT_SEARCH_S = 30.0


def loiter_exit_replay(f: Flight) -> list[tuple[int, float, float | None]]:
    """Per NAV_LOITER_TURNS followed by another item: its seq, when the real autopilot left
    it (s after it started, from MISSION_CURRENT) and when the model's mission logic
    (``verify_loiter_turns``: the turns counted from the circle reached, then the heading
    lined up with the next NAV item), fed the logged state at 10 Hz from the real start,
    completes it (None: not within ``EXIT_SEARCH_S`` of the real exit)."""
    c = f.cols
    items, first = f.meta["items"], f.meta["first_seq"]
    t, seq = f.t_s, c["seq"].astype(int)
    mission = [nav_item(int(r[0]), r[1], r[2], r[3], r[4], r[5:8]) for r in items]
    out: list[tuple[int, float, float | None]] = []
    for s in range(first, first + len(items) - 1):
        if int(items[s - first][0]) != NAV_LOITER_TURNS:
            continue
        on = np.flatnonzero(seq == s)
        after = np.flatnonzero(seq == s + 1)
        if not len(on) or not len(after):
            continue
        t0, t_exit = t[on[0]], t[after[0]]
        flight = AutoFlight(mission, logged_state(f, int(on[0])), f.params(),
                            seq_offset=first, first=s - first)
        model: float | None = None
        k, tick = int(on[0]), t0
        while model is None and tick <= t_exit + EXIT_SEARCH_S and k < len(t):
            tick += 0.1
            k = int(np.searchsorted(t, tick))
            if k >= len(t):
                break
            done = flight.navigate_at(logged_state(f, k))
            if done is not None and done.seq == s:
                model = float(t[k] - t0)
        out.append((s, float(t_exit - t0), model))
    return out
