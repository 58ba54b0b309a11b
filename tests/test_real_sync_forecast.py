"""``sync``'s forecast held to real flights of its own uploads: ``tests/data/real-sync/``, kept
by ``tools/digest_real_sync.py`` from the real tier (``sitl_tests/real``, ArduPlane V4.7.0-dev
SITL built from upstream 90700977c553, ``plane`` model, the Tracking mission synced with
sensor range 40 m, flown in AUTO at speedup 10).

The mission as the real autopilot stored it is flown again by the models (the forecast's own
code, ``service.mission_sync.predicted``, with the parameters sync read from the vehicle) and
compared with what ``companion replay`` measured on the real flight, over the same window
(from reaching the item nearest the first corner, the lead-in, to the path's end): every
corner within 3 m, cross-track RMS within 20 % (issue 8's tolerance for the simulator).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.autopilot.parameters import resolve
from companion.mission.convert import Home
from companion.mission.formats import read_items_json
from companion.service.mission_sync import predicted

DATA = Path(__file__).resolve().parent / "data" / "real-sync"
FLIGHTS = sorted(p.name for p in DATA.iterdir() if p.is_dir())
#: flights whose forecast misses the real flight (strict xfail: a fix shows up). The
#: ``sync_flyable_*`` uploads (flyable γ, pre-compensated points; main of 2026-12-18 21:30):
#: every corner within 2 m of the forecast, but the real plane flies them with more
#: cross-track than the models say (defaults 7.88 m flown / 5.65 m forecast, period 7
#: 1.77 / 1.10 m).
MISSES = {"sync_flyable_period15": "RMS forecast 5.65 m, flown 7.88 m",
          "sync_flyable_period7": "RMS forecast 1.10 m, flown 1.77 m"}


def _flight(name: str):
    if name in MISSES:
        return pytest.param(name, marks=pytest.mark.xfail(strict=True, reason=MISSES[name]))
    return name


def test_there_are_real_flights_at_two_periods() -> None:
    periods = {json.loads((DATA / n / "sync.json").read_text())["guidance"]["params"]
               ["NAVL1_PERIOD"] for n in FLIGHTS}
    assert len(periods) >= 2


@pytest.mark.parametrize("name", [_flight(n) for n in FLIGHTS])
def test_forecast_within_3_m_per_corner_and_20_percent_rms_of_the_real_flight(name: str
                                                                              ) -> None:
    d = DATA / name
    doc = json.loads((d / "sync.json").read_text())
    flown = json.loads((d / "replay.json").read_text())
    original = read_items_json(d / "original.json").mission
    stored = read_items_json(d / "stored.json").mission
    resolved = resolve("ardupilot", doc["guidance"]["params"])
    fresh = {"path": doc["path"], "waypoints": [{"index": w["index"]}
                                                for w in doc["waypoints"]]}
    p = predicted(fresh, original, stored, resolved, doc["guidance"]["altitude_amsl_m"])
    assert p is not None and p.completed
    real = {w["index"]: w["flown_closest_m"] for w in flown["waypoints"]}
    misses = [f"corner {w['index']}: forecast {w['predicted_closest_m']:.2f} m, flown "
              f"{real[w['index']]:.2f} m" for w in fresh["waypoints"]
              if abs(w["predicted_closest_m"] - real[w["index"]]) > 3.0]
    rms = flown["cross_track_m"]["rms"]
    if abs(p.crosstrack_rms_m - rms) > 0.2 * rms:
        misses.append(f"RMS: forecast {p.crosstrack_rms_m:.2f} m, flown {rms:.2f} m")
    assert not misses, misses
    assert Home.of(original[0]).alt_amsl_m == pytest.approx(584.0, abs=1.0)
