"""Typed errors, each with the exit status the CLI gives it (docs/file-formats.md)."""

from __future__ import annotations


class CompanionError(Exception):
    """Base of every error the CLI reports as a one-line message."""

    exit_code = 1


class InputError(CompanionError, ValueError):
    """Bad input: the user's file or arguments. Exit status 2.

    ``source`` names the file (or ``"argument"``), ``field`` the key or item at fault.
    """

    exit_code = 2

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        self.message = message
        self.source = source
        self.field = field
        where = ": ".join(x for x in (source, field) if x)
        super().__init__(f"{where}: {message}" if where else message)

    def located(self, source: str) -> InputError:
        """This error, naming the file ``source`` if it names none yet."""
        return self if self.source else InputError(self.message, source=source,
                                                   field=self.field)


class InfeasibleError(CompanionError):
    """No feasible path at some corner. Exit status 3."""

    exit_code = 3

    def __init__(self, message: str, *, corner: int | None = None, tried: tuple[str, ...] = ()):
        self.corner = corner
        self.tried = tried
        super().__init__(message)


class LinkError(CompanionError):
    """The vehicle or the link failed us (timeouts, refusals, mismatches). Exit status 4."""

    exit_code = 4


class Interrupted(CompanionError):
    """SIGINT or SIGTERM: the work stopped, and the message says what is on the vehicle
    (``verified``: a mission known and read back, or nothing written; ``False``: not known).
    Exit status 128 + the signal's number (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, message: str, signum: int = 2, *, verified: bool = True):
        self.signum = signum
        self.verified = verified
        self.exit_code = 128 + signum
        super().__init__(message)
