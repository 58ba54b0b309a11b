"""A minimal reproducer of pymavlink's poisoned replay window, and our guard.

    python benchmarks/pymavlink_signing_poison.py

A vehicle signs its heartbeats with key K; a ground station checks them with K. A forger, who
does not know K, sends one heartbeat that claims the vehicle's stream (link id, system,
component) with a timestamp a year ahead, signed with another key. Plain pymavlink rejects the
forgery but has already stored its timestamp, so it then rejects every genuine heartbeat;
with :func:`companion.link.signing.guard_replay_window` the genuine ones keep being accepted.
Prints, for each, how many of 100 genuine heartbeats after the forgery were accepted.
"""

from __future__ import annotations

import hashlib
import sys
from importlib.metadata import version
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.link.signing import guard_replay_window  # noqa: E402

TICKS_PER_S = 100_000  # MAVLink 2 signing timestamps: 10 µs since 2015-01-01
NOW = 370_000_000 * TICKS_PER_S // 1000  # any plausible "now"


def signer(key: bytes, timestamp: int, system: int = 1, component: int = 1,
           link_id: int = 0) -> mavlink.MAVLink:
    """A MAVLink 2 encoder that signs as (``link_id``, ``system``, ``component``) with ``key``,
    its timestamp (10 µs since 2015-01-01) starting at ``timestamp``."""
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return mav


def heartbeat(mav: mavlink.MAVLink) -> bytes:
    return bytes(mav.heartbeat_encode(1, 3, 0, 0, 4).pack(mav))


def accepted(receiver: mavlink.MAVLink, packet: bytes) -> bool:
    try:
        return receiver.decode(bytearray(packet)) is not None
    except mavlink.MAVError:
        return False


def genuine_accepted_after_forgery(guarded: bool) -> tuple[bool, int]:
    key = hashlib.sha256(b"the vehicle's passphrase").digest()
    vehicle = signer(key, NOW)
    forger = signer(hashlib.sha256(b"a guess").digest(), NOW + 365 * 86400 * TICKS_PER_S)
    gcs = signer(key, NOW, system=255, component=190, link_id=1)
    if guarded:
        guard_replay_window(gcs)
    assert accepted(gcs, heartbeat(vehicle)), "the genuine stream is set up"
    forged_ok = accepted(gcs, heartbeat(forger))
    return forged_ok, sum(accepted(gcs, heartbeat(vehicle)) for _ in range(100))


def main() -> int:
    print(f"pymavlink {version('pymavlink')}, dialect v20.common")
    for guarded in (False, True):
        forged_ok, n = genuine_accepted_after_forgery(guarded)
        name = "guarded (companion.link.signing)" if guarded else "plain pymavlink"
        print(f"{name:34s} forged packet accepted: {forged_ok!s:5s}  "
              f"genuine accepted after it: {n}/100")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
