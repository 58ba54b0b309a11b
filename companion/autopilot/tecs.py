"""ArduPlane's total energy controller (AP_TECS) for the rigid-body plane: pitch and throttle
demands from a height and an airspeed demand, reimplemented from ``libraries/AP_TECS/
AP_TECS.cpp`` (GPL; read, not copied) for what an AUTO mission above the ground uses — no
takeoff, landing, flare, gliding, VTOL, synthetic airspeed or underspeed/bad-descent
recovery. An airspeed sensor is in use (ARSPD_USE 1 in ``plane.parm``).

- :func:`update_50hz` (``AP_TECS::update_50hz``, ``_update_speed``): the climb rate from the
  navigation's velocity, the rate of the speed along the nose from the accelerometer (a
  5-sample average, and its TECS_TIME_CONST low pass), the airspeed's complementary filter
  (TECS_SPD_OMEGA) and the top speed TASmax that shrinks while the throttle sits at its top;
- :func:`update_pitch_throttle` (10 Hz, ``update_pitch_throttle``): the height demand held
  while the pitch or throttle is clipped, ``_update_speed_demand``, ``_update_height_demand``
  (two-point average, climb/sink rate limits with their scalers, the TECS_HDEM_TCONST lag),
  ``_update_energies``, ``_update_pitch`` (the energy balance over TECS_TIME_CONST, its
  damping TECS_PTCH_DAMP and integrators, the limits and TECS_VERT_ACC's rate limit) and
  ``_update_throttle_with_airspeed`` (the total energy's PD over TECS_TIME_CONST with
  TECS_THR_DAMP and TECS_RLL2THR's bank feed-forward, the integrator, THR_SLEWRATE, the
  limits).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from companion.autopilot.flight_model import _positive, slot_writer
from companion.planning.atmosphere import G_MPS2


@dataclass(frozen=True, slots=True)
class TecsParams:
    """TECS_* at the firmware's defaults (TECS_PITCH_MAX 15°, TECS_PITCH_MIN 0 → PTCH_LIM_MIN_DEG),
    and the aircraft parameters TECS reads, at ``plane.parm``'s values."""

    time_const_s: float = 5.0  #: TECS_TIME_CONST
    thr_damp: float = 0.5  #: TECS_THR_DAMP
    integ_gain: float = 0.3  #: TECS_INTEG_GAIN
    vert_acc_mps2: float = 7.0  #: TECS_VERT_ACC
    spd_omega: float = 2.0  #: TECS_SPD_OMEGA
    roll_comp: float = 10.0  #: TECS_RLL2THR
    spd_weight: float = 1.0  #: TECS_SPDWEIGHT
    ptch_damp: float = 0.3  #: TECS_PTCH_DAMP
    climb_max_mps: float = 5.0  #: TECS_CLMB_MAX
    sink_min_mps: float = 2.0  #: TECS_SINK_MIN
    sink_max_mps: float = 5.0  #: TECS_SINK_MAX
    hdem_tconst_s: float = 3.0  #: TECS_HDEM_TCONST
    pitch_max_deg: float = 15.0  #: TECS_PITCH_MAX (or PTCH_LIM_MAX_DEG when 0)
    pitch_min_deg: float = -20.0  #: TECS_PITCH_MIN (or PTCH_LIM_MIN_DEG when 0)
    throttle_cruise_pct: float = 50.0  #: TRIM_THROTTLE
    throttle_slew_pct_s: float = 100.0  #: THR_SLEWRATE
    throttle_max: float = 1.0  #: THR_MAX / 100
    throttle_min: float = 0.0  #: THR_MIN / 100
    airspeed_min_mps: float = 10.0
    airspeed_max_mps: float = 30.0
    airspeed_cruise_mps: float = 22.0

    def __post_init__(self) -> None:
        for name in ("time_const_s", "spd_omega", "climb_max_mps", "sink_max_mps",
                     "hdem_tconst_s", "airspeed_min_mps", "airspeed_max_mps",
                     "airspeed_cruise_mps"):
            _positive(name, getattr(self, name))
        if not self.pitch_min_deg < self.pitch_max_deg:
            raise ValueError("pitch_min_deg must be below pitch_max_deg")
        if not 0.0 <= self.throttle_min < self.throttle_max <= 1.0:
            raise ValueError("throttle limits must satisfy 0 ≤ min < max ≤ 1")

    @classmethod
    def from_params(cls, params: Mapping[str, float]) -> TecsParams:
        """From an autopilot's parameter values (ArduPlane's names); a name not given keeps
        the default. TECS_PITCH_MAX/MIN of 0 fall back to PTCH_LIM_MAX_DEG/MIN_DEG."""
        d = cls()

        def g(name: str, default: float) -> float:
            return float(params.get(name, default))
        pmax = g("TECS_PITCH_MAX", d.pitch_max_deg)
        pmin = g("TECS_PITCH_MIN", 0.0)
        return cls(g("TECS_TIME_CONST", d.time_const_s), g("TECS_THR_DAMP", d.thr_damp),
                   g("TECS_INTEG_GAIN", d.integ_gain), g("TECS_VERT_ACC", d.vert_acc_mps2),
                   g("TECS_SPD_OMEGA", d.spd_omega), g("TECS_RLL2THR", d.roll_comp),
                   g("TECS_SPDWEIGHT", d.spd_weight), g("TECS_PTCH_DAMP", d.ptch_damp),
                   g("TECS_CLMB_MAX", d.climb_max_mps), g("TECS_SINK_MIN", d.sink_min_mps),
                   g("TECS_SINK_MAX", d.sink_max_mps), g("TECS_HDEM_TCONST", d.hdem_tconst_s),
                   pmax if pmax != 0.0 else g("PTCH_LIM_MAX_DEG", 25.0),
                   pmin if pmin != 0.0 else g("PTCH_LIM_MIN_DEG", d.pitch_min_deg),
                   g("TRIM_THROTTLE", d.throttle_cruise_pct),
                   g("THR_SLEWRATE", d.throttle_slew_pct_s), g("THR_MAX", 100.0) / 100.0,
                   max(0.0, g("THR_MIN", 0.0)) / 100.0, g("AIRSPEED_MIN", d.airspeed_min_mps),
                   g("AIRSPEED_MAX", d.airspeed_max_mps),
                   g("AIRSPEED_CRUISE", d.airspeed_cruise_mps))


#: the firmware's TECS defaults with ``plane.parm``'s aircraft values
DEFAULTS = TecsParams()


@dataclass(frozen=True, slots=True)
class TecsState:
    """AP_TECS's memory. Heights in metres above home, speeds TAS in m/s, angles in radians,
    throttle 0..1."""

    # the 50 Hz estimates
    climb_rate_mps: float
    tas_mps: float
    integ_dtas_mps2: float = 0.0
    vel_dot_samples: tuple[float, ...] = ()
    vel_dot_mps2: float = 0.0
    vel_dot_lpf_mps2: float = 0.0
    tas_max_mps: float = math.inf
    # the 10 Hz controller
    hgt_dem_in_prev_m: float = 0.0
    hgt_dem_rate_ltd_m: float = 0.0
    hgt_dem_lpf_m: float = 0.0
    hgt_dem_prev_m: float = 0.0
    max_climb_scaler: float = 1.0
    max_sink_scaler: float = 1.0
    tas_dem_adj_mps: float = 0.0
    tas_rate_dem_lpf_mps2: float = 0.0
    ste_dot_err_last: float = 0.0
    integ_thr: float = 0.0
    last_throttle_dem: float = 0.5
    integ_seb_dot: float = 0.0
    integ_ke: float = 0.0
    pitch_dem_unc_rad: float = 0.0
    pitch_dem_rad: float = 0.0
    throttle_dem: float = 0.5
    thr_clip: int = 0  #: −1 at THR_MIN, +1 at THR_MAX
    seb_dot_clip: int = 0

    def __post_init__(self) -> None:
        # one sum is finite when every term is (the names one by one when it is not)
        if math.isfinite(self.climb_rate_mps + self.tas_mps + self.integ_thr + self.integ_seb_dot
                         + self.integ_ke + self.pitch_dem_rad + self.throttle_dem):
            return
        for name in ("climb_rate_mps", "tas_mps", "integ_thr", "integ_seb_dot", "integ_ke",
                     "pitch_dem_rad", "throttle_dem"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")


#: ``TecsState(*values)``, written into its slots (``flight_model.slot_writer``)
_new_state = slot_writer(TecsState)


def start(height_m: float, climb_rate_mps: float, tas_mps: float, pitch_rad: float,
          params: TecsParams = DEFAULTS) -> TecsState:
    """``_initialise_states`` on the first update: the height demand filters at the height,
    the integrators empty, the pitch demand at the pitch, the throttle at TRIM_THROTTLE, the
    TAS estimate at the airspeed sensor's EAS times EAS2TAS (``tas_mps``)."""
    thr = params.throttle_cruise_pct / 100.0
    return TecsState(climb_rate_mps, max(tas_mps, 3.0), hgt_dem_in_prev_m=height_m,
                     hgt_dem_rate_ltd_m=height_m, hgt_dem_lpf_m=height_m,
                     hgt_dem_prev_m=height_m, tas_dem_adj_mps=tas_mps,
                     last_throttle_dem=thr, throttle_dem=thr, pitch_dem_unc_rad=pitch_rad,
                     pitch_dem_rad=pitch_rad)


def update_50hz(s: TecsState, climb_rate_mps: float, eas_mps: float, eas2tas: float,
                accel_along_nose_mps2: float, params: TecsParams = DEFAULTS,
                dt_s: float = 0.02, controller_dt_s: float = 0.1) -> TecsState:
    """``update_50hz``/``_update_speed``: ``accel_along_nose_mps2`` is the accelerometer's x
    plus gravity's share along the nose (``dcm.c.x·g + accel.x``), averaged over 5 samples;
    the TAS estimate follows the airspeed sensor through the complementary filter; TASmax
    shrinks toward the cruise speed at half the sink rate's energy rate while the throttle
    is at its top, and grows back otherwise (stepped, as AP_TECS does, by the 10 Hz
    controller's period ``controller_dt_s`` at each 50 Hz update)."""
    samples = (s.vel_dot_samples + (accel_along_nose_mps2,))[-5:]
    vel_dot = sum(samples) / len(samples)
    alpha = dt_s / (dt_s + params.time_const_s)
    vel_dot_lpf = s.vel_dot_lpf_mps2 * (1.0 - alpha) + vel_dot * alpha
    tas_floor = params.airspeed_min_mps * eas2tas
    ste_dot_min = -params.sink_min_mps * G_MPS2
    ste_dot_max = params.climb_max_mps * s.max_climb_scaler * G_MPS2
    tas_max = s.tas_max_mps
    if not math.isfinite(tas_max):
        tas_max = params.airspeed_max_mps * eas2tas
    elif s.thr_clip > 0:
        tas_max = max(tas_max + controller_dt_s * 0.5 * ste_dot_min / max(s.tas_mps, tas_floor),
                      params.airspeed_cruise_mps * eas2tas)
    else:
        tas_max += controller_dt_s * 0.5 * ste_dot_max / max(s.tas_mps, tas_floor)
    tas_max = min(tas_max, params.airspeed_max_mps * eas2tas)
    err = eas_mps * eas2tas - s.tas_mps
    integ = s.integ_dtas_mps2 + err * params.spd_omega ** 2 * dt_s
    tas = max(s.tas_mps + (integ + vel_dot + err * params.spd_omega * 1.4142) * dt_s, 3.0)
    # the 50 Hz estimates (TecsState's first seven fields) new, the 10 Hz controller's kept,
    # written into the slots (dataclasses.replace, or the frozen constructor, costs more than
    # the rest of the update)
    return _new_state((climb_rate_mps, tas, integ, samples, vel_dot, vel_dot_lpf, tas_max,
                       s.hgt_dem_in_prev_m, s.hgt_dem_rate_ltd_m, s.hgt_dem_lpf_m,
                       s.hgt_dem_prev_m, s.max_climb_scaler, s.max_sink_scaler,
                       s.tas_dem_adj_mps, s.tas_rate_dem_lpf_mps2, s.ste_dot_err_last,
                       s.integ_thr, s.last_throttle_dem, s.integ_seb_dot, s.integ_ke,
                       s.pitch_dem_unc_rad, s.pitch_dem_rad, s.throttle_dem, s.thr_clip,
                       s.seb_dot_clip))


def update_pitch_throttle(s: TecsState, height_demand_m: float, eas_demand_mps: float,
                          height_m: float, eas2tas: float, roll_rad: float, nav_roll_rad: float,
                          params: TecsParams = DEFAULTS, dt_s: float = 0.1) -> TecsState:
    """One 10 Hz ``update_pitch_throttle`` (AUTO, above the ground): the new pitch demand
    (``pitch_dem_rad``) and throttle (``throttle_dem``) in the returned state.
    ``nav_roll_rad`` gives the load factor ArduPlane passes for its stall prevention
    (``Plane::update_load_factor``: ``1/cos(nav_roll)``, the bank taken at most 85°; TECS
    raises TASmin by its square root); ``roll_rad`` the attitude TECS_RLL2THR compensates."""
    p = params
    dt = dt_s
    tc = p.time_const_s
    # the height demand held while the climb or descent is clipped
    climb_clip = s.pitch_dem_unc_rad > math.radians(p.pitch_max_deg) or s.thr_clip > 0
    sink_clip = s.pitch_dem_unc_rad < math.radians(p.pitch_min_deg) or s.thr_clip < 0
    hgt_in = height_demand_m
    if (climb_clip and hgt_in > s.hgt_dem_in_prev_m) or (sink_clip
                                                         and hgt_in < s.hgt_dem_in_prev_m):
        hgt_in = s.hgt_dem_in_prev_m
    pitch_max = math.radians(p.pitch_max_deg)
    pitch_min = math.radians(p.pitch_min_deg)
    thr_max, thr_min = p.throttle_max, p.throttle_min
    climb_limit = p.climb_max_mps * s.max_climb_scaler
    sink_limit = p.sink_max_mps * s.max_sink_scaler
    ste_dot_max = climb_limit * G_MPS2
    ste_dot_min = -p.sink_min_mps * G_MPS2
    ste_dot_neg_max = -p.sink_max_mps * G_MPS2
    # _update_speed_demand (the TAS limits of _update_speed, stall prevention included)
    load = 1.0 / math.cos(min(abs(nav_roll_rad), math.radians(85.0)))
    tas_min = p.airspeed_min_mps * eas2tas * math.sqrt(load)
    tas_max = max(s.tas_max_mps if math.isfinite(s.tas_max_mps)
                  else p.airspeed_max_mps * eas2tas, tas_min)
    tas_dem = min(max(eas_demand_mps * eas2tas, tas_min), tas_max)
    tas_cruise = p.airspeed_cruise_mps * eas2tas
    rate_max = 0.5 * ste_dot_max / s.tas_mps
    neg_max = 0.9 * ste_dot_neg_max / tas_max
    neg_cruise = 0.9 * ste_dot_min / tas_cruise
    if tas_max == tas_cruise:  # linear_interpolate over no span: the low end up to it
        rate_min = neg_max if s.tas_mps <= tas_max else neg_cruise
    else:
        frac = min(max((s.tas_mps - tas_max) / (tas_cruise - tas_max), 0.0), 1.0)
        rate_min = neg_max + (neg_cruise - neg_max) * frac
    prev = s.tas_dem_adj_mps
    if tas_dem - prev > rate_max * dt:
        adj, tas_rate_dem = prev + rate_max * dt, rate_max
    elif tas_dem - prev < rate_min * dt:
        adj, tas_rate_dem = prev + rate_min * dt, rate_min
    else:
        adj, tas_rate_dem = tas_dem, (tas_dem - prev) / dt
    alpha = dt / (dt + tc)
    tas_rate_lpf = s.tas_rate_dem_lpf_mps2 * (1.0 - alpha) + tas_rate_dem * alpha
    adj = min(max(adj, tas_min), tas_max)
    # _update_height_demand
    hgt_dem_avg = 0.5 * (hgt_in + s.hgt_dem_in_prev_m)
    ltd = s.hgt_dem_rate_ltd_m
    if hgt_dem_avg - ltd > climb_limit * dt:
        ltd += climb_limit * dt
    elif hgt_dem_avg - ltd < -sink_limit * dt:
        ltd -= sink_limit * dt
    else:
        ltd = hgt_dem_avg
    coef = min(dt / (dt + max(p.hdem_tconst_s, dt)), 1.0)
    hgt_rate_dem = (ltd - s.hgt_dem_lpf_m) / p.hdem_tconst_s
    lpf = ltd * coef + (1.0 - coef) * s.hgt_dem_lpf_m
    hgt_dem = lpf
    max_climb_cond = s.pitch_dem_unc_rad > pitch_max or s.seb_dot_clip > 0 or s.thr_clip > 0
    max_sink_cond = s.pitch_dem_unc_rad < pitch_min or s.seb_dot_clip < 0 or s.thr_clip < 0
    a_h = dt / max(dt + p.hdem_tconst_s, dt)
    climb_scaler, sink_scaler = s.max_climb_scaler, s.max_sink_scaler
    if max_climb_cond and hgt_dem > s.hgt_dem_prev_m:
        climb_scaler *= 1.0 - a_h
    elif max_sink_cond and hgt_dem < s.hgt_dem_prev_m:
        sink_scaler *= 1.0 - a_h
    else:
        climb_scaler = climb_scaler * (1.0 - a_h) + a_h
        sink_scaler = sink_scaler * (1.0 - a_h) + a_h
    # _update_energies
    spe_dem = hgt_dem * G_MPS2
    ske_dem = 0.5 * adj * adj
    ske_dot_dem = s.tas_mps * (tas_rate_dem - tas_rate_lpf)
    spe_est = height_m * G_MPS2
    ske_est = 0.5 * s.tas_mps * s.tas_mps
    spe_dot = s.climb_rate_mps * G_MPS2
    ske_dot = s.tas_mps * (s.vel_dot_mps2 - s.vel_dot_lpf_mps2)
    # _update_pitch
    ske_w = min(max(p.spd_weight, 0.0), 2.0)
    spe_w = min(2.0 - ske_w, 1.0)
    ske_w = min(ske_w, 1.0)
    seb_error = (spe_dem * spe_w - ske_dem * ske_w) - (spe_est * spe_w - ske_est * ske_w)
    seb_dot_dem = hgt_rate_dem * G_MPS2 * spe_w + seb_error / tc
    seb_clip = 0
    if seb_dot_dem < -p.sink_max_mps * G_MPS2:
        seb_dot_dem, seb_clip = -p.sink_max_mps * G_MPS2, -1
    elif seb_dot_dem > p.climb_max_mps * G_MPS2:
        seb_dot_dem, seb_clip = p.climb_max_mps * G_MPS2, 1
    seb_dot_error = seb_dot_dem - (spe_dot * spe_w - ske_dot * ske_w)
    total = seb_dot_dem + seb_dot_error * p.ptch_damp
    gain_inv = s.tas_mps * G_MPS2
    i_min = gain_inv * (pitch_min - math.radians(5.0)) - total
    i_max = gain_inv * (pitch_max + math.radians(5.0)) - total
    span = i_max - i_min
    delta = min(max(seb_dot_error * p.integ_gain * dt, -0.1 * span), 0.1 * span)
    unc = (total + s.integ_seb_dot + delta + s.integ_ke) / gain_inv
    integ_seb, integ_ke = s.integ_seb_dot, s.integ_ke
    if (unc > pitch_max and delta > 0.0) or (unc < pitch_min and delta < 0.0):
        fade = 1.0 - dt / (dt + tc)
        integ_seb *= fade
        integ_ke *= fade
    else:
        integ_seb += delta
        integ_ke += (ske_est - ske_dem) * ske_w * dt / tc
    integ_seb = min(max(integ_seb, i_min), i_max)
    ke_lim = 0.25 * (pitch_max - pitch_min) * gain_inv
    integ_ke = min(max(integ_ke, -ke_lim), ke_lim)
    unc = (total + integ_seb + integ_ke) / gain_inv
    pitch_dem = min(max(unc, pitch_min), pitch_max)
    step = dt * p.vert_acc_mps2 / s.tas_mps
    pitch_dem = min(max(pitch_dem, s.pitch_dem_rad - step), s.pitch_dem_rad + step)
    # _update_throttle_with_airspeed
    spe_err_max = max(ske_est - 0.5 * tas_min * tas_min, 0.0)
    spe_err_min = min(ske_est - 0.5 * tas_max * tas_max, 0.0)
    spe_dot_dem = (spe_dem - spe_est) / tc
    ste_error = min(max(spe_dem - spe_est, spe_err_min), spe_err_max) + ske_dem - ske_est
    ste_dot_dem = min(max(spe_dot_dem + ske_dot_dem, ste_dot_min), ste_dot_max)
    ste_dot_error = ste_dot_dem - spe_dot - ske_dot
    filt = 2.0 * dt
    ste_dot_error = filt * ste_dot_error + (1.0 - filt) * s.ste_dot_err_last
    k_thr2ste = (ste_dot_max - ste_dot_min) / (thr_max - thr_min)
    k_ste2thr = 1.0 / (tc * k_thr2ste)
    cos2 = min(max(math.cos(roll_rad) ** 2, 0.1), 1.0)
    ste_dot_dem += p.roll_comp * (1.0 / cos2 - 1.0)
    ff = p.throttle_cruise_pct / 100.0 + ste_dot_dem / k_thr2ste
    thr = (ste_error + ste_dot_error * p.thr_damp) * k_ste2thr + ff
    amp = 0.5 * (thr_max - thr_min)
    i_hi = min(max(thr_max - thr + 0.1, -amp), amp)
    i_lo = min(max(thr_min - thr - 0.1, -amp), amp)
    integ_thr = min(max(s.integ_thr + ste_error * p.integ_gain * dt * k_ste2thr, i_lo), i_hi)
    last = s.last_throttle_dem
    if p.throttle_slew_pct_s != 0.0:
        incr = dt * (thr_max - thr_min) * p.throttle_slew_pct_s * 0.01
        thr = min(max(thr, last - incr), last + incr)
        last = thr
    thr += integ_thr
    clip = 1 if thr > thr_max else -1 if thr < thr_min else 0
    thr = min(max(thr, thr_min), thr_max)
    # the 50 Hz estimates kept, the 10 Hz controller's fields (all of them) new
    return _new_state((s.climb_rate_mps, s.tas_mps, s.integ_dtas_mps2, s.vel_dot_samples,
                       s.vel_dot_mps2, s.vel_dot_lpf_mps2, s.tas_max_mps, hgt_in, ltd, lpf,
                       hgt_dem, climb_scaler, sink_scaler, adj, tas_rate_lpf, ste_dot_error,
                       integ_thr, last, integ_seb, integ_ke, unc, pitch_dem, thr, clip,
                       seb_clip))
