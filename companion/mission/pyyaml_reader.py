"""PyYAML's readers of a YAML document, within the limits of :mod:`companion.mission.read_limits`:
straight from libyaml's events where the document allows, else through the node graph. Imported
only for a document outside the plain subset that :mod:`~companion.mission.safe_load` reads
itself (PyYAML's import is some 100 M instructions: ``benchmarks/cli_bench.py``)."""

from __future__ import annotations

import yaml

from companion.errors import InputError
from companion.mission.read_limits import (
    MAX_DEPTH,
    MAX_NODES,
    MAX_NUMBER_CHARS,
    PLAIN_FLOAT,
    PLAIN_INT,
    cut,
)

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing (plan's start-up)
if TYPE_CHECKING:
    from typing import Any

#: libyaml's parser where PyYAML was built with it (much faster), else the pure-Python one.
_BASE_LOADER: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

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


class _Loader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """The base loader, resolving plain decimals without PyYAML's general resolver (called
    for every scalar; a quarter of composing a 3,000-waypoint problem). The tags are the ones
    it would give: a plain ``-1.5`` is a float and ``12`` an int under YAML 1.1's rules."""

    def resolve(self, kind: type, value: str, implicit: tuple[bool, bool]) -> str:
        if kind is yaml.ScalarNode and implicit[0]:
            if PLAIN_FLOAT.match(value):
                return _FLOAT_TAG
            if PLAIN_INT.match(value):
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
            if tag == _FLOAT_TAG and PLAIN_FLOAT.match(text):
                return float(text)
            if tag == _INT_TAG and PLAIN_INT.match(text):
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
    float_match, int_match = PLAIN_FLOAT.match, PLAIN_INT.match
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


def read_yaml(text: str, source: str) -> Any:
    """The one YAML document in ``text`` (safe types only), within the limits of
    :mod:`companion.mission.read_limits`."""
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
