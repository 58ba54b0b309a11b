"""``companion sim``: the simulated ArduPlane process (the same as ``python -m companion.sim``)."""

from __future__ import annotations

import argparse
import asyncio

from companion.sim.process import add_arguments, serve


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion sim`; sets ``func`` (args → exit status)."""
    p.description = ("A simulated fixed-wing ArduPilot vehicle: heartbeat, "
                     "mission protocol, parameters, arming, AUTO/RTL/LOITER, "
                     "telemetry, on a clock --speedup times faster than real "
                     "time; scripted faults and ADS-B traffic from --scenario.")
    add_arguments(p)
    p.set_defaults(func=lambda args: asyncio.run(serve(args)))
