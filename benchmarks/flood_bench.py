"""A flood of telemetry and garbage against the link (issue 9): memory, event-loop lag and
transfer time while the vehicle (``sitl_tests/hostile_vehicle.py flood``: 400 ATTITUDE messages
packed 40 to a datagram and 1.3 kB of garbage, every loop turn, as fast as it can) answers
downloads.

    python benchmarks/flood_bench.py [--downloads N] [--unbounded] [--decode-all]

``--unbounded`` reads as before the flood control (every message pymavlink has, one datagram
read per message returned) to show what it fixed: the event loop never gets back, so after
``--limit-s`` a thread prints how far it got and the memory, and ends the process. The link
decodes only its own messages, as ``push``/``pull``/``sync`` do (``--decode-all``: every
message, as before). Prints: messages handled per second, the reader's full wake-ups, garbage
and frames not decoded, datagrams the kernel dropped (``/proc/net/udp``), mission messages
dropped,
resident memory (current, sampled every 0.5 s by a thread), the worst lateness of a 10 ms timer,
and the download times. The numbers depend on the machine's load: say it with them.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("MAVLINK20", "1")

from companion.link import reader  # noqa: E402
from companion.link.connection import MavlinkLink  # noqa: E402
from companion.mission.protocol import Download  # noqa: E402


def rss_mib() -> float:
    """Current resident memory (``/proc/self/statm``), MiB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


class Sampler(threading.Thread):
    """Resident memory every 0.5 s, from a thread (it runs while the event loop is starved)."""

    def __init__(self, limit_s: float, progress: dict[str, int]):
        super().__init__(daemon=True)
        self.limit_s = limit_s
        self.progress = progress
        self.samples: list[float] = []
        self.vehicle: subprocess.Popen[bytes] | None = None  #: stopped before the end

    def run(self) -> None:
        t0 = time.monotonic()
        while True:
            self.samples.append(rss_mib())
            if time.monotonic() - t0 > self.limit_s:
                print(f"after {self.limit_s:g} s: {self.progress['downloads']} downloads "
                      f"finished, {self.progress['handled']:,} messages handled; resident "
                      f"memory {self.samples[0]:.1f} → {self.samples[-1]:.1f} MiB (peak "
                      f"{max(self.samples):.1f})", flush=True)
                if self.vehicle is not None:
                    self.vehicle.terminate()
                    self.vehicle.wait(10)
                os._exit(1)
            time.sleep(0.5)


PROGRESS = {"handled": 0, "downloads": 0}


def kernel_drops(sock: object) -> int:
    """Datagrams the kernel dropped on ``sock`` (its receive buffer full), ``/proc/net/udp``."""
    port = sock.getsockname()[1]  # type: ignore[attr-defined]
    with open("/proc/net/udp") as f:
        for line in f.readlines()[1:]:
            cols = line.split()
            if int(cols[1].split(":")[1], 16) == port:
                return int(cols[-1])
    return -1


async def bench(port: int, downloads: int, decode_all: bool) -> dict[str, float]:
    def count(_m: object) -> None:
        PROGRESS["handled"] += 1

    lag_max = 0.0
    stop = asyncio.Event()

    async def ticker() -> None:
        nonlocal lag_max
        loop = asyncio.get_running_loop()
        while not stop.is_set():
            t = loop.time()
            await asyncio.sleep(0.01)
            lag_max = max(lag_max, loop.time() - t - 0.01)

    async with MavlinkLink(f"udpout:127.0.0.1:{port}", on_message=count,
                           decode=None if decode_all else frozenset()) as link:
        await link.wait_vehicle(20.0)
        first = await link.run(Download())  # the vehicle starts flooding at the first request
        assert first.ok, first
        await asyncio.sleep(1.0)
        rss0, n0, t0 = rss_mib(), PROGRESS["handled"], time.monotonic()
        r0 = link._reader
        seen0, skipped0 = r0.not_decoded + r0.bad_data, r0.not_decoded
        drops0 = kernel_drops(link._conn.port)
        tick = asyncio.create_task(ticker())
        times, results = [], []
        for _ in range(downloads):
            s = time.monotonic()
            out = await link.run(Download())
            times.append(time.monotonic() - s)
            results.append(out.result.name)
            PROGRESS["downloads"] += 1
        stop.set()
        await tick
        span = time.monotonic() - t0
        parsed = PROGRESS["handled"] - n0 + r0.not_decoded + r0.bad_data - seen0
        return {"messages_per_s": parsed / span, "seconds": span,
                "kernel_drops": kernel_drops(link._conn.port) - drops0,
                "not_decoded": r0.not_decoded - skipped0,
                "rss_growth_mib": rss_mib() - rss0, "rss_mib": rss_mib(),
                "timer_lag_max_ms": lag_max * 1000, "download_median_s": statistics.median(times),
                "download_max_s": max(times), "ok": results.count("SUCCESS"),
                "downloads": downloads, "dropped": link.dropped,
                "bad_data": link._reader.bad_data, "full_wakes": link._reader.full_wakes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--downloads", type=int, default=20)
    ap.add_argument("--unbounded", action="store_true",
                    help="read as before the flood control, for comparison")
    ap.add_argument("--decode-all", action="store_true",
                    help="decode every message (as before the link decoded only its own)")
    ap.add_argument("--limit-s", type=float, default=120.0,
                    help="end the run after this long, saying how far it got (default 120)")
    args = ap.parse_args()
    sampler = Sampler(args.limit_s, PROGRESS)
    sampler.start()
    if args.unbounded:
        reader.MESSAGES_PER_WAKE = 10**9
        reader.Reader._next = lambda self: self.conn.recv_msg()  # type: ignore[method-assign]
    with tempfile.TemporaryDirectory() as tmp:
        vehicle = subprocess.Popen(
            [sys.executable, "-m", "sitl_tests.hostile_vehicle", "flood",
             "udpin:127.0.0.1:0", str(Path(tmp) / "state.json")], cwd=REPO,
            stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
        sampler.vehicle = vehicle
        assert vehicle.stdout is not None
        port = int(vehicle.stdout.readline().split()[1])  # "ready PORT"
        threading.Thread(target=vehicle.stdout.read, daemon=True).start()  # never blocks it
        try:
            r = asyncio.run(bench(port, args.downloads, args.decode_all))
        finally:
            vehicle.terminate()
            vehicle.wait(10)
    mode = "unbounded (before)" if args.unbounded else "bounded"
    decoding = "every message decoded" if args.decode_all else "the link's own decoded"
    print(f"flood, {mode} reader, {decoding}: {r['messages_per_s']:,.0f} messages/s parsed "
          f"for {r['seconds']:.1f} s; {r['full_wakes']:,} full wake-ups, {r['bad_data']:,} "
          f"garbage chunks, {r['not_decoded']:,} frames not decoded, {r['kernel_drops']:,} "
          f"datagrams dropped by the kernel, {r['dropped']} mission messages dropped")
    print(f"  resident memory {r['rss_mib']:.1f} MiB ({r['rss_growth_mib']:+.1f} MiB during the "
          f"flood, peak {max(sampler.samples):.1f}); worst 10 ms timer late by "
          f"{r['timer_lag_max_ms']:.1f} ms")
    print(f"  {r['ok']}/{r['downloads']} downloads of 10 items ok, median "
          f"{r['download_median_s']:.2f} s, max {r['download_max_s']:.2f} s")


if __name__ == "__main__":
    main()
