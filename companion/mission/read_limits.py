"""The limits of the bounded readers (:mod:`companion.mission.safe_load`, and PyYAML's readers in
:mod:`companion.mission.pyyaml_reader`, which it imports only when it needs them), the plain
decimals both read as Python does, and how a value is cut for a message."""

from __future__ import annotations

import re

MAX_FILE_BYTES = 16 * 1024 * 1024  #: larger than any mission (655 items) or problem file
MAX_DEPTH = 64  #: nesting of lists and mappings (a .plan needs 6)
MAX_NODES = 200_000  #: YAML nodes after expanding aliases (20,000 buildings)
MAX_NUMBER_CHARS = 64  #: characters of one number (a float64 needs 24)
MAX_SHOWN_CHARS = 80  #: characters of a value shown in a message

#: plain decimals whose value is Python's own reading of the text (YAML 1.1 reads ``012`` as
#: octal, ``1_000`` without the ``_``, ``1:30`` in base 60: those take PyYAML's way)
PLAIN_FLOAT = re.compile(r"-?[0-9]+\.[0-9]+(?:[eE][-+][0-9]+)?\Z")
PLAIN_INT = re.compile(r"-?(?:0|[1-9][0-9]*)\Z")


def cut(text: str) -> str:
    """``text`` cut to :data:`MAX_SHOWN_CHARS` characters."""
    return text if len(text) <= MAX_SHOWN_CHARS else text[:MAX_SHOWN_CHARS - 1] + "…"
