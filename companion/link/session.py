"""The command-line side of a link: ``--connect`` and friends, and opening the vehicle."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

from companion.autopilot.storage import Dialect
from companion.errors import InputError
from companion.link.connection import MavlinkLink, VehicleInfo, signing_key
from companion.mission.protocol import Timeouts


@dataclass(frozen=True, slots=True)
class LinkOptions:
    """How to reach the vehicle (``--connect`` and friends)."""

    url: str
    source_system: int = 255
    heartbeat_timeout_s: float = 10.0
    attempts: int = 5  #: runs of a transfer that timed out or was cancelled
    signing_passphrase_env: str | None = None
    target_system: int | None = None  #: None: the only autopilot heard
    target_component: int | None = None  #: None: the autopilot component heard
    #: seconds without an answer before a mission-protocol message is sent again (the spec's
    #: 1.5 s; items of a download in the same proportion, 0.25 s)
    resend_timeout_s: float = Timeouts().default_s

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> LinkOptions:
        return cls(args.connect, args.source_system, args.heartbeat_timeout, args.attempts,
                   args.signing_passphrase_env, args.target_system, args.target_component,
                   args.resend_timeout)


_DEFAULT = LinkOptions("")


def add_link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", required=True, metavar="URL",
                   help="pymavlink connection: udpout:127.0.0.1:14550 (companion sim's "
                        "default), udpin:HOST:PORT (a vehicle that sends to us), tcp:HOST:PORT "
                        "or /dev/ttyACM0,921600")
    p.add_argument("--source-system", type=int, default=_DEFAULT.source_system, metavar="ID",
                   help=f"our MAVLink system id (default {_DEFAULT.source_system})")
    p.add_argument("--target-system", type=int, metavar="ID",
                   help="the vehicle's MAVLink system id (default: the only autopilot heard; "
                        "several heard is an error listing them)")
    p.add_argument("--target-component", type=int, metavar="ID",
                   help="the autopilot's component id (default: the one whose heartbeat is "
                        "an autopilot's; gimbals, cameras and the like never are)")
    p.add_argument("--heartbeat-timeout", type=float, default=_DEFAULT.heartbeat_timeout_s,
                   metavar="S", help="seconds to wait for the vehicle's heartbeat, and of "
                                     "silence that ends a transfer as a lost link "
                                     f"(default {_DEFAULT.heartbeat_timeout_s:g})")
    p.add_argument("--attempts", type=int, default=_DEFAULT.attempts, metavar="N",
                   help="runs of a transfer that timed out or was cancelled before giving up "
                        f"(each with the spec's 5 retries per message; default "
                        f"{_DEFAULT.attempts})")
    p.add_argument("--resend-timeout", type=float, default=_DEFAULT.resend_timeout_s,
                   metavar="S", help="seconds without an answer before a mission-protocol "
                                     "message is sent again (default "
                                     f"{_DEFAULT.resend_timeout_s:g}, the spec's; the items of "
                                     "a download wait a sixth of it); shorter only for a link "
                                     "that answers at once, such as a simulator on this host")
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


#: How long after the first autopilot heartbeat the command listens for a second system
#: (heartbeats come at 1 Hz); not with ``--target-system``.
SETTLE_S = 1.2


def check_link_options(options: LinkOptions) -> None:
    """Every link option valid (exit 2 naming it) before any traffic."""
    if not 1 <= options.source_system <= 255:
        raise InputError("must be 1..255", source="argument", field="--source-system")
    for field, value in (("--target-system", options.target_system),
                         ("--target-component", options.target_component)):
        if value is not None and not 1 <= value <= 255:
            raise InputError(f"must be 1..255, got {value}", source="argument", field=field)
    if options.attempts < 1:
        raise InputError("must be ≥ 1", source="argument", field="--attempts")
    for field, seconds in (("--heartbeat-timeout", options.heartbeat_timeout_s),
                           ("--resend-timeout", options.resend_timeout_s)):
        if not (math.isfinite(seconds) and seconds > 0):
            raise InputError(f"must be a positive number of seconds, got {seconds:g}",
                             source="argument", field=field)


@asynccontextmanager
async def open_vehicle(options: LinkOptions) -> AsyncIterator[tuple[MavlinkLink, VehicleInfo]]:
    key = signing_key_from_env(options.signing_passphrase_env)
    check_link_options(options)
    # decode=frozenset(): the link's own messages only; telemetry (ATTITUDE at 50 Hz, a flood
    # of it) is skipped before its CRC and fields are looked at
    async with MavlinkLink(options.url, source_system=options.source_system, key=key,
                           decode=frozenset(), target_system=options.target_system,
                           target_component=options.target_component,
                           heartbeat_loss_s=options.heartbeat_timeout_s,
                           timeouts=Timeouts().resending_after(options.resend_timeout_s)) as link:
        vehicle = await link.wait_vehicle(options.heartbeat_timeout_s, settle_s=SETTLE_S)
        yield link, vehicle
