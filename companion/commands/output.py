"""The ``--json`` document on stdout, encoded by orjson (a 3,000-waypoint plan: 0.1 s with the
standard library's encoder, 0.01 s with orjson; ``benchmarks/cli_bench.py``), and the lines
told on stderr beside it (:func:`tell_stderr`)."""

from __future__ import annotations

import contextlib
import sys

import orjson

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing (plan's start-up)
if TYPE_CHECKING:
    from typing import Any

_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS | orjson.OPT_APPEND_NEWLINE


def print_json(doc: Any) -> None:
    """Write ``doc`` as one line of JSON and a newline on stdout (non-finite floats as null):
    orjson's UTF-8 bytes straight to the binary stream when there is one (a 3 MB document
    spent 60 ms being decoded and encoded again by the text layer)."""
    data = orjson.dumps(doc, option=_OPTIONS)
    binary = getattr(sys.stdout, "buffer", None)
    if binary is None:  # a text-only stream (io.StringIO)
        sys.stdout.write(data.decode())
        return
    sys.stdout.flush()  # what was printed before comes first
    binary.write(data)
    binary.flush()


def tell_stderr(line: str) -> None:
    """``line`` on stderr (stdout is the report, or the one JSON document of --json); nothing
    without a usable stderr: closed (``2>&-``: Python's ``sys.stderr`` is None, and
    ``print`` would write to stdout) or broken (its ``BrokenPipeError`` would end the
    command, taken by ``cli.main`` for a closed stdout: exit 0 with nothing done)."""
    if sys.stderr is None:
        return
    with contextlib.suppress(OSError):
        print(line, file=sys.stderr, flush=True)
