"""The rigid-body model (``companion.autopilot.rigid_body``) and the point-mass airframe
(``flight_model``) flown open loop over windows of the instrumented real flights
(``tests/data/real-instrumented/``), side by side.

A window starts at a logged time: position, velocity, attitude and body rates as logged (the
pitch rate ``q`` where the flight logs it, else from the Euler angles' rates; the yaw rate
from them always), the controllers' memory and the servos' filtered positions where
ArduPlane's loops fed the logged state since the flight's start put them
(:func:`controller_track`). Then each 50 Hz loop the rigid body gets the logged
``nav_roll``, ``nav_pitch`` and throttle as last reported. On flights that do not log
``nav_pitch`` (``loiters``, ``zigzag``, the ``sync_*`` ones) its pitch demand is the one
the flown pitch rate implies (:func:`_pitch_demand_flown`): their windows compare roll and
the turn only. The point mass (``flight_model.step``
at the 50 Hz loop's step, its defaults) starts from the same logged state
(``instrumented_flights.logged_state`` with the logged roll rate, pitch and TECS demand) and
gets the logged nav_roll with the logged climb rate as its climb command (its TECS's
height-rate demand is not logged: the logged climb is a generous stand-in) and
AIRSPEED_CRUISE as its speed demand.

Per window, on the window's loop times: model − real roll, pitch, pitch rate ``q``, airspeed
(its change since the window's start: the models' EAS against the logged ``aspd``), climb
rate, and at the window's end the course turned (the velocity's course, model − real).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cache

import numpy as np

from companion.autopilot import rigid_body as rb
from companion.autopilot.flight_model import Airframe, Command, step
from companion.planning.atmosphere import G_MPS2, eas2tas
from tests import instrumented_flights as fl

#: the window (s) and the spacing of window starts (s), as ``fit_airframe``'s turn windows
WINDOW_S = fl.TURN_WINDOW_S
SPACING_S = WINDOW_S / 2.0
LOOP_S = 0.02
#: the controller track's warm-up before the first window (s): several of the rate
#: integrators' time constants
SETTLE_S = 10.0


@dataclass(frozen=True)
class Window:
    """One window's time series on the 50 Hz loop times (``t_s`` from the window's start),
    real and model, degrees and m/s; ``q`` NaN where the flight does not log it."""

    t0_s: float
    t_s: np.ndarray
    real: dict[str, np.ndarray]
    model: dict[str, np.ndarray]

    def error(self, key: str) -> np.ndarray:
        """Model − real; for the airspeed its change since the window's start (the pitot's
        reading and the models' EAS differ by a steady ratio)."""
        e = self.model[key] - self.real[key]
        return e - e[0] if key == "aspd" else e

    @property
    def course_error_deg(self) -> float:
        return float(self.error("course")[-1] - self.error("course")[0])


def has_pitch_demand(f: fl.Flight) -> bool:
    return "nav_pitch" in f.cols


def _held(f: fl.Flight, key: str, t: np.ndarray) -> np.ndarray:
    idx = np.clip(np.searchsorted(f.t_s, t, side="right") - 1, 0, len(f.t_s) - 1)
    return f.cols[key][idx]


def _real(f: fl.Flight, t: np.ndarray) -> dict[str, np.ndarray]:
    c = f.cols
    out = {k: np.interp(t, f.t_s, c[k]) for k in ("roll", "pitch", "aspd", "vu", "p")}
    out["q"] = np.interp(t, f.t_s, c["q"]) if "q" in c else np.full(len(t), np.nan)
    course = np.unwrap(np.arctan2(c["ve"], c["vn"]))
    out["course"] = np.degrees(np.interp(t, f.t_s, course))
    out["load"] = load_factor(t, *(np.interp(t, f.t_s, c[k]) for k in ("vn", "ve", "vu")))
    return out


def load_factor(t: np.ndarray, vn: np.ndarray, ve: np.ndarray, vu: np.ndarray) -> np.ndarray:
    """|dv/dt − g|/g from a velocity series (the specific force the wing and thrust carry,
    in g), the derivative taken over ±0.1 s (the log's 20 Hz rows, smoothed)."""
    w = max(1, int(round(0.1 / float(np.median(np.diff(t))))))
    def d(x: np.ndarray) -> np.ndarray:
        out = np.full(len(x), np.nan)
        out[w:-w] = (x[2 * w:] - x[:-2 * w]) / (t[2 * w:] - t[:-2 * w])
        return out
    return np.sqrt(d(vn) ** 2 + d(ve) ** 2 + (d(vu) + G_MPS2) ** 2) / G_MPS2


def _euler_rates(f: fl.Flight, k: int) -> tuple[float, float]:
    """θ̇ and ψ̇ at row ``k`` (rad/s), central differences over ±2 rows."""
    c, t = f.cols, f.t_s
    a, b = max(k - 2, 0), min(k + 2, len(t) - 1)
    dt = t[b] - t[a]
    yaw = np.unwrap(np.radians(c["yaw"][a:b + 1]))
    return (math.radians(c["pitch"][b] - c["pitch"][a]) / dt, float(yaw[-1] - yaw[0]) / dt)


@dataclass(frozen=True)
class _Log:
    """A flight's columns on a fine grid for interpolation: unwrapped yaw and course, the
    Euler angles' rates."""

    t: np.ndarray
    cols: dict[str, np.ndarray]


@cache
def _log(name: str) -> _Log:
    f = fl.flight(name)
    c, t = f.cols, f.t_s
    cols = {k: c[k] for k in ("roll", "pitch", "u", "vn", "ve", "vu", "p", "aspd")}
    cols["yaw"] = np.degrees(np.unwrap(np.radians(c["yaw"])))
    cols["course"] = np.degrees(np.unwrap(np.arctan2(c["ve"], c["vn"])))
    cols["pitch_dot"] = np.gradient(c["pitch"], t)
    cols["yaw_dot"] = np.gradient(cols["yaw"], t)
    if "q" in c:
        cols["q"] = c["q"]
    cols["nav_pitch"] = c["nav_pitch"] if "nav_pitch" in c else _pitch_demand_flown(f, cols)
    return _Log(t, cols)


def _pitch_demand_flown(f: fl.Flight, cols: dict[str, np.ndarray]) -> np.ndarray:
    """For a flight that does not log TECS's demand: the demand under which ArduPlane's pitch
    angle loop asks for the pitch rate flown (``nav_pitch = θ + τ·(q − turn offset)``,
    PTCH2SRV_TCONST τ, ``rigid_body.pitch_turn_offset_deg_s`` at the logged roll, pitch and
    airspeed; q from the Euler angles' rates), deg."""
    gains = rb.AttitudeGains.from_params(f.meta["params"])
    roll, pitch = np.radians(cols["roll"]), np.radians(cols["pitch"])
    q = np.degrees(np.radians(cols["pitch_dot"]) * np.cos(roll)
                   + np.radians(cols["yaw_dot"]) * np.sin(roll) * np.cos(pitch))
    offset = np.array([rb.pitch_turn_offset_deg_s(r, th, v, eas2tas(fl.HOME_AMSL_M + u), gains)
                       for r, th, v, u in zip(roll, pitch, cols["aspd"], cols["u"])])
    return cols["pitch"] + gains.pitch_tconst_s * (q - offset)


def logged_body(f: fl.Flight, t: float) -> rb.BodyState:
    """The logged state at time ``t`` (interpolated) as the rigid body's: NED velocity,
    attitude, body rates (``q`` logged or, like ``r`` always, from the Euler angles' rates)."""
    log = _log(f.name)

    def at(key: str) -> float:
        return float(np.interp(t, log.t, log.cols[key]))
    roll, pitch, yaw = (math.radians(at(k)) for k in ("roll", "pitch", "yaw"))
    theta_dot, psi_dot = math.radians(at("pitch_dot")), math.radians(at("yaw_dot"))
    q = math.radians(at("q")) if "q" in log.cols else \
        theta_dot * math.cos(roll) + psi_dot * math.sin(roll) * math.cos(pitch)
    r = -theta_dot * math.sin(roll) + psi_dot * math.cos(roll) * math.cos(pitch)
    return rb.BodyState.from_euler(t, (0.0, 0.0, -at("u")), (at("vn"), at("ve"), -at("vu")),
                                   roll, pitch, yaw, (math.radians(at("p")), q, r),
                                   home_amsl_m=fl.HOME_AMSL_M)


def _demand(f: fl.Flight, t: float) -> rb.AttitudeDemand:
    """The logged nav_roll, nav_pitch (or, where not logged, the demand the flown pitch rate
    implies, :func:`_pitch_demand_flown`) and throttle as last reported at ``t``."""
    ta = np.array([t])
    pitch = _held(f, "nav_pitch", ta)[0] if has_pitch_demand(f) else \
        np.interp(ta, f.t_s, _log(f.name).cols["nav_pitch"])[0]
    return rb.AttitudeDemand(math.radians(float(_held(f, "nav_roll", ta)[0])),
                             math.radians(float(pitch)),
                             min(max(float(_held(f, "thr", ta)[0]) / 100.0, 0.0), 1.0))


@dataclass(frozen=True)
class _Track:
    t: np.ndarray
    ctrl: list[rb.ControllerState]
    surfaces: list[rb.Surfaces]


@cache
def controller_track(name: str, gains: rb.AttitudeGains | None = None,
                     model: rb.PlaneModel = rb.PLANE) -> _Track:
    """ArduPlane's attitude loops (``rigid_body.control_step``) fed the logged state and
    demands every 50 Hz loop of the whole flight, and the SITL's servo model fed their
    outputs (``rigid_body.servo_lag``): at each loop time, the controllers' memory (filters,
    integrators) and the filtered surfaces as the real autopilot and SITL had them (as far as
    the models are right) — where a window of the flight starts."""
    f = fl.flight(name)
    gains = gains or rb.AttitudeGains.from_params(f.meta["params"])
    t = np.arange(f.t_s[0], f.t_s[-1], LOOP_S)
    ctrl = rb.ControllerState()
    surf = rb.Surfaces(throttle=float(f.cols["thr"][0]) / 100.0)
    ctrls, surfs = [], []
    for ti in t:
        ctrls.append(ctrl)
        surfs.append(surf)
        out, ctrl = rb.control_step(logged_body(f, float(ti)), ctrl, _demand(f, float(ti)), gains)
        surf = rb.servo_lag(surf, out.surfaces(), LOOP_S, model)
    return _Track(t, ctrls, surfs)


def rigid_body_window(f: fl.Flight, t0: float, gains: rb.AttitudeGains | None = None,
                      model: rb.PlaneModel = rb.PLANE, window_s: float = WINDOW_S) -> Window:
    """The rigid body flown from the logged state at ``t0`` (the loop time at or before it),
    its controllers and servos as :func:`controller_track` has them there."""
    track = controller_track(f.name, gains, model)
    gains = gains or rb.AttitudeGains.from_params(f.meta["params"])
    i0 = max(int(np.searchsorted(track.t, t0, side="right")) - 1, 0)
    t0 = float(track.t[i0])
    n = int(round(window_s / LOOP_S))
    tt = t0 + LOOP_S * np.arange(n + 1)
    body = replace(logged_body(f, t0), surfaces=track.surfaces[i0])
    ctrl = track.ctrl[i0]
    rows = []
    for i in range(n + 1):
        roll, pitch, _ = body.euler_rad
        vn, ve, vd = body.velocity_ned_mps
        rows.append((math.degrees(roll), math.degrees(pitch), math.degrees(body.gyro_rad_s[1]),
                     math.degrees(body.gyro_rad_s[0]), body.eas_mps, -vd,
                     math.degrees(math.atan2(ve, vn)), vn, ve))
        if i < n:
            body, ctrl, _ = rb.fly(body, ctrl, _demand(f, float(tt[i])), gains, model)
    a = np.array(rows)
    real = _real(f, tt)
    course = np.degrees(np.unwrap(np.radians(a[:, 6])))
    course += 360.0 * np.round((real["course"][0] - course[0]) / 360.0)
    return Window(t0, tt - t0, real, {"roll": a[:, 0], "pitch": a[:, 1], "q": a[:, 2],
                                      "p": a[:, 3], "aspd": a[:, 4], "vu": a[:, 5],
                                      "course": course,
                                      "load": load_factor(tt, a[:, 7], a[:, 8], a[:, 5])})


def point_mass_window(f: fl.Flight, t0: float, airframe: Airframe | None = None,
                      window_s: float = WINDOW_S) -> Window:
    """The point mass flown from the logged row at or after ``t0``."""
    af = airframe or Airframe()
    par = f.params()
    c = f.cols
    k = min(int(np.searchsorted(f.t_s, t0)), len(f.t_s) - 1)
    t0 = float(f.t_s[k])
    n = int(round(window_s / LOOP_S))
    tt = t0 + LOOP_S * np.arange(n + 1)
    speed = math.sqrt(c["ve"][k] ** 2 + c["vn"][k] ** 2 + c["vu"][k] ** 2)
    bank = G_MPS2 * math.tan(math.radians(c["roll"][k]))
    pitch = math.radians(c["pitch"][k])
    demand = math.radians(c["nav_pitch"][k]) if has_pitch_demand(f) else pitch
    state = replace(fl.logged_state(f, k, af), roll_rate_rad_s=math.radians(c["p"][k]),
                    pitch_rad=pitch, path_rad=math.asin(max(-1.0, min(1.0, c["vu"][k] / speed))),
                    pitch_demand_rad=demand, turn_deficit_mps2=af.excess_gain * bank,
                    bank_accel_mps2=bank)
    nav_roll = np.radians(_held(f, "nav_roll", tt))
    climb = _held(f, "vu", tt)
    rows = []
    for i in range(n + 1):
        tas = state.eas_mps * af.airspeed_ratio * eas2tas(par.home_amsl_m + state.up_m)
        rows.append((math.degrees(state.roll_rad), math.degrees(state.pitch_rad),
                     state.eas_mps * af.airspeed_ratio, state.climb_rate_mps,
                     math.degrees(state.heading_rad), tas))
        horizontal = math.sqrt(max(tas * tas - state.climb_rate_mps ** 2, 0.0))
        rows[-1] += (horizontal * math.cos(state.heading_rad),
                     horizontal * math.sin(state.heading_rad))
        if i < n:
            cmd = Command(float(nav_roll[i]), float(np.clip(climb[i], -par.climb_max_mps,
                                                           par.climb_max_mps)),
                          par.airspeed_cruise_mps, par.roll_time_const_s,
                          par.roll_rate_max_rad_s, par.tecs_time_const_s, par.climb_max_mps)
            state = step(state, cmd, LOOP_S, af, par.home_amsl_m)
    a = np.array(rows)
    real = _real(f, tt)
    course = np.degrees(np.unwrap(np.radians(a[:, 4])))
    course += 360.0 * np.round((real["course"][0] - course[0]) / 360.0)
    pitch_rate = np.r_[np.diff(a[:, 1]) / LOOP_S, np.nan]  # its pitch's rate (no body q)
    return Window(t0, tt - t0, real, {"roll": a[:, 0], "pitch": a[:, 1], "q": pitch_rate,
                                      "aspd": a[:, 2], "vu": a[:, 3], "course": course,
                                      "p": np.full(len(tt), np.nan),
                                      "load": load_factor(tt, a[:, 6], a[:, 7], a[:, 3])})


def window_starts(f: fl.Flight, spacing_s: float = SPACING_S, window_s: float = WINDOW_S
                  ) -> list[float]:
    """Times every ``spacing_s`` from the flight's start, each with a whole window after it,
    the first after ``SETTLE_S`` (the controller track's integrators warm)."""
    t = f.t_s
    return [float(x) for x in np.arange(t[0] + SETTLE_S, t[-1] - window_s - 0.5, spacing_s)]


def rms(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if len(a) else float("nan")


def summary(windows: list[Window]) -> dict[str, float]:
    """RMS over every window's samples of each error, and of the windows' course errors."""
    out = {k: rms(np.concatenate([w.error(k) for w in windows]))
           for k in ("roll", "pitch", "q", "aspd", "vu")}
    out["course"] = rms(np.array([w.course_error_deg for w in windows]))
    return out


def roll_ins(f: fl.Flight, min_bank_deg: float = 45.0, min_rate_deg_s: float = 40.0,
             separation_s: float = 4.0) -> list[float]:
    """Rows where a steep roll-in starts: the logged roll rate passes ``min_rate_deg_s`` on
    the way to a bank beyond ``min_bank_deg`` within 1.5 s (the row 0.3 s before the rate
    first passes it), at least ``separation_s`` apart."""
    c, t = f.cols, f.t_s
    out: list[int] = []
    for k in range(1, len(t)):
        if abs(c["p"][k]) < min_rate_deg_s or abs(c["p"][k - 1]) >= min_rate_deg_s:
            continue
        ahead = (t > t[k]) & (t < t[k] + 1.5)
        if not ahead.any() or np.max(np.abs(c["roll"][ahead])) < min_bank_deg:
            continue
        k0 = int(np.searchsorted(t, t[k] - 0.3))
        if out and t[k0] - t[out[-1]] < separation_s:
            continue
        out.append(k0)
    return [float(t[k]) for k in out if t[k] > t[0] + SETTLE_S]
