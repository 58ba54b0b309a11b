"""Would the rigid body forecast ``sync``'s real flights better than the point mass? A
measurement, not used by the product: for each real flight of sync's uploads
(``tests/data/real-sync/``) the point-mass forecast as ``tests/test_real_sync_forecast.py``
computes it (``mission_sync.predicted``: models_rms, the gap, expected rms), and the rigid
body's: the point-mass forecast's own flight (``predict``'s items, launch and takeoff) up to
where the takeoff hands over (the takeoff reached: the flight on to the first item after it
is the rigid body's; ``--first-item``: from the first item after the takeoff reached, which
here is the window's start, the navigation handed over with the state, so that the leg on
from that item is cross-tracked as ArduPlane would: a fresh navigation there flies direct
from where the plane is, as after a takeoff, +44…+95 % at NAVL1_PERIOD 7; carried, mean 14.0 %
against 13.0 % from the takeoff: ``benchmarks/rigid_body_handover.py``), that state trimmed
into the rigid body (``rigid_body_mission.body_from``) and the rest flown closed loop by it
(``rigid_body_mission.fly_mission``, SIM_RATE_HZ 1200, nothing fitted), the cross-track RMS
measured over the same window by the same code (``predict._window``, ``compare_track``). The
rigid body's RMS is compared with the flown one as is (no gap added: it is the model whose
gap to the real plane is measured to be small, ``benchmarks/rigid_body_calibration.py``).
Each line checks that the point mass re-flown here gives the forecast's own models_rms.

Run: PYTHONPATH=. nice python benchmarks/rigid_body_forecast.py [--first-item] [NAME ...]
(prints numbers; 23 flights in ~90 s wall on 2 workers)
"""

from __future__ import annotations

import copy
import json
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from companion.autopilot import rigid_body as rb
from companion.autopilot import rigid_body_mission as rm
from companion.autopilot.flight_model import AircraftState
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import AutoFlight, ItemReached, TrackSample
from companion.autopilot.parameters import ARDUPLANE_DEFAULTS, resolve
from companion.autopilot.predict import (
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
from tests.test_real_sync_forecast import DATA, FLIGHTS, LAUNCH_HEADING_RAD, _forecast

RATE_HZ = 1200.0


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
    ``handover`` ("takeoff": the NAV_TAKEOFF reached, the navigation fresh as after a takeoff;
    "first-item": the first item after it, the navigation handed over with the state), the
    state handed over changed by ``nudge`` if given (a measurement of the sensitivity)."""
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
    items, takeoffs, flight, samples = forecast_flight(stored, home, params,
                                                      launch_heading_rad=LAUNCH_HEADING_RAD,
                                                      watch=watch)
    limit = time_limit_s(items, params)
    state, first, n_samples, n_reached, carried = hand
    if nudge is not None:
        state = nudge(state)
        if carried is not None:
            carried.state = state
    result = rm.fly_mission(items, state, params, raw, first=first, navigation=carried,
                            model=replace(rb.PLANE, physics_rate_hz=RATE_HZ),
                            max_time_s=limit - state.t_s)
    rigid = ((samples[:n_samples] + list(result.track[1:]),
              flight.reached[:n_reached] + list(result.reached)) if result.completed else None)
    return Handed((samples, flight.reached), rigid, state, nav_waypoints(items, takeoffs),
                  corners, list(pieces))


def one(args: tuple[str, str]) -> tuple:
    name, handover = args
    t_start = time.process_time()
    h = hand_over(name, handover)
    return name, h.rms(False), h.rms(True), h.hand.t_s, time.process_time() - t_start


def main() -> None:
    args = sys.argv[1:]
    handover = "first-item" if "--first-item" in args else "takeoff"
    names = [a for a in args if not a.startswith("--")] or FLIGHTS
    with ProcessPoolExecutor(2) as ex:
        rows = list(ex.map(one, [(n, handover) for n in names]))
    print(f"handover to the rigid body at: {handover} reached; physics {RATE_HZ:g} Hz")
    print(f"{'flight':28s} {'flown':>6s} {'pm_mod':>6s} {'gap':>5s} {'pm_exp':>6s} {'err%':>6s}"
          f" {'rigid':>6s} {'err%':>6s} {'hand_s':>6s} {'cpu_s':>6s} {'pm_here':>7s}")
    ok_pm = ok_rb = 0
    off: dict[float, list[tuple[float, float]]] = {}
    for name, point_here, rigid, hand_t, cpu in rows:
        p, _, flown = _forecast(name)
        real = flown["cross_track_m"]["rms"]
        e_pm = 100.0 * (p.expected_rms_m - real) / real
        e_rb = 100.0 * (rigid - real) / real
        ok_pm += abs(e_pm) <= 20.0
        ok_rb += abs(e_rb) <= 20.0
        off.setdefault(p.period_s, []).append((abs(e_pm), abs(e_rb)))
        print(f"{name:28s} {real:6.2f} {p.crosstrack_rms_m:6.2f} {p.real_gap_m:5.2f} "
              f"{p.expected_rms_m:6.2f} {e_pm:+6.1f} {rigid:6.2f} {e_rb:+6.1f} {hand_t:6.1f} "
              f"{cpu:6.1f} {point_here:7.2f}")
    print(f"within 20 %: point mass (expected rms) {ok_pm}/{len(rows)}, "
          f"rigid body {ok_rb}/{len(rows)}")
    for period, errs in sorted(off.items()):
        print(f"NAVL1_PERIOD {period:g} ({len(errs)}): mean |error| point mass "
              f"{sum(e for e, _ in errs) / len(errs):.1f} %, rigid body "
              f"{sum(e for _, e in errs) / len(errs):.1f} %; worst "
              f"{max(e for e, _ in errs):.1f} / {max(e for _, e in errs):.1f} %")


if __name__ == "__main__":
    main()
