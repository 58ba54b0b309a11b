"""The command-line side of a link: ``--connect`` and friends, and opening the vehicle."""

from __future__ import annotations

import argparse
import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from companion.autopilot.storage import Dialect
from companion.errors import InputError
from companion.link.connection import MavlinkLink, VehicleInfo, signing_key


def add_link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", required=True, metavar="URL",
                   help="pymavlink connection: udpout:127.0.0.1:14550 (companion sim's "
                        "default), udpin:HOST:PORT (a vehicle that sends to us), tcp:HOST:PORT "
                        "or /dev/ttyACM0,921600")
    p.add_argument("--source-system", type=int, default=255, metavar="ID",
                   help="our MAVLink system id (default 255)")
    p.add_argument("--heartbeat-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for the vehicle's heartbeat (default 10)")
    p.add_argument("--attempts", type=int, default=5, metavar="N",
                   help="runs of a transfer that timed out or was cancelled before giving up "
                        "(each with the spec's 5 retries per message; default 5)")
    p.add_argument("--signing-passphrase-env", metavar="VAR",
                   help="sign MAVLink 2 with the key derived from the passphrase in this "
                        "environment variable")


def signing_key_from_env(var: str | None) -> bytes | None:
    """The signing key of ``--signing-passphrase-env VAR`` (None without the option)."""
    if not var:
        return None
    passphrase = os.environ.get(var)
    if not passphrase:
        raise InputError(f"environment variable {var} is not set", source="argument",
                         field="--signing-passphrase-env")
    return signing_key(passphrase)


def dialect_of(vehicle: VehicleInfo) -> Dialect:
    return Dialect.ARDUPILOT if vehicle.is_ardupilot else Dialect.EXACT


@asynccontextmanager
async def open_vehicle(args: argparse.Namespace) -> AsyncIterator[tuple[MavlinkLink,
                                                                         VehicleInfo]]:
    key = signing_key_from_env(args.signing_passphrase_env)
    if not 1 <= args.source_system <= 255:
        raise InputError("must be 1..255", source="argument", field="--source-system")
    if args.attempts < 1:
        raise InputError("must be ≥ 1", source="argument", field="--attempts")
    async with MavlinkLink(args.connect, source_system=args.source_system, key=key) as link:
        vehicle = await link.wait_vehicle(args.heartbeat_timeout)
        yield link, vehicle
