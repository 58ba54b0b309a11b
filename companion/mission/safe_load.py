"""Reading untrusted files in bounded time and memory: text, YAML and JSON.

Every failure is an :class:`~companion.errors.InputError` naming the file: a file larger than
:data:`MAX_FILE_BYTES`, text that is not UTF-8, YAML or JSON nested deeper than
:data:`MAX_DEPTH`, a YAML document whose aliases expand past :data:`MAX_NODES` nodes (an
"alias bomb"), and numbers written with more than :data:`MAX_NUMBER_CHARS` characters (no
5,000-digit integers). :func:`shown` is how a value from such a file appears in a message: at
most :data:`MAX_SHOWN_CHARS` characters, however large the value.

A YAML document of the plain subset (:func:`_plain_subset`: problem and obstacle files as ours
are written) is read here without PyYAML, whose import alone is some 100 M instructions of
``companion plan``'s start-up; any other is read by PyYAML
(:mod:`companion.mission.pyyaml_reader`), with the same value where both read one.
"""

from __future__ import annotations

import json
import math
import re
import reprlib
import sys

from companion.errors import InputError
from companion.mission.read_limits import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    MAX_NUMBER_CHARS,
    MAX_SHOWN_CHARS,
    PLAIN_FLOAT,
    PLAIN_INT,
    cut,
)

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing (plan's start-up)
if TYPE_CHECKING:
    from pathlib import Path
    from typing import Any

__all__ = ["cut", "MAX_DEPTH", "MAX_FILE_BYTES", "MAX_NODES", "MAX_NUMBER_CHARS", "MAX_SHOWN_CHARS",
           "load_json_text", "load_yaml_text", "read_text", "shown"]

_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxtuple = _REPR.maxlist = _REPR.maxdict = _REPR.maxset = 4
_REPR.maxstring = _REPR.maxlong = _REPR.maxother = MAX_SHOWN_CHARS


def shown(value: Any) -> str:
    """``repr(value)`` cut to :data:`MAX_SHOWN_CHARS` characters (bounded work for any size)."""
    return cut(_REPR.repr(value))


def read_text(path: str | Path, source: str | None = None) -> str:
    """The UTF-8 text of ``path`` (at most :data:`MAX_FILE_BYTES`), else an InputError."""
    src = source or str(path)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise InputError(f"cannot read: {e.strerror or e}", source=src) from None
    if len(data) > MAX_FILE_BYTES:
        raise InputError(f"larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB: not a file of "
                         "ours", source=src)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise InputError(f"not UTF-8 text (byte 0x{data[e.start]:02x})", source=src,
                         field=f"line {line}") from None


# --- YAML --------------------------------------------------------------------------------------
#: the plain subset's words: a letter or ``_`` first, so that YAML 1.1 reads each as a string,
#: but for these (booleans and nulls, left to PyYAML); a key has no ``.``, a value in a block
#: (not in brackets or braces) may be several words with one space between them
_NOT_STRINGS = frozenset({"yes", "Yes", "YES", "no", "No", "NO", "true", "True", "TRUE", "false",
                          "False", "FALSE", "on", "On", "ON", "off", "Off", "OFF", "null", "Null",
                          "NULL"})
_KEY = re.compile(r"([A-Za-z_][A-Za-z0-9_-]{0,127}):(?: +(.*))?\Z")
_FLOW_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,127}\Z")
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*\Z")
_WORDS = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*(?: [A-Za-z0-9_.-]+)*\Z")
#: a decimal with a point (``PLAIN_FLOAT``) within MAX_NUMBER_CHARS; lines of three in brackets
#: as list items (waypoints) are most of a large problem and are read a run of them at a time
_DECIMAL = r"-?[0-9]{1,28}\.[0-9]{1,28}(?:[eE][-+][0-9]{1,3})?"
_TRIPLE_ITEM = r"- +\[ *" + r" *, *".join([_DECIMAL] * 3) + r" *\] *\n"
_TRIPLE_RUNS: dict[int, re.Pattern] = {}  #: per indent: lines of ``_TRIPLE_ITEM``, one or more
#: possessive where ``re`` has it (3.11): a greedy repeat keeps a backtracking stack that grows
#: by some 1.7 kB a line (5 MB of fresh pages for 3,000 waypoints)
_ONE_OR_MORE = "++" if sys.version_info >= (3, 11) else "+"


def _triple_run(indent: int) -> re.Pattern:
    run = _TRIPLE_RUNS.get(indent)
    if run is None:
        run = _TRIPLE_RUNS[indent] = re.compile(f"(?: {{{indent}}}{_TRIPLE_ITEM}){_ONE_OR_MORE}")
    return run


class _NotPlain(Exception):
    """The document is outside the plain subset: PyYAML reads it."""


def _scalar(text: str, words: re.Pattern) -> Any:
    """A plain scalar of the subset: a decimal (``PLAIN_FLOAT``, ``PLAIN_INT``) or a string."""
    if PLAIN_FLOAT.match(text):
        if len(text) > MAX_NUMBER_CHARS:
            raise _NotPlain
        return float(text)
    if PLAIN_INT.match(text):
        if len(text) > MAX_NUMBER_CHARS:
            raise _NotPlain
        return int(text)
    if words.match(text) and text not in _NOT_STRINGS:
        return text
    raise _NotPlain


def _value(text: str) -> tuple[Any, int]:
    """A value on one line: a scalar, a flow list of scalars or a flow mapping of word keys to
    scalars; and the values it counts (towards MAX_NODES)."""
    first = text[:1]
    if first == "[" or first == "{":
        if text[-1] != ("]" if first == "[" else "}"):
            raise _NotPlain
        inner = text[1:-1].strip(" ")
        items = inner.split(",") if inner else []
        if first == "[":
            return [_scalar(t.strip(" "), _WORD) for t in items], len(items) + 1
        out = {}
        for item in items:
            key, colon, rest = item.strip(" ").partition(":")
            if not colon or rest[:1] != " " or not _FLOW_KEY.match(key) or key in _NOT_STRINGS:
                raise _NotPlain
            out[key] = _scalar(rest.strip(" "), _WORD)
        return out, 2 * len(items) + 1
    return _scalar(text, _WORDS), 1


def _plain_subset(text: str) -> Any:
    """The value of ``text`` when it is a document of the plain subset, else raises _NotPlain.

    The subset, every value of which YAML 1.1 (PyYAML) reads the same: a mapping at the left
    margin of word keys to values on the key's line (``_value``), to a block list of values on
    lines of their own (``- value``), more indented than the key or as indented, or to a
    mapping of the same kind more indented; comments after a space or on lines of their own,
    in printable characters; blank lines. Within the limits (MAX_DEPTH, MAX_NODES,
    MAX_NUMBER_CHARS). Anything else, a tab, a quote, an anchor, a tag, a key without a value,
    a value over two lines, is not in it."""
    root: dict = {}
    frames: list[tuple[int, Any]] = [(0, root)]  # (indent, the list or dict there), innermost last
    pending: tuple[dict, str, int] | None = None  # a key whose value is the block below it
    count = 0
    pos, end = 0, len(text)
    while pos < end:
        eol = text.find("\n", pos)
        if eol < 0:
            eol = end
        line, pos = text[pos:eol], eol + 1
        if "#" in line:
            cut_at = line.index("#")
            if cut_at and line[cut_at - 1] != " " or not line[cut_at + 1:].isprintable():
                raise _NotPlain
            line = line[:cut_at]
        line = line.rstrip(" ")
        if not line:
            continue
        body = line.lstrip(" ")
        indent = len(line) - len(body)
        item = body[:2] == "- "
        if pending is not None:
            parent, key, at = pending
            pending = None
            if item and indent >= at:
                new: Any = []
            elif not item and indent > at:
                new = {}
            else:
                raise _NotPlain
            if len(frames) > MAX_DEPTH:
                raise _NotPlain
            parent[key] = new
            frames.append((indent, new))
            count += 1
        else:
            while frames[-1][0] > indent:
                frames.pop()
            if frames[-1][0] != indent:
                raise _NotPlain
            if not item and type(frames[-1][1]) is list and len(frames) > 1 and \
                    frames[-2][0] == indent:  # a key after a list as indented as its own key
                frames.pop()
        top = frames[-1][1]
        if item:
            if type(top) is not list:
                raise _NotPlain
            value, n = _value(body[2:].lstrip(" "))
            top.append(value)
            run = _triple_run(indent).match(text, pos)
            if run is not None:  # the lines after it: waypoints, three decimals each
                xs = list(map(float, text[pos:run.end()].replace("- ", " ").replace(
                    "[", " ").replace("]", " ").replace(",", " ").split()))
                top.extend(xs[i:i + 3] for i in range(0, len(xs), 3))
                n += len(xs) // 3 * 4
                pos = run.end()
        else:
            m = _KEY.match(body)
            if m is None or type(top) is not dict:
                raise _NotPlain
            key, rest = m.groups()
            if key in _NOT_STRINGS:
                raise _NotPlain
            if rest is None:
                pending, n = (top, key, indent), 1
            else:
                top[key], n = _value(rest)
                n += 1
        count += n
        if count > MAX_NODES:
            raise _NotPlain
    if pending is not None or not root:
        raise _NotPlain
    return root


def load_yaml_text(text: str, source: str) -> Any:
    """The one YAML document in ``text`` (safe types only), within the limits above: a
    document of the plain subset (``_plain_subset``: a problem file as ours are written)
    read here, any other by PyYAML (:mod:`companion.mission.pyyaml_reader`), which is then
    imported."""
    try:
        return _plain_subset(text)
    except _NotPlain:
        pass
    from companion.mission.pyyaml_reader import read_yaml

    return read_yaml(text, source)

# --- JSON --------------------------------------------------------------------------------------
class _JsonNumberError(ValueError):
    pass


def _json_int(text: str) -> int:
    if len(text) > MAX_NUMBER_CHARS:
        raise _JsonNumberError(f"a number of {len(text)} characters (at most "
                               f"{MAX_NUMBER_CHARS})")
    return int(text)


def _json_float(text: str) -> float:
    if len(text) > MAX_NUMBER_CHARS:
        raise _JsonNumberError(f"a number of {len(text)} characters (at most "
                               f"{MAX_NUMBER_CHARS})")
    value = float(text)
    if not math.isfinite(value):
        raise _JsonNumberError(f"the number {cut(text)} is out of range")
    return value


def _check_json_depth(doc: Any, src: str) -> None:
    stack: list[tuple[Any, int]] = [(doc, 0)]
    while stack:
        value, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=src)
        if isinstance(value, dict):
            stack.extend((v, depth + 1) for v in value.values())
        elif isinstance(value, list):
            stack.extend((v, depth + 1) for v in value)


def load_json_text(text: str, source: str) -> Any:
    """The JSON document in ``text``, numbers within :data:`MAX_NUMBER_CHARS` characters and
    finite (``1e999`` refused; the constants ``NaN``/``Infinity`` are kept for the readers to
    judge), nested at most :data:`MAX_DEPTH` deep."""
    try:
        doc = json.loads(text, parse_int=_json_int, parse_float=_json_float)
    except json.JSONDecodeError as e:
        raise InputError(f"not JSON: {cut(e.msg)}", source=source,
                         field=f"line {e.lineno}") from None
    except _JsonNumberError as e:
        raise InputError(str(e), source=source) from None
    except RecursionError:
        raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=source) from None
    _check_json_depth(doc, source)
    return doc
