"""Replanner latency (issue 13): ``ADSB_VEHICLE`` bytes → decision with 50 tracks.

Own ship flies the Tracking mission's plan (home at CMAC, 22 m/s); 49 targets well clear and
one head-on intruder on the long leg report at 1 Hz. Each report's bytes are parsed by
pymavlink, folded into the daemon's :class:`~companion.service.state.VehicleState` and given to
:class:`~companion.service.replanner.OnboardReplanner` (geodetic → ENU, tracker, prediction on
the timed path for all 50 tracks and, when a conflict is due, the resolution). Prints the
latency of the ordinary reports (no decision) and of the message that decided (an ADS-B
report or own ship's GLOBAL_POSITION_INT, whichever brought the conflict within reach), each
as wall time and as the CPU time of the thread that decided (on a loaded machine the wall
time waits for a core; the CPU time is the decision's own cost).

Run: python benchmarks/replan_latency_bench.py   (prints numbers; the machine may be shared:
compare within one run)
"""

from __future__ import annotations

import math
import os
import random
import statistics
import time

from pymavlink import mavutil

from companion.geometry.geodesy import LocalFrame
from companion.planning.combined import plan
from companion.planning.encounters import TRACKING_WAYPOINTS
from companion.planning.vehicle import Vehicle
from companion.service.replanner import OnboardReplanner
from companion.service.state import VehicleState, updated

HOME = LocalFrame(-35.363262, 149.165237, 584.0)
SPEED = 22.0
TRACKS = 50


def scenario() -> tuple[list[float], list[tuple[float, float, str, str]]]:
    """One encounter among 50 tracks, 40 s of messages: (latencies without a decision,
    (latency, its CPU time, message, decision) of the decisions)."""
    base = plan(TRACKING_WAYPOINTS, Vehicle(SPEED, 1.0 / math.cos(math.radians(45.0))), 40.0)
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mavutil.mavlink.MAVLink(None)
    rng = random.Random(3)
    s0, meet_s = 2300.0, 40.0
    p = base.path.point_at(s0 + SPEED * meet_s)
    tx, ty, _ = base.path.tangent_at(s0 + SPEED * meet_s)
    targets = [((p[0] + tx * 30.0 * meet_s, p[1] + ty * 30.0 * meet_s, p[2]),
                (-tx * 30.0, -ty * 30.0, 0.0))]
    while len(targets) < TRACKS:  # well clear: 3–8 km out, flying away
        a = rng.uniform(0.0, 2.0 * math.pi)
        r = rng.uniform(3000.0, 8000.0)
        v = rng.uniform(15.0, 40.0)
        targets.append(((1000.0 + r * math.cos(a), r * math.sin(a), rng.uniform(100, 400)),
                        (v * math.cos(a), v * math.sin(a), 0.0)))
    onboard = OnboardReplanner(base, HOME, SPEED)
    state = VehicleState()
    ordinary: list[float] = []
    decided: list[tuple[float, float, str, str]] = []
    for k in range(40):
        t = float(k)
        own = base.path.point_at(s0 + SPEED * t)
        lat, lon, alt = HOME.to_geodetic(own)
        buf = mav.global_position_int_encode(k * 1000, round(lat * 1e7), round(lon * 1e7),
                                             round(alt * 1000), 0, 0, 0, 0, 0).pack(mav)
        t0, c0 = time.perf_counter(), time.thread_time()
        m = parser.parse_char(buf)
        state = updated(state, m, t)
        d = onboard.position(state.lat_deg, state.lon_deg, state.alt_amsl_m, t)
        if d is not None:
            decided.append((time.perf_counter() - t0, time.thread_time() - c0,
                            "GLOBAL_POSITION_INT", d.describe()))
        for i, (q0, v) in enumerate(targets):
            q = tuple(q0[c] + v[c] * t for c in range(3))
            qlat, qlon, qalt = HOME.to_geodetic(q)
            buf = mav.adsb_vehicle_encode(
                0xA00000 + i, round(qlat * 1e7), round(qlon * 1e7), 1, round(qalt * 1000),
                round(math.degrees(math.atan2(v[0], v[1])) % 360.0 * 100) % 36000,
                round(math.hypot(v[0], v[1]) * 100), round(v[2] * 100), b"TGT",
                1, 1, 0x1F, 1200).pack(mav)
            t0, c0 = time.perf_counter(), time.thread_time()
            m = parser.parse_char(buf)
            state = updated(state, m, t)
            d = onboard.traffic(state.traffic[m.ICAO_address])
            dt, dc = time.perf_counter() - t0, time.thread_time() - c0
            if d is None:
                ordinary.append(dt)
            else:
                decided.append((dt, dc, "ADSB_VEHICLE", d.describe()))
    return ordinary, decided


def main() -> None:
    runs = [scenario() for _ in range(5)]
    ordinary = sorted(x for o, _ in runs for x in o)
    print(f"{TRACKS} tracks, 5 runs of {len(runs[0][0]) + len(runs[0][1])} messages; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"no decision: median {statistics.median(ordinary) * 1e3:.2f} ms, "
          f"95 % {ordinary[int(0.95 * (len(ordinary) - 1))] * 1e3:.2f} ms, "
          f"max {ordinary[-1] * 1e3:.2f} ms")
    for k, (_, decided) in enumerate(runs):
        for dt, dc, msg, what in decided:
            print(f"run {k}: decision after {msg}: {dt * 1e3:.1f} ms wall, {dc * 1e3:.1f} ms "
                  f"CPU  ({what})")


if __name__ == "__main__":
    main()
