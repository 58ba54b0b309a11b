"""``companion campaign``: random traffic encounters, baseline against the replanner, on Ray.

Each encounter (``companion/planning/encounters.py``) is flown twice on the Tracking mission's
plan: without the replanner and with it. Batches of encounters run as Ray tasks
(``ray.init()`` starts a local cluster; ``--address`` joins a running one); ``--local`` runs
them in this process instead (no Ray needed). Prints the loss-of-separation counts, the
separation distribution, replans per encounter, the added flight time and the false-alarm
rate (encounters replanned although the baseline kept the volume clear).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence

from companion.errors import InputError


def _batch(seeds: Sequence[int], speed_mps: float, sensor_range_m: float) -> list[dict]:
    """Fly the encounters of ``seeds``, baseline and replanned (a Ray task, or in-process)."""
    from companion.planning.combined import plan
    from companion.planning.encounters import TRACKING_WAYPOINTS, fly, random_encounter
    from companion.planning.vehicle import Vehicle

    base = plan(TRACKING_WAYPOINTS, Vehicle(speed_mps, 1.0 / math.cos(math.radians(45.0))),
                sensor_range_m)
    out = []
    for seed in seeds:
        c0 = time.thread_time()
        enc = random_encounter(base, seed, speed_mps)
        b, r = fly(base, enc, replanner=False), fly(base, enc, replanner=True)
        out.append({"seed": seed, "kind": enc.kind, "baseline": b.min_separation,
                    "replanned": r.min_separation, "replans": r.replans,
                    "fallbacks": r.fallbacks, "added_time_s": r.added_time_s,
                    "cpu_s": time.thread_time() - c0})
    return out


def _on_ray(batches: list[list[int]], args: argparse.Namespace,
            progress: Callable[[int], None]) -> list[dict]:
    try:
        import ray
    except ImportError:
        raise InputError("Ray is not installed: pip install -e '.[campaign]', or use --local",
                         source="argument", field="--address") from None
    ray.init(address=args.address, include_dashboard=False, logging_level="ERROR",
             log_to_driver=False)
    try:
        task = ray.remote(_batch)
        pending = [task.remote(b, args.airspeed, args.sensor_range) for b in batches]
        rows: list[dict] = []
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            rows.extend(ray.get(done[0]))
            progress(len(rows))
        return rows
    finally:
        ray.shutdown()


def summary(rows: Sequence[dict]) -> dict:
    """The campaign's numbers from its rows (one per encounter)."""
    n = len(rows)
    base_loss = [r for r in rows if r["baseline"] < 1.0]
    ours_loss = [r for r in rows if r["replanned"] < 1.0]
    clear = [r for r in rows if r["baseline"] >= 1.0]
    false_alarms = [r for r in clear if r["replans"] or r["fallbacks"]]
    replanned = [r for r in rows if r["replans"]]

    def quantiles(key: str) -> list[float]:
        v = sorted(r[key] for r in rows)
        return [round(v[min(n - 1, int(q * (n - 1)))], 3) for q in (0.0, 0.05, 0.25, 0.5)]

    return {
        "encounters": n,
        "losses_baseline": len(base_loss),
        "losses_replanner": len(ours_loss),
        "false_alarm_rate": len(false_alarms) / len(clear) if clear else 0.0,
        "false_alarms": len(false_alarms),
        "fallbacks": sum(1 for r in rows if r["fallbacks"]),
        "max_replans_per_encounter": max((r["replans"] for r in rows), default=0),
        "mean_added_time_s": (sum(r["added_time_s"] for r in replanned) / len(replanned)
                              if replanned else 0.0),
        "separation_quantiles_baseline": quantiles("baseline"),
        "separation_quantiles_replanner": quantiles("replanned"),
        # the encounters' own CPU time (both flights; Ray's start-up and transport not in it)
        "cpu_s": round(sum(r.get("cpu_s", 0.0) for r in rows), 1),
    }


def run(args: argparse.Namespace) -> int:
    if args.encounters < 1:
        raise InputError(f"must be ≥ 1, got {args.encounters}", source="argument",
                         field="--encounters")
    seeds = list(range(args.seed, args.seed + args.encounters))
    size = max(1, min(25, len(seeds) // 8 or 1))
    batches = [seeds[i:i + size] for i in range(0, len(seeds), size)]
    t0 = time.monotonic()

    def progress(done: int) -> None:
        if not args.json:
            print(f"\r{done}/{len(seeds)} encounters, {time.monotonic() - t0:.0f} s",
                  end="", file=sys.stderr, flush=True)

    if args.local:
        rows = []
        for b in batches:
            rows.extend(_batch(b, args.airspeed, args.sensor_range))
            progress(len(rows))
    else:
        rows = _on_ray(batches, args, progress)
    if not args.json:
        print(file=sys.stderr)
    rows.sort(key=lambda r: r["seed"])
    s = summary(rows)
    s["wall_s"] = round(time.monotonic() - t0, 1)
    s["load_average"] = round(os.getloadavg()[0], 1)
    if args.json:
        print(json.dumps({"summary": s, "encounters": rows}, indent=1))
    else:
        print(f"{s['encounters']} encounters in {s['wall_s']} s "
              f"({'in-process' if args.local else 'on Ray'}; {s['cpu_s']} s of CPU flying "
              f"them, load average {s['load_average']} on {os.cpu_count()} cores)")
        print(f"losses of separation: baseline {s['losses_baseline']}, "
              f"replanner {s['losses_replanner']} ({s['fallbacks']} encounters fell back)")
        print(f"false alarms: {s['false_alarms']} of {s['encounters'] - s['losses_baseline']} "
              f"clear encounters ({100 * s['false_alarm_rate']:.1f} %)")
        print(f"replans per encounter at most {s['max_replans_per_encounter']}; "
              f"mean added flight time {s['mean_added_time_s']:.1f} s per replan")
        print("separation (min, 5 %, 25 %, median; < 1 is a loss): baseline "
              f"{s['separation_quantiles_baseline']}, replanner "
              f"{s['separation_quantiles_replanner']}")
    if args.plot:
        _plot(rows, args.plot)
    return 0


def _plot(rows: Sequence[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    bins = [i / 10 for i in range(0, 41)]
    ax.hist([min(r["baseline"], 4.0) for r in rows], bins, alpha=0.6, label="baseline")
    ax.hist([min(r["replanned"], 4.0) for r in rows], bins, alpha=0.6, label="replanner")
    ax.axvline(1.0, color="k", lw=1)
    ax.set_xlabel("least normalised separation (< 1: inside the protected volume)")
    ax.set_ylabel("encounters")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"plot written to {path}")


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion campaign`; sets ``func`` (args → exit status)."""
    p.description = __doc__.split("\n\n")[1]
    p.add_argument("--encounters", type=int, default=1000, help="how many (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="first encounter's seed (default 0)")
    p.add_argument("--address", default=None,
                   help="a running Ray cluster to join (default: start a local one)")
    p.add_argument("--local", action="store_true", help="run in this process, without Ray")
    p.add_argument("--airspeed", type=float, default=22.0, help="own speed, m/s (22)")
    p.add_argument("--sensor-range", type=float, default=40.0, help="dsensor, m (40)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--plot", metavar="FILE.png", help="separation histogram")
    p.set_defaults(func=run)
