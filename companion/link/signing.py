"""MAVLink 2 signing that one forged packet cannot poison.

pymavlink's ``MAVLink.check_signature`` (generated into every dialect, pymavlink 2.4.x) stores a
packet's timestamp as the newest of its stream (link id, system, component) *before* it compares
the signature. A packet signed with a wrong key but claiming a vehicle's stream and a timestamp
far in the future is rejected, yet from then on every genuine packet of that stream is "older"
and rejected too: one forged packet silences a signed link until the forged time passes.

:func:`setup_signing` signs a connection as pymavlink does and puts a check in front: a packet
whose signature does not match the key is refused before pymavlink sees its timestamp, so only
authentic packets move the replay window (pymavlink's own replay check then runs unchanged).
"""

from __future__ import annotations

import hashlib
import hmac
from typing import Any

#: A MAVLink 2 signature block: link id (1), timestamp (6), signature (6).
SIGNATURE_BYTES = 6


def signature_matches(key: bytes, packet: bytes | bytearray) -> bool:
    """Whether the last 6 bytes of a signed MAVLink 2 ``packet`` are its signature with ``key``
    (the first 48 bits of SHA-256 over the key and everything before the signature)."""
    if len(packet) <= SIGNATURE_BYTES:
        return False
    digest = hashlib.sha256(key + bytes(packet[:-SIGNATURE_BYTES])).digest()
    return hmac.compare_digest(digest[:SIGNATURE_BYTES], bytes(packet[-SIGNATURE_BYTES:]))


def guard_replay_window(mav: Any) -> None:
    """Make ``mav`` (a pymavlink ``MAVLink`` object) refuse a packet whose signature does not
    match its key before its timestamp is looked at; authentic packets go through pymavlink's
    own check (replay window, then the signature again)."""
    check = mav.check_signature

    def checked(packet: bytearray, src_system: int, src_component: int) -> bool:
        key = mav.signing.secret_key
        if key is None or not signature_matches(key, packet):
            return False
        return bool(check(packet, src_system, src_component))

    mav.check_signature = checked


def setup_signing(conn: Any, key: bytes) -> None:
    """Sign what ``conn`` (a pymavlink ``mavfile``) sends with ``key`` and accept only packets
    signed with it, with the replay window guarded (:func:`guard_replay_window`)."""
    conn.setup_signing(key, sign_outgoing=True)
    guard_replay_window(conn.mav)
