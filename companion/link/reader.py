"""Reading a pymavlink connection from the asyncio event loop."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from typing import Any


class Reader:
    """Calls ``on_message`` with every message pymavlink parses from ``conn``, whenever its file
    descriptor is readable. Follows the descriptor when pymavlink swaps it (``tcpin`` moves from
    the listening socket to the accepted one, and back when the peer goes)."""

    def __init__(self, conn: Any, on_message: Callable[[Any], None]):
        self.conn = conn
        self.on_message = on_message
        self._loop: asyncio.AbstractEventLoop | None = None
        self._fd: int | None = None

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._watch(self.conn.fd)

    def stop(self) -> None:
        if self._loop is not None and self._fd is not None:
            self._loop.remove_reader(self._fd)
        self._fd = None

    def _watch(self, fd: int) -> None:
        assert self._loop is not None
        if self._fd is not None:
            self._loop.remove_reader(self._fd)
        self._fd = fd
        self._loop.add_reader(fd, self._readable)

    def _readable(self) -> None:
        while True:
            try:
                m = self.conn.recv_msg()
            except OSError:  # e.g. ECONNREFUSED on udpout before the peer listens
                m = None
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                self.on_message(m)
        if self.conn.fd != self._fd:
            self._watch(self.conn.fd)


async def cancel_and_wait(tasks: list[asyncio.Task[None]]) -> None:
    """Cancel ``tasks`` and wait for each to finish (shutdown in reverse of start-up)."""
    for t in reversed(tasks):
        t.cancel()
    for t in reversed(tasks):
        with contextlib.suppress(asyncio.CancelledError):
            await t
