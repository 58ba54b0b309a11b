"""The simulated vehicle as a process: ``python -m companion.sim`` or ``companion sim``.

    python -m companion.sim --connect udpin:127.0.0.1:14550 --speedup 10 \\
        [--connect tcpin:127.0.0.1:5760] [--connect /dev/ttyUSB0,57600] [--scenario FILE.yaml]
        [--tlog FILE.tlog] [--rate HZ] [--signing-passphrase-env VAR]
        [--vehicle-model {point-mass,rigid-body}]

SIGTERM or SIGINT stops it; on the way out it prints what happened (reboots, mode changes,
status texts) and closes its links and tlog in reverse order of opening.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import signal
import sys

from companion.autopilot.predict import MODELS, POINT_MASS
from companion.errors import CompanionError
from companion.link.session import signing_key_from_env
from companion.sim.scenario import Scenario, load_scenario
from companion.sim.vehicle import SimVehicle, VehicleServer


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", action="append", metavar="URL",
                   help="pymavlink connection to serve (repeatable): udpin:HOST:PORT, "
                        "udpout:HOST:PORT, tcpin:HOST:PORT, a serial device DEVICE,BAUD "
                        "(default udpin:127.0.0.1:14550); a udpin/tcpin port 0 gets a free port, "
                        "printed in the 'vehicle: serving' line")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="simulated seconds per wall-clock second (default 1)")
    p.add_argument("--protocol-speedup", type=float, default=1.0, metavar="X",
                   help="the mission protocol's re-request (1 s) and stall (8 s) timers X times "
                        "faster than real time (default 1, ArduPilot's, whatever --speedup); "
                        "for a client on a clock as much faster (companion --resend-timeout)")
    p.add_argument("--scenario", metavar="FILE.yaml", help="faults and traffic to script")
    p.add_argument("--tlog", metavar="FILE.tlog", help="record every message in and out")
    p.add_argument("--rate", type=float, default=10.0, metavar="HZ",
                   help="GLOBAL_POSITION_INT/ATTITUDE/VFR_HUD rate, simulated Hz (default 10)")
    p.add_argument("--max-sim-s", type=float, metavar="S",
                   help="stop after this much simulated time")
    add_vehicle_model(p, None)
    p.add_argument("--signing-passphrase-env", metavar="VAR",
                   help="require MAVLink 2 signing with the key derived from the passphrase "
                        "in this environment variable (as companion's own option)")


def add_vehicle_model(p: argparse.ArgumentParser, default: str | None) -> None:
    """``--vehicle-model``: what the simulated vehicle flies AUTO with (the scenario's
    ``model``)."""
    p.add_argument("--vehicle-model", choices=sorted(MODELS), default=default,
                   help="what the simulated vehicle flies AUTO with: point-mass (fitted) or "
                        "rigid-body (the point mass through the launch and takeoffs, then "
                        "the rigid body, as the rigid-body forecast flies it); RTL and "
                        "LOITER are the point mass's (default: "
                        + (f"the scenario's model, else {POINT_MASS})" if default is None
                           else f"{default})"))


async def serve(args: argparse.Namespace) -> int:
    key = signing_key_from_env(args.signing_passphrase_env)
    scenario = load_scenario(args.scenario) if args.scenario else Scenario()
    if args.vehicle_model is not None:
        scenario = dataclasses.replace(scenario, model=args.vehicle_model)
    vehicle = SimVehicle(scenario, telemetry_hz=args.rate)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    try:
        urls = args.connect or ["udpin:127.0.0.1:14550"]
        async with VehicleServer(vehicle, urls, speedup=args.speedup, tlog=args.tlog,
                                 max_sim_s=args.max_sim_s, key=key,
                                 protocol_speedup=args.protocol_speedup) as server:
            served = ", ".join(server.bound_url(i) for i in range(len(urls)))
            print(f"vehicle: serving {served} at speedup {args.speedup:g}", flush=True)
            await server.run(stop)
    finally:
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.remove_signal_handler(sig)
        for line in vehicle.events:
            print(f"vehicle: {line}", flush=True)
        print(f"vehicle: stopped at simulated {vehicle.now_s:.2f} s", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m companion.sim",
                                description="A simulated ArduPlane on MAVLink 2.")
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return asyncio.run(serve(args))
    except CompanionError as e:
        print(f"companion sim: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        with contextlib.suppress(Exception):
            print("companion sim: interrupted", file=sys.stderr)
        return 130
