"""``companion serve`` (issue 12): idle CPU, and upload-to-verified latency on a slow radio.

1. Idle: the simulated ArduPlane streams GLOBAL_POSITION_INT, ATTITUDE and VFR_HUD at 50 Hz
   (real time) to the daemon over loopback UDP; the daemon's CPU time (its threads' run times
   from /proc, in ns) in ``IDLE_WINDOWS`` windows over ``IDLE_S`` seconds, as a share of one
   core (goal < 2 %): median and p90 of the windows. Its periodic check (a download every 10 s while
   disarmed) is part of idle.
2. Latency: a ground station uploads a mission on its own link; the daemon's link runs through
   a simulated 57,600-baud serial line (``tests/udp_proxy.py`` with ``baud``, 8N1: every
   datagram occupies the line for bytes × 10 / 57,600 s, each direction on its own), sharing
   it with telemetry at the vehicle's default 10 Hz. Printed: the daemon's check (download,
   parameters, fence, plan, backup, upload, read-back and compare) from its own status
   record, and the wall time from
   the end of the ground station's upload to the verified record, for missions whose smoothed
   upload is about 100 and 655 (the capacity) items; and the 100-item case with the daemon on
   loopback (no baud limit: what the SITL acceptance test sees), three uploads in a row (the
   third the first again).

Run: PYTHONPATH=. python benchmarks/serve_bench.py [idle|latency|latency100|loopback]
(prints numbers; no assertions)
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from companion.mission.demo_mission import HOME, demo_mission  # noqa: E402
from companion.mission.formats import write_plan  # noqa: E402
from companion.mission.model import Cmd, Frame, Mission, MissionItem, MissionSet  # noqa: E402
from tests.ports import free_udp_port  # noqa: E402
from tests.udp_proxy import LossyUdpProxy  # noqa: E402

IDLE_S = 60.0
IDLE_WINDOWS = 12  #: a check every 10 s: each 5 s window has one or none
BAUD = 57600.0
CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """CPU seconds of ``pid``'s threads: the nanosecond run times of /proc/PID/task/*/schedstat
    (utime + stime count in clock ticks, 10 ms: 0.2 % of a 5 s window), or those ticks where
    schedstat is missing."""
    try:
        return sum(int((t / "schedstat").read_text().split()[0])
                   for t in Path(f"/proc/{pid}/task").iterdir()) / 1e9
    except (FileNotFoundError, IndexError, ValueError):
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "MAVLINK20": "1"}


def start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *args], env=env(), cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=open(log, "w"))  # noqa: SIM115


def stop(*procs: subprocess.Popen) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()


def status(state: Path) -> dict:
    try:
        return json.loads((state / "status.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def wait(cond, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def idle_cpu(tmp: Path) -> None:
    ports = [free_udp_port(), free_udp_port()]
    sim = start(["companion.sim", "--rate", "50", *sum((["--connect", f"udpin:127.0.0.1:{p}"]
                                                        for p in ports), [])], tmp / "sim.err")
    state = tmp / "idle-state"
    time.sleep(1.0)
    daemon = start(["companion.cli", "serve", "--connect", f"udpout:127.0.0.1:{ports[1]}",
                    "--state-dir", str(state)], tmp / "idle-serve.err")
    try:
        if not wait(lambda: status(state).get("checks", 0) >= 1, 30.0):
            print("idle: the daemon never reconciled; see", tmp / "idle-serve.err")
            return
        shares = []
        for _ in range(IDLE_WINDOWS):
            c0, t0 = cpu_s(daemon.pid), time.monotonic()
            time.sleep(IDLE_S / IDLE_WINDOWS)
            c1, t1 = cpu_s(daemon.pid), time.monotonic()
            shares.append(100 * (c1 - c0) / (t1 - t0))
        checks = status(state).get("checks", 0)
        q = statistics.quantiles(shares, n=10)
        print(f"idle, telemetry at 50 Hz: daemon CPU over {IDLE_WINDOWS} windows of "
              f"{IDLE_S / IDLE_WINDOWS:g} s: median {statistics.median(shares):.2f} %, p90 "
              f"{q[8]:.2f} %, max {max(shares):.2f} % of one core ({checks} checks so far; "
              f"goal < 2 %)")
    finally:
        stop(daemon, sim)


def zigzag(waypoints: int, leg_m: float = 300.0) -> Mission:
    """Home, takeoff, ``waypoints`` waypoints alternating ±60° turns, RTL."""
    rel = Frame.GLOBAL_RELATIVE_ALT_INT
    base = demo_mission()
    items = [base[0], base[1]]
    e = n = 0.0
    for k in range(waypoints):
        heading = math.radians(60.0 if k % 2 else 0.0)
        e, n = e + leg_m * math.sin(heading), n + leg_m * math.cos(heading)
        lat, lon, z = HOME.to_global((e, n, 150.0), rel)
        items.append(MissionItem(len(items), rel, Cmd.NAV_WAYPOINT, x=lat, y=lon, z=z))
    items.append(MissionItem(len(items), rel, Cmd.NAV_RETURN_TO_LAUNCH))
    return Mission(tuple(items))


async def latency(tmp: Path, waypoints: int, baud: float | None = BAUD,
                  uploads: int = 1) -> None:
    ports = [free_udp_port(), free_udp_port()]
    radio = free_udp_port()
    sim = start(["companion.sim", *sum((["--connect", f"udpin:127.0.0.1:{p}"] for p in ports),
                                       [])], tmp / "sim.err")
    state = tmp / f"lat-{waypoints}-{baud}"
    missions = [zigzag(waypoints), zigzag(waypoints, 320.0)]
    plans = []
    for k in range(uploads):
        plans.append(tmp / f"zigzag-{waypoints}-{k}.plan")
        write_plan(MissionSet(missions[k % 2]), plans[-1])
    line_name = "loopback" if baud is None else f"{baud:,.0f} baud"
    async with contextlib.AsyncExitStack() as stack:
        if baud is not None:
            line = await stack.enter_async_context(LossyUdpProxy(
                radio, ports[1], drop=0.0, duplicate=0.0, reorder=0.0, baud=baud))
        await asyncio.sleep(1.0)
        port = radio if baud is not None else ports[1]
        daemon = start(["companion.cli", "serve", "--connect", f"udpout:127.0.0.1:{port}",
                        "--state-dir", str(state), "--check-interval", "3600"],
                       tmp / f"lat-{waypoints}.err")
        try:
            while status(state).get("checks", 0) < 1:
                await asyncio.sleep(0.05)
                if daemon.poll() is not None:
                    print(f"{waypoints} waypoints: the daemon exited; see its log")
                    return
            for n, plan in enumerate(plans, start=1):
                push = await asyncio.create_subprocess_exec(
                    sys.executable, "-m", "companion.cli", "push", str(plan), "--connect",
                    f"udpout:127.0.0.1:{ports[0]}", "--state-dir", str(tmp / "gcs"),
                    env=env(), stdout=asyncio.subprocess.DEVNULL)
                await push.wait()
                t_pushed = time.monotonic()
                took = "?"  # the smoothing check's duration (the next check may follow soon)
                while (s := status(state)).get("decisions", {}).get("smoothed", 0) < n:
                    await asyncio.sleep(0.02)
                    if time.monotonic() - t_pushed > 300:
                        print(f"{waypoints} waypoints: no smoothed mission after 300 s")
                        return
                t_done = time.monotonic()
                if s.get("last_check", {}).get("result") == "smoothed":
                    took = s["last_check"].get("took_s", "?")
                detail = s["last_decision"]["detail"].split(",")[0]
                on_line = "" if baud is None else f" ({line.counts['in']} messages on the line)"
                print(f"{line_name}, upload {n}, {detail}: check {took} s, GCS upload end -> "
                      f"verified {t_done - t_pushed:.2f} s{on_line}", flush=True)
                await asyncio.sleep(1.0)
        finally:
            stop(daemon, sim)


def main() -> None:
    only = sys.argv[1] if len(sys.argv) > 1 else None  # "idle", "latency" or "latency100"
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if only in (None, "idle"):
            idle_cpu(tmp)
        if only in (None, "loopback"):
            asyncio.run(latency(tmp, 15, baud=None, uploads=3))
        if only in (None, "latency", "latency100"):
            for waypoints in (15, 218):  # smoothed to about 100 items, and to the capacity
                asyncio.run(latency(tmp, waypoints))
                if only == "latency100":
                    break


if __name__ == "__main__":
    main()
