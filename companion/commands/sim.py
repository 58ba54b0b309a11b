"""``companion sim``: the simulated ArduPlane process (the same as ``python -m companion.sim``)."""

from __future__ import annotations

import argparse
import asyncio

from companion.sim.process import add_arguments, serve


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="run a simulated ArduPlane on MAVLink (UDP/TCP, serial)",
                       description="A simulated fixed-wing ArduPilot vehicle: heartbeat, "
                                   "mission protocol, parameters, arming, AUTO/RTL/LOITER, "
                                   "telemetry, on a clock --speedup times faster than real "
                                   "time; scripted faults and ADS-B traffic from --scenario.")
    add_arguments(p)
    p.set_defaults(func=lambda args: asyncio.run(serve(args)))
