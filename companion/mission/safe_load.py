"""Reading untrusted files in bounded time and memory: text, YAML and JSON.

Every failure is an :class:`~companion.errors.InputError` naming the file: a file larger than
:data:`MAX_FILE_BYTES`, text that is not UTF-8, YAML or JSON nested deeper than
:data:`MAX_DEPTH`, a YAML document whose aliases expand past :data:`MAX_NODES` nodes (an
"alias bomb"), and numbers written with more than :data:`MAX_NUMBER_CHARS` characters (no
5,000-digit integers). :func:`shown` is how a value from such a file appears in a message: at
most :data:`MAX_SHOWN_CHARS` characters, however large the value.
"""

from __future__ import annotations

import json
import math
import re
import reprlib

import yaml

from companion.errors import InputError

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing (plan's start-up)
if TYPE_CHECKING:
    from pathlib import Path
    from typing import Any

__all__ = ["cut", "MAX_DEPTH", "MAX_FILE_BYTES", "MAX_NODES", "MAX_NUMBER_CHARS", "MAX_SHOWN_CHARS",
           "load_json_text", "load_yaml_text", "read_text", "shown"]

MAX_FILE_BYTES = 16 * 1024 * 1024  #: larger than any mission (655 items) or problem file
MAX_DEPTH = 64  #: nesting of lists and mappings (a .plan needs 6)
MAX_NODES = 200_000  #: YAML nodes after expanding aliases (20,000 buildings)
MAX_NUMBER_CHARS = 64  #: characters of one number (a float64 needs 24)
MAX_SHOWN_CHARS = 80  #: characters of a value shown in a message

_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxtuple = _REPR.maxlist = _REPR.maxdict = _REPR.maxset = 4
_REPR.maxstring = _REPR.maxlong = _REPR.maxother = MAX_SHOWN_CHARS

#: libyaml's parser where PyYAML was built with it (much faster), else the pure-Python one.
_BASE_LOADER: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def shown(value: Any) -> str:
    """``repr(value)`` cut to :data:`MAX_SHOWN_CHARS` characters (bounded work for any size)."""
    return cut(_REPR.repr(value))


def cut(text: str) -> str:
    """``text`` cut to :data:`MAX_SHOWN_CHARS` characters."""
    return text if len(text) <= MAX_SHOWN_CHARS else text[:MAX_SHOWN_CHARS - 1] + "…"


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
_NUMBER_TAGS = {"tag:yaml.org,2002:int", "tag:yaml.org,2002:float"}


def _check_yaml_nodes(root: yaml.Node, src: str) -> None:
    """Walk the composed graph as construction would expand it, within the limits."""
    stack: list[tuple[yaml.Node, int]] = [(root, 0)]
    count = 0
    while stack:
        node, depth = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise InputError(f"more than {MAX_NODES} values once aliases are expanded "
                             "(an alias bomb?)", source=src,
                             field=f"line {node.start_mark.line + 1}")
        if depth > MAX_DEPTH:
            raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=src,
                             field=f"line {node.start_mark.line + 1}")
        if isinstance(node, yaml.ScalarNode):
            if node.tag in _NUMBER_TAGS and len(node.value) > MAX_NUMBER_CHARS:
                raise InputError(f"a number of {len(node.value)} characters (at most "
                                 f"{MAX_NUMBER_CHARS})", source=src,
                                 field=f"line {node.start_mark.line + 1}")
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((child, depth + 1) for child in node.value)
        else:
            for key, value in node.value:
                if not isinstance(key, yaml.ScalarNode):
                    raise InputError("a mapping key must be a plain value, not a list or "
                                     "mapping", source=src,
                                     field=f"line {key.start_mark.line + 1}")
                stack.append((key, depth + 1))
                stack.append((value, depth + 1))


_FLOAT_TAG, _INT_TAG, _STR_TAG = ("tag:yaml.org,2002:float", "tag:yaml.org,2002:int",
                                  "tag:yaml.org,2002:str")
_SEQ_TAG, _MAP_TAG = "tag:yaml.org,2002:seq", "tag:yaml.org,2002:map"
#: keys that make SafeConstructor rewrite a mapping (``<<`` merges, ``=`` values)
_SPECIAL_KEY_TAGS = {"tag:yaml.org,2002:merge", "tag:yaml.org,2002:value"}
#: plain decimals whose value is Python's own reading of the text (YAML 1.1 reads ``012`` as
#: octal, ``1_000`` without the ``_``, ``1:30`` in base 60: those take PyYAML's way)
_PLAIN_FLOAT = re.compile(r"-?[0-9]+\.[0-9]+(?:[eE][-+][0-9]+)?\Z")
_PLAIN_INT = re.compile(r"-?(?:0|[1-9][0-9]*)\Z")


class _Loader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """The base loader, resolving plain decimals without PyYAML's general resolver (called
    for every scalar; a quarter of composing a 3,000-waypoint problem). The tags are the ones
    it would give: a plain ``-1.5`` is a float and ``12`` an int under YAML 1.1's rules."""

    def resolve(self, kind: type, value: str, implicit: tuple[bool, bool]) -> str:
        if kind is yaml.ScalarNode and implicit[0]:
            if _PLAIN_FLOAT.match(value):
                return _FLOAT_TAG
            if _PLAIN_INT.match(value):
                return _INT_TAG
        return super().resolve(kind, value, implicit)


def _construct(loader: Any, root: yaml.Node) -> Any:
    """The Python value of the composed graph, as ``loader.construct_document`` makes it, but
    lists, dicts, strings and plain numbers built directly (PyYAML's constructor spends some
    10 µs a node: half the reading of a 3,000-waypoint problem, benchmarks/cli_bench.py); any
    other tag or key is PyYAML's. Shared (aliased) lists and mappings stay one object."""
    memo: dict[int, Any] = {}

    def build(node: yaml.Node) -> Any:
        if type(node) is yaml.ScalarNode:
            tag, text = node.tag, node.value
            if tag == _STR_TAG:
                return text
            if tag == _FLOAT_TAG and _PLAIN_FLOAT.match(text):
                return float(text)
            if tag == _INT_TAG and _PLAIN_INT.match(text):
                return int(text)
            return loader.construct_object(node, deep=True)
        key = id(node)
        if key in memo:
            return memo[key]
        if type(node) is yaml.SequenceNode and node.tag == _SEQ_TAG:
            value: Any = [build(child) for child in node.value]
        elif type(node) is yaml.MappingNode and node.tag == _MAP_TAG and \
                not any(k.tag in _SPECIAL_KEY_TAGS for k, _ in node.value):
            value = {build(k): build(v) for k, v in node.value}
        else:
            value = loader.construct_object(node, deep=True)
        memo[key] = value
        return value

    return build(root)


#: what :func:`_plain_document` returns for a document it leaves to the general reader
_GENERAL = object()
_NO_KEY = object()  #: an open mapping's next scalar is a key


def _plain_document(loader: Any) -> Any:
    """The value of the one document ``loader`` parses, built straight from the parser's events
    (no node graph, no second walk to check it, no third to construct it: two thirds of
    reading a 3,000-waypoint problem, benchmarks/cli_bench.py), or :data:`_GENERAL` for a
    document that needs the general reader: an anchor or alias, an explicit tag, a merge or
    value key, a list or mapping as a key, a number longer than :data:`MAX_NUMBER_CHARS`,
    nesting deeper than :data:`MAX_DEPTH`, more than :data:`MAX_NODES` values or a second
    document. The general reader then reads the text again and refuses what it must, with its
    messages; a document it accepts has the same value from either."""
    get = loader.get_event
    get()  # the stream's start
    if type(get()) is yaml.StreamEndEvent:  # (else the document's start)
        return None
    float_match, int_match = _PLAIN_FLOAT.match, _PLAIN_INT.match
    open_: list[Any] = []  # the lists and dicts being filled, innermost last
    keys: list[Any] = []  # per open dict: the key its next value goes under, or _NO_KEY
    root: Any = None
    count = 0  # the values read: scalars and the lists and dicts opened
    while True:
        event = get()
        kind = type(event)
        if kind is yaml.ScalarEvent:
            count += 1
            if event.anchor is not None or event.tag is not None or count > MAX_NODES or \
                    len(open_) > MAX_DEPTH:
                return _GENERAL
            text = event.value
            if not event.implicit[0]:  # quoted or block: a string (the resolver's default)
                value: Any = text
            elif float_match(text):
                if len(text) > MAX_NUMBER_CHARS:
                    return _GENERAL
                value = float(text)
            elif int_match(text):
                if len(text) > MAX_NUMBER_CHARS:
                    return _GENERAL
                value = int(text)
            else:
                tag = loader.resolve(yaml.ScalarNode, text, event.implicit)
                if tag == _STR_TAG:
                    value = text
                elif tag in _SPECIAL_KEY_TAGS or (tag in _NUMBER_TAGS
                                                  and len(text) > MAX_NUMBER_CHARS):
                    return _GENERAL
                else:  # null, bools, YAML 1.1's other numbers, timestamps: PyYAML's reading
                    value = loader.construct_object(yaml.ScalarNode(
                        tag, text, event.start_mark, event.end_mark, event.style))
        elif kind is yaml.SequenceStartEvent or kind is yaml.MappingStartEvent:
            count += 1
            if event.anchor is not None or event.tag is not None or count > MAX_NODES or \
                    len(open_) > MAX_DEPTH or (keys and keys[-1] is _NO_KEY
                                               and type(open_[-1]) is dict):
                return _GENERAL  # (the last: a list or mapping as a mapping's key)
            if kind is yaml.SequenceStartEvent:
                open_.append([])
            else:
                open_.append({})
                keys.append(_NO_KEY)
            continue
        elif kind is yaml.SequenceEndEvent:
            value = open_.pop()
        elif kind is yaml.MappingEndEvent:
            value = open_.pop()
            keys.pop()
        elif kind is yaml.DocumentEndEvent:
            break
        else:  # an alias
            return _GENERAL
        if not open_:
            root = value
            continue
        top = open_[-1]
        if type(top) is list:
            top.append(value)
        elif keys[-1] is _NO_KEY:
            keys[-1] = value
        else:
            top[keys[-1]] = value
            keys[-1] = _NO_KEY
    return root if type(get()) is yaml.StreamEndEvent else _GENERAL


def load_yaml_text(text: str, source: str) -> Any:
    """The one YAML document in ``text`` (safe types only), within the limits above."""
    loader = _Loader(text)
    try:
        value = _plain_document(loader)
        if value is not _GENERAL:
            return value
        loader.dispose()
        loader = _Loader(text)
        node = loader.get_single_node()
        if node is None:
            return None
        _check_yaml_nodes(node, source)
        return _construct(loader, node)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else None
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise InputError(f"malformed YAML: {cut(str(problem))}", source=source,
                         field=where) from None
    except InputError:
        raise
    except RecursionError:
        raise InputError(f"nested deeper than {MAX_DEPTH} levels", source=source) from None
    except ValueError as e:  # a number the constructor cannot read (e.g. "0b" or "1_:2")
        raise InputError(f"malformed YAML value: {cut(str(e))}", source=source) from None
    finally:
        loader.dispose()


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
