"""The command-line side of a link: ``--connect`` and friends, and opening the vehicle."""

from __future__ import annotations

import argparse
import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

from companion.autopilot.storage import Dialect
from companion.errors import InputError
from companion.link.connection import MavlinkLink, VehicleInfo, signing_key


@dataclass(frozen=True, slots=True)
class LinkOptions:
    """How to reach the vehicle (``--connect`` and friends)."""

    url: str
    source_system: int = 255
    heartbeat_timeout_s: float = 10.0
    attempts: int = 5  #: runs of a transfer that timed out or was cancelled
    signing_passphrase_env: str | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> LinkOptions:
        return cls(args.connect, args.source_system, args.heartbeat_timeout, args.attempts,
                   args.signing_passphrase_env)


_DEFAULT = LinkOptions("")


def add_link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", required=True, metavar="URL",
                   help="pymavlink connection: udpout:127.0.0.1:14550 (companion sim's "
                        "default), udpin:HOST:PORT (a vehicle that sends to us), tcp:HOST:PORT "
                        "or /dev/ttyACM0,921600")
    p.add_argument("--source-system", type=int, default=_DEFAULT.source_system, metavar="ID",
                   help=f"our MAVLink system id (default {_DEFAULT.source_system})")
    p.add_argument("--heartbeat-timeout", type=float, default=_DEFAULT.heartbeat_timeout_s,
                   metavar="S", help="seconds to wait for the vehicle's heartbeat "
                                     f"(default {_DEFAULT.heartbeat_timeout_s:g})")
    p.add_argument("--attempts", type=int, default=_DEFAULT.attempts, metavar="N",
                   help="runs of a transfer that timed out or was cancelled before giving up "
                        f"(each with the spec's 5 retries per message; default "
                        f"{_DEFAULT.attempts})")
    p.add_argument("--signing-passphrase-env", metavar="VAR",
                   help="sign MAVLink 2 with the key derived from the passphrase in this "
                        "environment variable")


def dialect_of(vehicle: VehicleInfo) -> Dialect:
    return Dialect.ARDUPILOT if vehicle.is_ardupilot else Dialect.EXACT


@asynccontextmanager
async def open_vehicle(options: LinkOptions) -> AsyncIterator[tuple[MavlinkLink, VehicleInfo]]:
    key = None
    if options.signing_passphrase_env:
        passphrase = os.environ.get(options.signing_passphrase_env)
        if not passphrase:
            raise InputError(f"environment variable {options.signing_passphrase_env} is not set",
                             source="argument", field="--signing-passphrase-env")
        key = signing_key(passphrase)
    if not 1 <= options.source_system <= 255:
        raise InputError("must be 1..255", source="argument", field="--source-system")
    if options.attempts < 1:
        raise InputError("must be ≥ 1", source="argument", field="--attempts")
    async with MavlinkLink(options.url, source_system=options.source_system, key=key) as link:
        vehicle = await link.wait_vehicle(options.heartbeat_timeout_s)
        yield link, vehicle
