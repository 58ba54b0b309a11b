"""How hard the real ArduPlane SITL plane turns, measured straight from its logs, beside the
simulator's airframe (issue 14 item 3: why the circle controller's arcs come out wide).

Part 1, the roll-logged flights (``arduplane-sitl-tracking/*.csv.gz``: roll and GPS velocity at
about 20 Hz): the lateral acceleration ``V·ψ̇`` of the ground track over the coordinated
turn's ``g·tanφ`` at the logged roll φ, median per bank band (steady banks only: roll rate below
3°/s) and per second since the roll passed 30°. The model's ``Airframe.turn_efficiency`` is the
same ratio for a sustained turn.

Part 2, the loiter flights (``arduplane-sitl-tracking2/loiter_*``): per NAV_LOITER_TURNS, the
real and simulated distance from the loiter centre, closest and over the 3 s after it (the
circle held), and the lateral acceleration that circle takes (``V²/r``) beside the most the
model's airframe gives at the roll limit (``turn_efficiency·g·tan ROLL_LIMIT_DEG``).

Run: PYTHONPATH=. nice python benchmarks/turn_efficiency.py [DATA_DIR]
     (DATA_DIR: the team's shared flight data, default /work/shared/data; prints numbers)
"""

from __future__ import annotations

import csv
import gzip
import math
import sys
from pathlib import Path
from statistics import median

from companion.autopilot.flight_model import Airframe
from companion.planning.atmosphere import G_MPS2
from tests.sitl_flights import flights, simulate

LOITER = 18  #: MAV_CMD_NAV_LOITER_TURNS
HOLD_S = 3.0  #: how long after the closest approach the circle counts as held


def _rows(path: Path) -> list[dict[str, str]]:
    with gzip.open(path, "rt") as f:
        return [r for r in csv.DictReader(f) if r["seq"] != "" and float(r["u"]) > 50.0]


def _turn_samples(path: Path) -> list[tuple[float, float, float, float]]:
    """Per sample: time (s), roll (deg), roll rate (deg/s), lateral accel over g·tanφ."""
    rows = _rows(path)
    out = []
    for k in range(2, len(rows) - 2):
        a, b, r = rows[k - 2], rows[k + 2], rows[k]
        dt = (float(b["t_ms"]) - float(a["t_ms"])) / 1000.0
        roll = float(r["roll"])
        if dt <= 0.0 or abs(roll) < 5.0:
            continue
        dpsi = math.remainder(math.atan2(float(b["vy"]), float(b["vx"]))
                              - math.atan2(float(a["vy"]), float(a["vx"])), 2.0 * math.pi)
        accel = math.hypot(float(r["vx"]), float(r["vy"])) * dpsi / dt
        rate = (float(b["roll"]) - float(a["roll"])) / dt
        out.append((float(r["t_ms"]) / 1000.0, roll, rate,
                    accel / (G_MPS2 * math.tan(math.radians(roll)))))
    return out


def part1(data: Path) -> None:
    samples = [s for p in sorted((data / "arduplane-sitl-tracking").glob("*.csv.gz"))
               for s in _turn_samples(p)]
    print(f"model: sustained turn efficiency {Airframe().turn_efficiency:.3f}, the slip "
          f"building over {Airframe().slip_time_constant_s:.2f} s from a coordinated roll-in")
    print("real, steady banks (|roll rate| < 3°/s): bank band, samples, median V·ψ̇ / g·tanφ")
    for lo, hi in ((10, 25), (25, 40), (40, 55), (55, 62), (62, 70)):
        ks = [k for _, roll, rate, k in samples if lo <= abs(roll) < hi and abs(rate) < 3.0]
        print(f"  {lo:2d}–{hi:2d}° {len(ks):5d} {median(ks):6.3f}")
    print("real, seconds since the roll passed 30° (same turn direction): samples, median")
    by_s: dict[int, list[float]] = {}
    start: float | None = None
    side = 0.0
    for t, roll, _, k in samples:
        if abs(roll) < 15.0:
            start = None
        elif abs(roll) > 30.0 and (start is None or math.copysign(1.0, roll) != side):
            start, side = t, math.copysign(1.0, roll)
        if start is not None and t >= start:
            by_s.setdefault(min(8, int(t - start)), []).append(k)
    for s in sorted(by_s):
        print(f"  {s}–{s + 1} s {len(by_s[s]):5d} {median(by_s[s]):6.3f}")


def _real_track(data: Path, name: str) -> list[tuple[float, float, float]]:
    """(t s, east m, north m) of a flight of the second set."""
    with gzip.open(data / "arduplane-sitl-tracking2" / f"{name}.csv.gz", "rt") as f:
        return [(float(r["t_ms"]) / 1000.0, float(r["e"]), float(r["n"]))
                for r in csv.DictReader(f)]


def _held(track: list[tuple[float, float, float]], centre: tuple[float, float]
          ) -> tuple[float, float, float]:
    """Closest distance to ``centre`` (within 60 m of it), the mean distance and the mean
    ground speed over the HOLD_S seconds after it."""
    d = [math.dist(centre, p[1:]) for p in track]
    i = min(range(len(d)), key=lambda j: d[j] if d[j] < 60.0 else math.inf)
    j = i
    while j + 1 < len(track) and track[j + 1][0] - track[i][0] <= HOLD_S:
        j += 1
    arc_m = sum(math.dist(track[k][1:], track[k + 1][1:]) for k in range(i, j))
    return d[i], sum(d[i:j + 1]) / (j - i + 1), arc_m / max(track[j][0] - track[i][0], 1e-3)


def part2(data: Path) -> None:
    airframe = Airframe()
    print("loiters: item, closest / mean over 3 s after it from the centre (m) real | sim, "
          "V²/r the real circle took, the model's most at the roll limit (m/s²)")
    for name in sorted(n for n in flights() if n.startswith("loiter_")):
        f = flights()[name]
        real = _real_track(data, name)
        sim = [(s.t_s, s.east_m, s.north_m) for s in simulate(name)[0].track]
        most = airframe.turn_efficiency * G_MPS2 * math.tan(
            math.radians(f["params"]["ROLL_LIMIT_DEG"]))
        for k, item in enumerate(f["items"]):
            if int(item[0]) != LOITER:
                continue
            centre = (item[5], item[6])
            r_min, r_mean, v = _held(real, centre)
            s_min, s_mean, _ = _held(sim, centre)
            print(f"  {name:20s} item {k:2d}  real {r_min:5.1f} / {r_mean:5.1f} | "
                  f"sim {s_min:5.1f} / {s_mean:5.1f}   {v * v / r_mean:5.1f} vs {most:5.1f}")


def main() -> None:
    data = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("/work/shared/data")
    part1(data)
    part2(data)


if __name__ == "__main__":
    main()
