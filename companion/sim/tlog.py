"""The simulator's telemetry log writer (MAVProxy's ``.tlog`` format)."""

from __future__ import annotations

import struct
from typing import IO, Any

#: tlog timestamps are this many microseconds (2026-01-01 UTC) plus the simulated time.
TLOG_EPOCH_US = 1_767_225_600_000_000


class TlogWriter:
    """A telemetry log as MAVProxy writes one: each message's bytes after a big-endian 64-bit
    timestamp in microseconds (here the simulated clock from :data:`TLOG_EPOCH_US`)."""

    def __init__(self, fh: IO[bytes]):
        self.fh = fh

    def write(self, t_s: float, msg: Any) -> None:
        buf = msg.get_msgbuf()
        if buf:
            self.fh.write(struct.pack(">Q", TLOG_EPOCH_US + round(t_s * 1e6)) + bytes(buf))
