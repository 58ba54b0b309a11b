"""The link against a hostile peer, on loopback: a reader that always returns to the event
loop, a TCP peer that closes is a lost link at once, with nothing on stdout, and a shutdown
that passes on a cancellation of its caller."""

from __future__ import annotations

import asyncio
import re
import socket
import threading

import pytest

from companion.errors import LinkError
from companion.link.codec import mavlink
from companion.link.connection import MavlinkLink
from companion.link.reader import MESSAGES_PER_WAKE, Reader, cancel_and_wait
from companion.mission.protocol import Download, Result


class _Endless:
    """A connection with an endless supply of messages (a flood that never pauses)."""

    fd = -1

    class _Mav:
        @staticmethod
        def buf_len() -> int:
            return 0

    mav = _Mav()

    def __init__(self) -> None:
        self.read = 0

    def recv_msg(self):
        self.read += 1
        assert self.read < 10 * MESSAGES_PER_WAKE, "the reader never returned"
        return mavlink.MAVLink_attitude_message(0, 0.1, 0.2, 0.3, 0, 0, 0)


def test_one_wake_up_of_the_reader_handles_a_bounded_number_of_messages() -> None:
    conn = _Endless()
    seen = []
    r = Reader(conn, seen.append)
    r._fd = conn.fd
    r._readable()
    assert len(seen) == MESSAGES_PER_WAKE and r.full_wakes == 1


def test_a_tcp_peer_that_closes_is_a_lost_link_with_nothing_on_stdout(capsys) -> None:
    """fuzz-repro ``tcp-close-mid-upload``: pymavlink printed "EOF on TCP socket" for ever."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def vehicle() -> None:
        peer, _ = server.accept()
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        peer.sendall(mav.heartbeat_encode(1, 3, 0, 0, 4).pack(mav))
        peer.recv(1024)  # our first message (a heartbeat or the request): then close
        peer.close()
        server.close()

    t = threading.Thread(target=vehicle, daemon=True)
    t.start()

    async def go():
        async with MavlinkLink(f"tcp:127.0.0.1:{port}") as link:
            await link.wait_vehicle(5.0)
            loop = asyncio.get_running_loop()
            start = loop.time()
            out = await link.run(Download())
            return out, loop.time() - start, link.closed

    out, took, closed = asyncio.run(go())
    t.join(5.0)
    # closed, or reset where our next message reached the closed socket first: both are true
    said = re.compile(r"the TCP peer (closed|reset) the connection")
    assert out.result is Result.LINK_LOST and said.search(out.detail), out.detail
    assert closed is not None and said.fullmatch(closed), closed
    assert took < 1.0  # not the 9 s of per-message timeouts
    assert capsys.readouterr().out == ""


def test_a_send_the_transport_refuses_ends_the_transfer_as_a_lost_link(capsys) -> None:
    """The peer closes between two of our messages: the send fails (a reset) and the transfer
    ends LINK_LOST with the reason, the cancel it would send not getting through either; it
    raised the send's LinkError out of ``run`` before."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]
    done = threading.Event()

    def vehicle() -> None:
        peer, _ = server.accept()
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        peer.sendall(mav.heartbeat_encode(1, 3, 0, 0, 4).pack(mav))
        done.wait(5.0)
        peer.close()
        server.close()

    t = threading.Thread(target=vehicle, daemon=True)
    t.start()
    refused = "cannot send on the test link: the TCP peer reset the connection"

    async def go():
        async with MavlinkLink(f"tcp:127.0.0.1:{port}") as link:
            await link.wait_vehicle(5.0)

            def send(msg) -> None:
                raise LinkError(refused)

            link.send = send
            try:
                return await link.run(Download())
            finally:
                done.set()

    out = asyncio.run(go())
    t.join(5.0)
    assert out.result is Result.LINK_LOST and out.detail == refused
    assert capsys.readouterr().out == ""


def test_a_vehicle_that_connects_to_our_tcpin_and_closes_is_a_lost_link(capsys) -> None:
    """``tcpin:`` (companion listens, the vehicle connects): pymavlink's ``mavtcpin`` returns
    ``b""`` for ever from a closed peer (the socket stays readable: a busy loop that only the
    heartbeat's silence ended, 10 s later), and on a reset swaps back to the listening socket
    without a word. Either is a lost link at once."""
    for how in ("close", "reset"):
        async def go(how=how):
            async with MavlinkLink("tcpin:127.0.0.1:0") as link:
                port = link._conn.listen.getsockname()[1]

                def vehicle() -> None:
                    peer = socket.create_connection(("127.0.0.1", port))
                    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
                    peer.sendall(mav.heartbeat_encode(1, 3, 0, 0, 4).pack(mav))
                    peer.recv(1024)  # our first message (a heartbeat or the request)
                    if how == "reset":  # RST instead of FIN
                        peer.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER,
                                        b"\x01\x00\x00\x00\x00\x00\x00\x00")
                    peer.close()

                t = threading.Thread(target=vehicle, daemon=True)
                t.start()
                await link.wait_vehicle(5.0)
                loop = asyncio.get_running_loop()
                start = loop.time()
                out = await link.run(Download())
                t.join(5.0)
                return out, loop.time() - start, link.closed

        out, took, closed = asyncio.run(go())
        assert out.result is Result.LINK_LOST, (how, out)
        assert closed is not None and "the TCP peer" in closed, (how, closed)
        assert took < 2.0, (how, took)  # not the heartbeat's 10 s of silence
    assert capsys.readouterr().out == ""


async def _worker(cleaning: asyncio.Event, release: asyncio.Event) -> None:
    """Runs until cancelled, then cleans up until ``release`` is set."""
    try:
        await asyncio.Event().wait()
    finally:
        cleaning.set()
        await release.wait()


def test_cancel_and_wait_swallows_the_cancellation_of_the_tasks_only() -> None:
    async def go():
        cleaning, release = asyncio.Event(), asyncio.Event()
        release.set()
        tasks = [asyncio.create_task(_worker(cleaning, release)) for _ in range(2)]
        await asyncio.sleep(0)
        await cancel_and_wait(tasks)
        return [t.cancelled() for t in tasks]

    assert asyncio.run(go()) == [True, True]


def test_cancel_and_wait_raises_a_task_s_own_error() -> None:
    async def failing() -> None:
        try:
            await asyncio.Event().wait()
        finally:
            raise RuntimeError("cleanup failed")

    async def go():
        t = asyncio.create_task(failing())
        await asyncio.sleep(0)
        await cancel_and_wait([t])

    with pytest.raises(RuntimeError, match="cleanup failed"):
        asyncio.run(go())


def test_cancel_and_wait_passes_on_a_cancellation_of_its_caller() -> None:
    """The caller cancelled while the tasks clean up: it ends cancelled (it used to return as
    if nothing happened), and only after the tasks have finished."""
    async def go():
        cleaning, release = asyncio.Event(), asyncio.Event()
        worker = asyncio.create_task(_worker(cleaning, release))
        await asyncio.sleep(0)
        caller = asyncio.create_task(cancel_and_wait([worker]))
        await cleaning.wait()
        caller.cancel()
        for _ in range(5):
            await asyncio.sleep(0)
        waited = not caller.done() and not worker.done()
        release.set()
        await asyncio.wait([caller])
        return caller.cancelled(), worker.cancelled(), waited

    assert asyncio.run(go()) == (True, True, True)


def test_frames_the_link_does_not_read_are_counted_not_decoded() -> None:
    """The commands' link (``decode=frozenset()``): a burst of ATTITUDE frames (a telemetry
    flood) is skipped undecoded and counted; the heartbeat in the same datagram is read. All
    200 of them: the frames left in pymavlink's buffer when a wake-up reached its limit used to
    wait for another datagram (13 of 205 here, the last datagram's heartbeat among them)."""
    async def go():
        seen: list[str] = []
        async with MavlinkLink("udpin:127.0.0.1:0", decode=frozenset(),
                               on_message=lambda m: seen.append(m.get_type())) as link:
            port = link._conn.port.getsockname()[1]
            tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            burst = tx.attitude_encode(0, 0.1, 0.2, 0.3, 0, 0, 0).pack(tx) * 40 + \
                tx.heartbeat_encode(1, 3, 0, 0, 4).pack(tx)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                for _ in range(5):
                    s.sendto(burst, ("127.0.0.1", port))
                vehicle = await link.wait_vehicle(5.0)
                for _ in range(50):
                    if link._reader.not_decoded >= 200:
                        break
                    await asyncio.sleep(0.02)
            return seen, link._reader.not_decoded, vehicle

    seen, not_decoded, vehicle = asyncio.run(go())
    assert not_decoded == 200 and "ATTITUDE" not in seen
    assert "HEARTBEAT" in seen and vehicle.system == 1
