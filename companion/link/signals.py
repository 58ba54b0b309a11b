"""SIGINT and SIGTERM while a command talks to the vehicle.

:func:`interruptible` runs a command's coroutine with both signals turned into a cancellation
of it. :func:`companion.link.safe_write.safe_push` catches that cancellation during a write,
restores and verifies the backup and raises :class:`~companion.errors.Interrupted` saying what
the vehicle holds; a second signal cancels the restore, which still says what is known.
Elsewhere (reading the vehicle, planning) nothing has been written and the vehicle is as it was.
The exit status is 128 + the first signal's number: 130 (SIGINT), 143 (SIGTERM).
"""

from __future__ import annotations

import asyncio
import signal
from collections.abc import Coroutine
from typing import Any, TypeVar

from companion.errors import Interrupted

T = TypeVar("T")
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def handled(task: asyncio.Task[Any]) -> None:
    """``task``'s cancellation was handled (a restore runs, or an Interrupted is raised in its
    place): Python ≥ 3.11 counts cancellations and is told (``Task.uncancel``); 3.10 keeps no
    count and has no ``uncancel``."""
    uncancel = getattr(task, "uncancel", None)
    if uncancel is not None:
        uncancel()


async def interruptible(work: Coroutine[Any, Any, T]) -> T:
    """``await work`` with SIGINT/SIGTERM cancelling it (see the module)."""
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    assert task is not None
    received: list[int] = []

    def on_signal(signum: int) -> None:
        received.append(signum)
        task.cancel()

    for s in SIGNALS:
        loop.add_signal_handler(s, on_signal, s)
    try:
        return await work
    except Interrupted as e:  # from a write: its message says what the vehicle holds
        signum = received[0] if received else e.signum
        raise Interrupted(f"interrupted by {signal.Signals(signum).name} {e}", signum,
                          verified=e.verified) from None
    except asyncio.CancelledError:
        if not received:
            raise
        handled(task)
        raise Interrupted(f"interrupted by {signal.Signals(received[0]).name}; nothing was being "
                          "written to the vehicle, it holds what it held", received[0]) from None
    finally:
        for s in SIGNALS:
            loop.remove_signal_handler(s)
