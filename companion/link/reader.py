"""Reading a pymavlink connection from the asyncio event loop, under any message rate.

Each wake-up parses at most :data:`MESSAGES_PER_WAKE` messages (garbage and frames the link does
not decode, :func:`companion.link.codec.decode_only`, counted too) and returns to the loop, so
a flood of telemetry or noise cannot starve the timers that end transfers; the rest waits in
the socket (the kernel drops what does not fit: memory stays bounded). A TCP peer
that closes is a link failure reported once (``on_closed``), never pymavlink's EOF handling,
which prints "EOF on TCP socket" on stdout and is called again at once, for ever (``tcp:``), or
reads nothing from the closed socket for ever (``tcpin:``).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from companion.link.codec import NOT_DECODED

#: Messages (or garbage bytes pymavlink reports as BAD_DATA) parsed per wake-up of the reader.
MESSAGES_PER_WAKE = 64


class PeerClosed(ConnectionError):
    """The TCP peer closed the connection (or reset it)."""


def _closed(what: str) -> Callable[[], None]:
    def handler() -> None:
        raise PeerClosed(what)
    return handler


def _guard_tcpin(conn: Any) -> None:
    """pymavlink's TCP server (``tcpin:``, the vehicle connects to us) returns ``b""`` for ever
    from a peer that closed (the socket stays readable: a busy loop the heartbeat's silence
    ended only seconds later) and, on a reset, closes it and goes back to the listening socket
    without a word. Both raise :class:`PeerClosed` instead; waiting for the first peer (no
    connection yet) is as before."""
    recv = conn.recv

    def guarded(n: int | None = None) -> Any:
        peer = conn.port
        data = recv(n)
        if peer is not None:
            if conn.port is None:
                raise PeerClosed("the TCP peer reset the connection")
            if isinstance(data, bytes) and not data:  # EAGAIN is "" (str) in pymavlink
                raise PeerClosed("the TCP peer closed the connection")
        return data

    conn.recv = guarded


def guard_transport(conn: Any) -> None:
    """Make pymavlink's TCP client raise :class:`PeerClosed` where it prints and "reconnects"
    (``autoreconnect=False``: it does nothing, and the readable socket wakes us again), and its
    TCP server where it spins or silently listens again (:func:`_guard_tcpin`)."""
    if hasattr(conn, "handle_eof"):
        conn.handle_eof = _closed("the TCP peer closed the connection")
    if hasattr(conn, "handle_disconnect"):
        conn.handle_disconnect = _closed("the TCP peer reset the connection")
    if hasattr(conn, "listen") and hasattr(conn, "port"):
        _guard_tcpin(conn)


class Reader:
    """Calls ``on_message`` with every message pymavlink parses from ``conn``, whenever its file
    descriptor is readable, at most :data:`MESSAGES_PER_WAKE` per wake-up. Follows the
    descriptor when pymavlink swaps it (``tcpin`` moves from the listening socket to the
    accepted one, and back when the peer goes). ``on_closed`` is called once, with the reason,
    when a TCP peer closes; reading stops then."""

    def __init__(self, conn: Any, on_message: Callable[[Any], None],
                 on_closed: Callable[[str], None] | None = None):
        self.conn = conn
        self.on_message = on_message
        self.on_closed = on_closed
        self.bad_data = 0  #: garbage seen (BAD_DATA)
        self.not_decoded = 0  #: frames of types the link does not read (codec.decode_only)
        self.full_wakes = 0  #: wake-ups that stopped at the limit with more to read
        self._loop: asyncio.AbstractEventLoop | None = None
        self._fd: int | None = None
        self._again = False  #: a read of what is left in pymavlink's buffer is scheduled
        guard_transport(conn)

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

    def _next(self) -> Any:
        """The next message: first those left in pymavlink's buffer (a UDP datagram can hold
        many, and ``recv_msg`` reads another datagram for each one it returns: under a flood of
        packed datagrams its buffer would grow without end), then from the descriptor."""
        mav = self.conn.mav
        if mav.buf_len() > 0:
            m = mav.parse_char(b"")
            if m is not None:
                if m is not NOT_DECODED:  # pymavlink's bookkeeping: not for frames skipped
                    self.conn.post_message(m)
                return m
        return self.conn.recv_msg()

    def _readable(self) -> None:
        for _ in range(MESSAGES_PER_WAKE):
            try:
                m = self._next()
            except PeerClosed as e:
                self.stop()
                if self.on_closed is not None:
                    self.on_closed(str(e))
                return
            except OSError:  # e.g. ECONNREFUSED on udpout before the peer listens
                m = None
            if m is None:
                break
            if m is NOT_DECODED:
                self.not_decoded += 1
            elif m.get_type() == "BAD_DATA":
                self.bad_data += 1
            else:
                self.on_message(m)
        else:
            self.full_wakes += 1
            if not self._again and self.conn.mav.buf_len() > 0:
                # frames left in pymavlink's buffer (the rest of a packed datagram) wake
                # nothing: read them on the loop's next turn (timers run first)
                self._again = True
                assert self._loop is not None
                self._loop.call_soon(self._buffered)
        if self._fd is not None and self.conn.fd != self._fd:
            self._watch(self.conn.fd)

    def _buffered(self) -> None:
        self._again = False
        if self._fd is not None:
            self._readable()


async def cancel_and_wait(tasks: list[asyncio.Task[None]]) -> None:
    """Cancel ``tasks`` and wait for each to finish (shutdown in reverse of start-up).

    Their own cancellation is the expected end and is swallowed (an exception a task ended with
    is raised). A cancellation of the *caller* while it waits is not swallowed: the tasks (all
    cancelled already) are still waited for, then ``CancelledError`` is raised in the caller.
    ``asyncio.wait`` never raises for the tasks' own cancellation, so a ``CancelledError`` out
    of it is the caller's."""
    for t in reversed(tasks):
        t.cancel()
    if not tasks:
        return
    try:
        await asyncio.wait(tasks)
    except asyncio.CancelledError:
        await asyncio.wait(tasks)  # a second cancellation of the caller ends this one too
        raise
    for t in reversed(tasks):
        if not t.cancelled():
            t.result()
