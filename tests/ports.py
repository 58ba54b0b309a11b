"""Free ports on 127.0.0.1 for the tests, the SITL scenarios and the benchmarks (one helper).

A port found free here may be taken by another process before the peer binds it: give a peer
that can bind port 0 itself (``udpin:127.0.0.1:0``, then ask it which port it got) port 0.
"""

from __future__ import annotations

import socket


def _free_port(kind: socket.SocketKind) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    """A UDP port free now, for a peer that is not given port 0."""
    return _free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    """A TCP port free now, for a peer that is not given port 0."""
    return _free_port(socket.SOCK_STREAM)
