"""``sync``'s forecast held to real flights of its own uploads: ``tests/data/real-sync/``, kept
by ``tools/digest_real_sync.py`` from the real tier (``sitl_tests/real``, ArduPlane V4.7.0-dev
SITL built from upstream 90700977c553, ``plane`` model, the Tracking mission synced with
sensor range 40 m, flown in AUTO at speedup 10).

The mission as the real autopilot stored it is flown again by the models (the forecast's own
code, ``service.mission_sync.predicted``, with the parameters sync read from the vehicle) and
compared with what ``companion replay`` measured on the real flight, over the same window
(from reaching the item nearest the first corner, the lead-in, to the path's end): every
corner within 3 m, cross-track RMS within 20 % (issue 8's tolerance for the simulator). Both
forecast models: the rigid body (``sync``'s default, nothing fitted, no gap added) and the
point mass (``--forecast-model point-mass``), whose RMS forecast is the models' with their own
error against the real plane in quadrature, as ``sync`` adds it at the flight's settings
(``Prediction.expected_rms_m``). The
models launch as the real SITL did: along its home heading, north (``sitl_tests/real``'s
``HOME``; the recorded climb-outs run 0.1–0.9° west of north), not toward the first waypoint
as ``sync`` assumes without it.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pytest

from companion.autopilot.flight_model import encoder_airframe, real_plane_gap_m
from companion.autopilot.guidance_plan import GuidanceSettings, bank_for_radius, derive
from companion.autopilot.parameters import resolve
from companion.autopilot.predict import MODELS, POINT_MASS, RIGID_BODY, Prediction
from companion.mission.convert import Home
from companion.mission.formats import read_items_json
from companion.service.mission_sync import planning_radius, predicted

DATA = Path(__file__).resolve().parent / "data" / "real-sync"
#: the real SITL's launch heading (compass, radians): north
LAUNCH_HEADING_RAD = 0.0
FLIGHTS = sorted(p.name for p in DATA.iterdir() if p.is_dir())
#: flights whose forecast misses the real flight (strict xfail: a fix shows up). Since the
#: airframe carries the energy TECS's bank compensation puts in (the speed and climb the real
#: plane gains rolling into a steep turn; tests/test_real_instrumented.py) every upload at the
#: defaults is forecast within 16 % (were 10–25 % low: ``sync_model2_*``, ``sync_closedloop_*``,
#: ``sync_fit2_period15`` and ``sync_l1radius2_period15`` were misses); with the roll loop as
#: ArduPlane's (its rate target filter and one control loop's latency: the overshoot of a
#: steep roll-in) and its pitch loop (the nose the pitch controller's turn offset raises,
#: TECS's pitch loop) the NAVL1_PERIOD 7 ones within 20 %, the upload of 2026-12-13
#: (``sync_period7``) at +13.3 % (was +20.1 %, a miss; +18.7 % with the roll loop alone),
#: all but one: the upload made against the closed-loop fit's airframe, whose quick
#: corrections the real plane flew wider than either model does.
#: Since the encoder pre-compensates the arcs at the look-ahead against the airframe with the
#: bank's energy (before the roll and pitch loops) and the points' height too
#: (``sync_precomp3d_*``, 2026-12-24), the models' flight at the defaults is little more than
#: their own residual (0.70 m for 1.11 m flown, 37 % low); the forecast adds the models' own
#: error against the real plane in quadrature (0.83 m, measured on other flights:
#: ``tests/test_forecast_floor.py``): 1.08 m. At NAVL1_PERIOD 7 (points placed for the airframe
#: of before, which the forecast's airframe flies 0.8 m from: no gap added) it holds: 1.13 m
#: for 1.13 m (+22 % and w4 3.1 m with the roll loop of before).
MISSES = {(POINT_MASS, "sync_fit2_period7"): "RMS forecast 0.93 m, flown 1.75 m",
          #: the rigid body is high at NAVL1_PERIOD 7 (13 % on average over the ten, 1.7 % at
          #: 15); its calibration flights at 7, flown from the real plane's logged state, are
          #: within −6…+5 %: the forecast's start (the point mass's takeoff, handed over
          #: level) is the suspect
          (RIGID_BODY, "sync_energy_period7"): "RMS forecast 1.85 m, flown 1.41 m",
          (RIGID_BODY, "sync_model2_period7"): "RMS forecast 1.60 m, flown 1.25 m"}


def real_gap_m(resolved, altitude_amsl_m: float) -> float:
    """What ``sync`` adds for the models' own error against the real plane at these settings:
    the gap of the airframe its encoder flies today (``plan_upload``, the flyable shape)."""
    settings = GuidanceSettings.from_ardupilot(resolved.values)
    guidance = derive(settings, altitude_amsl_m)
    radius_m = planning_radius(guidance, settings, "flyable").radius_m
    return real_plane_gap_m(encoder_airframe(bank_for_radius(radius_m,
                                                             guidance.groundspeed_mps)))


def _flight(model: str, name: str):
    if (model, name) in MISSES:
        return pytest.param(model, name, marks=pytest.mark.xfail(strict=True,
                                                                 reason=MISSES[model, name]))
    return pytest.param(model, name)


def test_there_are_real_flights_at_two_periods() -> None:
    periods = {json.loads((DATA / n / "sync.json").read_text())["guidance"]["params"]
               ["NAVL1_PERIOD"] for n in FLIGHTS}
    assert len(periods) >= 2


@functools.cache
def _forecast(name: str, model: str = POINT_MASS) -> tuple[Prediction, dict, dict]:
    """The forecast of flight ``name`` (as sync makes it today with ``model``, its
    document's fields fresh), the document and the real flight's replay."""
    d = DATA / name
    doc = json.loads((d / "sync.json").read_text())
    flown = json.loads((d / "replay.json").read_text())
    original = read_items_json(d / "original.json").mission
    stored = read_items_json(d / "stored.json").mission
    resolved = resolve("ardupilot", doc["guidance"]["params"])
    fresh = {"path": doc["path"], "waypoints": [{"index": w["index"]}
                                                for w in doc["waypoints"]]}
    altitude_amsl_m = doc["guidance"]["altitude_amsl_m"]
    p = predicted(fresh, original, stored, resolved, altitude_amsl_m,
                  launch_heading_rad=LAUNCH_HEADING_RAD,
                  real_gap_m=real_gap_m(resolved, altitude_amsl_m) if model == POINT_MASS
                  else 0.0, model=model)
    assert p is not None and p.completed and p.model == model
    assert Home.of(original[0]).alt_amsl_m == pytest.approx(584.0, abs=1.0)
    return p, fresh, flown


@pytest.mark.parametrize(("model", "name"), [_flight(m, n) for m in MODELS for n in FLIGHTS])
def test_forecast_within_3_m_per_corner_and_20_percent_rms_of_the_real_flight(
        model: str, name: str) -> None:
    p, fresh, flown = _forecast(name, model)
    real = {w["index"]: w["flown_closest_m"] for w in flown["waypoints"]}
    misses = [f"corner {w['index']}: forecast {w['predicted_closest_m']:.2f} m, flown "
              f"{real[w['index']]:.2f} m" for w in fresh["waypoints"]
              if abs(w["predicted_closest_m"] - real[w["index"]]) > 3.0]
    rms = flown["cross_track_m"]["rms"]
    if abs(p.expected_rms_m - rms) > 0.2 * rms:
        misses.append(f"RMS: forecast {p.expected_rms_m:.2f} m (the models "
                      f"{p.crosstrack_rms_m:.2f} m), flown {rms:.2f} m")
    assert not misses, misses


def test_the_maximum_forecast_adds_the_gap_and_holds_to_the_real_flights() -> None:
    """``predicted_cross_track_m.max`` is the models' maximum plus their own error against the
    real plane (``Prediction.expected_max_m``), added, not in quadrature like the RMS (a
    maximum is one point, where the two errors add). Over the
    flights whose forecast carries the gap (the NAVL1_PERIOD 15 uploads, 13) it was measured
    within −24…+9 % of the flown maximum and 5.4 % off on average, where the models' maximum
    alone is −42…+5 % (7.6 %, low on 12 of 13) and in quadrature −39…+5 %: each within 25 %,
    and closer on average than the models' alone."""
    rows = [(p, flown["cross_track_m"]["max"]) for p, _, flown in map(_forecast, FLIGHTS)
            if p.real_gap_m > 0.0]
    assert len(rows) >= 10
    assert all(p.expected_max_m == p.crosstrack_max_m + p.real_gap_m for p, _ in rows)
    off = [(p.expected_max_m - real) / real for p, real in rows]
    models_off = [(p.crosstrack_max_m - real) / real for p, real in rows]
    assert max(map(abs, off)) <= 0.25, off
    assert sum(map(abs, off)) < sum(map(abs, models_off)), (off, models_off)


def test_the_rigid_body_forecasts_the_defaults_closer_than_the_point_mass() -> None:
    """Why sync forecasts with the rigid body: on the NAVL1_PERIOD 15 uploads (13) its RMS
    forecast, with no gap added, is closer to the flown one than the point mass's with its gap
    on average (measured 1.7 % against 9.3 %, benchmarks/rigid_body_forecast.py), and never
    as far off as the point mass at worst."""
    names = [n for n in FLIGHTS if _forecast(n)[0].period_s == 15.0]
    assert len(names) >= 10

    def off(model: str) -> list[float]:
        return [abs(p.expected_rms_m - flown["cross_track_m"]["rms"])
                / flown["cross_track_m"]["rms"]
                for p, _, flown in (_forecast(n, model) for n in names)]
    rigid, point = off(RIGID_BODY), off(POINT_MASS)
    assert sum(rigid) < 0.5 * sum(point) and max(rigid) < max(point), (rigid, point)
