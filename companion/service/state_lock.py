"""One companion at a time in a state directory.

``sync`` and ``serve`` keep, per vehicle, the records of what they uploaded and of an upload in
progress (``STATE/synced/``, :class:`companion.service.mission_sync.Records`), and ``serve`` its
``status.json``. Two processes working on those at once would each take the other's pending
upload for an interrupted one of its own and recover it, under the other's feet. So each holds
``STATE/lock`` (an advisory ``flock``, released by the kernel when the process ends, however it
ends) for as long as it works, and a second one stops before it connects to anything, naming the
holder: :class:`StateDirBusy` (exit status 4, nothing written to any vehicle). ``sync
--dry-run`` writes nothing and takes no lock (:func:`companion.commands.sync.dry_run`). A
state directory that cannot be made or opened is an :class:`~companion.errors.InputError`
naming it (exit 2).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from companion.errors import InputError, LinkError

LOCK_NAME = "lock"


class StateDirBusy(LinkError):
    """Another companion process holds the state directory. Exit status 4."""


@contextlib.contextmanager
def hold_state_dir(state_dir: Path, who: str) -> Iterator[Path]:
    """Hold ``state_dir``'s lock for the ``with`` body (``who``: what this process is, e.g.
    ``"companion sync"``, written into the lock file for the next one's message)."""
    path = state_dir / LOCK_NAME
    try:
        state_dir.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except PermissionError:
            # another user's lock file (an operator's `sudo companion sync` before the
            # service's first start): a read-only descriptor takes the lock as well, it just
            # cannot say who holds it
            fd = os.open(path, os.O_RDONLY)
    except OSError as e:
        raise InputError(f"cannot lock {path}: {e.strerror}", source=str(state_dir),
                         field="state directory") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            raise StateDirBusy(
                f"{state_dir}: in use by {holder}; nothing was written to the vehicle (one "
                f"companion at a time per state directory: stop it, or give this one "
                f"another --state-dir)") from None
        with contextlib.suppress(OSError):  # read-only: the holder goes unnamed
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{who} (pid {os.getpid()})\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # closing the descriptor releases the lock
