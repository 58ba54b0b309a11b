"""Bounded readers (companion/mission/safe_load.py): each limit refuses with an InputError
naming the file, in bounded time, and the limits leave ordinary files alone."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.errors import InputError
from companion.mission.safe_load import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NUMBER_CHARS,
    MAX_SHOWN_CHARS,
    load_json_text,
    load_yaml_text,
    read_text,
    shown,
)

BOMB = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
    f"{chr(98 + k)}: &{chr(98 + k)} [{', '.join([f'*{chr(97 + k)}'] * 10)}]\n" for k in range(8))


@pytest.mark.parametrize("text, words", [
    (BOMB, "alias"),
    ("[" * 100 + "]" * 100, f"deeper than {MAX_DEPTH}"),
    ("x: " + "[" * 100000, "nesting"),
    ("x: " + "1" * (MAX_NUMBER_CHARS + 1), "characters"),
    ("x: 1.0e+" + "9" * 80, "characters"),
    ("&a [*a]", "deeper"),
    ("{[1]: 2}", "plain value"),
    ("a\n---\nb\n", "malformed YAML"),
])
def test_yaml_limits(text: str, words: str):
    with pytest.raises(InputError) as e:
        load_yaml_text(text, "f.yaml")
    assert str(e.value).startswith("f.yaml") and words in str(e.value)
    assert len(str(e.value)) < 200


def test_yaml_within_limits_is_read_as_safe_load_reads_it():
    text = "a: &x [1, 2.5, .inf]\nb: *x\nc: {d: null, e: 'é'}\n" + "f: " + "[" * 40 + "]" * 40
    doc = load_yaml_text(text, "f.yaml")
    assert doc["a"] == doc["b"] and doc["a"][:2] == [1, 2.5] and math.isinf(doc["a"][2])
    assert doc["c"] == {"d": None, "e": "é"}
    assert load_yaml_text("", "f.yaml") is None


@pytest.mark.parametrize("text, words", [
    ("[" * 5000 + "]" * 5000, "deeper"),
    ("[" * 100 + "]" * 100, "deeper"),
    ('{"a": ' + "9" * 5000 + "}", "5000 characters"),
    ('{"a": 1e999}', "out of range"),
    ('{"a": -1e400}', "out of range"),
    ('{"a": }', "not JSON"),
])
def test_json_limits(text: str, words: str):
    with pytest.raises(InputError) as e:
        load_json_text(text, "f.json")
    assert str(e.value).startswith("f.json") and words in str(e.value)


def test_json_within_limits():
    doc = load_json_text('{"a": [1, 2.5, NaN, -0.0, 1e308, ' + "1" * MAX_NUMBER_CHARS + "]}",
                         "f.json")
    assert doc["a"][0] == 1 and math.isnan(doc["a"][2]) and doc["a"][4] == 1e308
    assert doc["a"][5] == int("1" * MAX_NUMBER_CHARS)


def test_read_text_refuses_non_utf8_and_huge_files(tmp_path: Path):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"a: 1\nb: caf\xe9\n")
    with pytest.raises(InputError, match=r"bad.yaml: line 2: not UTF-8 text \(byte 0xe9\)"):
        read_text(bad)
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(InputError, match="big.yaml: larger than"):
        read_text(big)
    with pytest.raises(InputError, match="missing.yaml: cannot read"):
        read_text(tmp_path / "missing.yaml")
    ok = tmp_path / "ok.yaml"
    ok.write_text("é\n", encoding="utf-8")
    assert read_text(ok) == "é\n"


@pytest.mark.parametrize("value", [10**4000, "x" * 10**6, [[[[[1]]]]] * 10**5,
                                   {str(k): k for k in range(10**4)}])
def test_shown_is_short(value: object):
    text = shown(value)
    assert 0 < len(text) <= MAX_SHOWN_CHARS


def test_shown_keeps_short_values_whole():
    assert shown(1e+154) == "1e+154" and shown("abc") == "'abc'" and shown([1, 2]) == "[1, 2]"


#: the scalars whose YAML 1.1 value is not Python's reading of the text, beside plain ones
TRICKY_SCALARS = ["012", "0x1f", "0b101", "1_000", "1:30", "1.5e+3", "1.5e3", "-.inf", ".NaN",
                  "+1.5", "1.", "yes", "off", "~", "null", "2001-12-14", "'3.5'", "!!str 4",
                  "!!float 1", "=", "-0.0", "007.5", "1e5", "-12", "0", "3.25", "abc"]


def _flow(t: object) -> str:
    if isinstance(t, list):
        return "[" + ", ".join(_flow(x) for x in t) + "]"
    if isinstance(t, dict):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in t.items()) + "}"
    return str(t)


@pytest.mark.parametrize("template", ["x: &x {}\ny: *x\n", "x: {}\ny: [1, {{z: 2}}]\n"],
                         ids=["aliased (node graph)", "plain (from the parser's events)"])
@settings(max_examples=60, deadline=None)
@given(st.recursive(st.sampled_from(TRICKY_SCALARS),
                    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
                        st.sampled_from(["a", "b", "c", "<<", "1", "1.5"]), inner, max_size=3),
                    max_leaves=12))
def test_yaml_values_are_pure_pythons_pyyaml_values(template: str, tree: object):
    """Both fast readers (values built from the node graph where the document has aliases,
    straight from the parser's events where it has none) read every document as PyYAML's
    pure-Python SafeLoader (a reader that is not ours) does: plain numbers, YAML 1.1's
    octal/base-60/underscored numbers, tags, merge keys and aliases alike."""
    text = template.format(_flow(tree))
    try:
        expected = yaml.load(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:  # e.g. a merge of a scalar: ours is an InputError then
        with pytest.raises(InputError):
            load_yaml_text(text, "f.yaml")
        return
    got = load_yaml_text(text, "f.yaml")
    assert repr(got) == repr(expected)  # repr: nan == nan, 1 ≠ 1.0 ≠ True


#: scalars as a file may write them, in the plain subset that safe_load reads without PyYAML,
#: and around it: what YAML 1.1 reads otherwise, or refuses
IN_SUBSET = ["12.5", "-0.25", "1.0e+5", "2.5E-3", "-7", "0", "3.25", "-0.0", "abc", "x_1", "y",
             "N", "a.b", "paper-table-4", "1." + "5" * 27]
AROUND_SUBSET = TRICKY_SCALARS + [
    "paper table 4", "[]", "{}", "On", "NULL", "Off", "a  b", "1.5 m", "a#b", "-", "- x", "x:",
    "a: b", ".5", '"q"', "&a 1", "*a", "!!int 3", "é", "1" * (MAX_NUMBER_CHARS + 1),
    "1." + "5" * 40, "0." + "1" * (MAX_NUMBER_CHARS - 1), "[1, 2", "{a: 1", "[1, [2]]", "[1,]",
    "{a:1}", "{a: }", "{yes: 1}", "|", ">"]
KEYS_IN, KEYS_AROUND = ["a", "b_c", "max-load", "w", "y"], ["yes", "on", "null", "1", "a.b",
                                                              "<<", "x y", "'q'", "k" * 130]


_IN = {"scalar": st.sampled_from(IN_SUBSET), "key": st.sampled_from(KEYS_IN),
       "tail": st.sampled_from(["", "  ", " # note γ"]), "item": st.sampled_from(["- ", "-  "]),
       "item tail": st.sampled_from(["", " ", " # c"]), "indent": st.sampled_from([2, 4]),
       "shift": st.just(0), "kind": st.sampled_from(["value", "list", "map"]),
       "extra": st.sampled_from(["", "# comment", "   ", "  # indented"])}
_AROUND = {"scalar": st.sampled_from(IN_SUBSET + AROUND_SUBSET),
           "key": st.sampled_from(KEYS_IN + KEYS_AROUND),
           "tail": st.sampled_from(["", " # note γ", "# not a comment", "\t", "\r", " #\x07"]),
           "item": st.sampled_from(["- ", "-  ", "-\t", "-"]),
           "item tail": st.sampled_from(["", " # c", "#c"]), "indent": st.sampled_from([0, 1, 2]),
           "shift": st.sampled_from([0, 0, 1]),
           "kind": st.sampled_from(["value", "list", "map", "empty"]),
           "extra": st.sampled_from(["", "# comment", "---", "..."])}


def _flow_value(draw: st.DrawFn, s: dict) -> str:
    kind = draw(st.sampled_from(["scalar", "list", "map", "triple", "triple"]))
    if kind == "scalar":
        return draw(s["scalar"])
    if kind == "triple":
        return "[" + ", ".join(draw(st.lists(
            st.floats(-1e4, 1e4).map(lambda x: f"{x:.3f}") | s["scalar"], min_size=3,
            max_size=3))) + "]"
    if kind == "list":
        items = draw(st.lists(s["scalar"], max_size=4))
        return "[" + draw(st.sampled_from([", ", ",", " , "])).join(items) + "]"
    items = draw(st.lists(st.tuples(s["key"], s["scalar"]), max_size=3))
    return "{" + ", ".join(f"{k}: {v}" for k, v in items) + "}"


@st.composite
def _block_mapping(draw: st.DrawFn, s: dict, depth: int = 0, at: int = 0) -> str:
    lines = []
    for _ in range(draw(st.integers(1, 4))):
        key, tail, kind = draw(s["key"]), draw(s["tail"]), draw(s["kind"])
        pad = " " * at
        if kind == "value" or (kind == "map" and depth >= 2):
            lines.append(f"{pad}{key}: {_flow_value(draw, s)}{tail}")
        elif kind == "empty":
            lines.append(f"{pad}{key}:{tail}")
        elif kind == "list":
            lines.append(f"{pad}{key}:{tail}")
            item_at = at + draw(st.sampled_from([0, 2]))
            for _ in range(draw(st.integers(1, 8))):
                lines.append(" " * (item_at + draw(s["shift"])) + draw(s["item"])
                             + _flow_value(draw, s) + draw(s["item tail"]))
        else:
            lines.append(f"{pad}{key}:{tail}")
            lines.append(draw(_block_mapping(s, depth + 1, at + draw(s["indent"]))))
        if draw(st.integers(0, 4)) == 0:
            lines.append(draw(s["extra"]))
    return "\n".join(lines)


#: block documents in the plain subset (half of them) and around it: keys to values on their
#: line, to block lists (more indented or as indented as the key, runs of waypoints among
#: them) and to nested mappings; comments, blank lines, trailing spaces; around the subset also
#: YAML 1.1's other scalars, tabs, CRs, bad indents, keys without values, document markers
subset_documents = st.booleans().flatmap(lambda inside: _block_mapping(_IN if inside else _AROUND))


#: documents of the plain subset, read without importing PyYAML (each shape of line it has)
PLAIN_DOCUMENTS = [
    "a: y", "y: 1", "a: 1.5e+3", "a: -0", "a: -0.0", "a: 007.5", "a-b: 1", "_: 1",
    "a:\n- 1\nb: 2", "a:\n  - 1\nb: 2", "a:\n  b:\n  - 1\n  c: 2\nd: 3",
    "a: 1 # ok γ", "# c\na: 1", "a: [1, 2] #c", "a: paper table 4", "a: x #y", "a:  [1, 2]",
    "a: []", "a: {}", "a: [ ]", "a: 1\na: 2", "a: {b: x, c: -1.5}",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0, 5.0, 6.0]\n  - [7, 8.0, 9.0]\n",
    "w:\n- [1.0, 2.0, 3.0]\n- [4.0, -5.0e+3, 6.0]\nx: 1\n",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0, 5.0, 6.0]\n  - [7.0, 8.0, 9.0]",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0,5.0 ,  6.0] \n  -   [ 7.0 , 8.0, 9.0 ]\n  - [1.0, 2.0]\n",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0, 5.0, 6.0]\n  - [7.0, 8.0, 9.0] # c\n  - [1.0, 2.0, 3.0]\n",
    "w:\n  - [1.0, 2.0, 3.0]\n\n  - [4.0, 5.0, 6.0]\n"]
#: documents around it: YAML 1.1's other scalars, what the subset leaves out, malformed ones
AROUND_DOCUMENTS = [
    "a: yes", "a: on", "a: Null", "yes: 1", "On: 1", "a: 012", "a: 0x1f", "a: 1_000", "a: 1:30",
    "a: 1.5e3", "a: .5", "a: +1", "a:\n  b: 1\n c: 2", "a:\n - 1\n- 2", "a:\n  - 1\n - 2",
    "a:\n  b:\n - 1", "a:\n  - 1\n    - 2", "a: 1 #\x07", "a: 1# no", "a: 1 #\u2028x", "a: x  y",
    "a: 1\n  b", "a: b\n  c", "a:", "a:\nb: 1", "a: 1\r\nb: 2", "---\na: 1", "a: 1\n...\n",
    "a: 1\n---\nb: 2", "a: [1, [2]]", "a: {b: {c: 1}}", "a: {b:1}", "a: [a, b, ]",
    "k" * 1100 + ": 1", "a: {yes: 1}", "a: {b: yes}", "a: [yes, no]",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0, 5.0, 6.0]\n   - [7.0, 8.0, 9.0]\n",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0, 5.0e3, 6.0]\n",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0, 5.0, 6.0]\n  x: 1\n",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0, 5.0, 1." + "1" * MAX_NUMBER_CHARS + "]\n",
    "w:\n  - [1.0, 2.0, 3.0]\n  - [4.0, 5.0, " + "2" * 30 + "." + "1" * 35 + "]\n", "a: -",
    "a: - 1", "- 1", "  a: 1", "a: x:y", "a: 'q'", 'a: "q"', "a: &x 1\nb: *x", "a: !!str 1",
    "a: |\n  x", "a: >\n  x", "a: é", "é: 1", "a b: 1", "a.b: 1", ""]


@pytest.mark.parametrize("text", PLAIN_DOCUMENTS + AROUND_DOCUMENTS)
def test_documents_in_and_around_the_plain_subset_are_read_as_pyyaml_reads_them(text: str):
    """Each document has the value PyYAML's pure-Python SafeLoader gives it, or is an
    InputError where PyYAML refuses it (or a number is longer than MAX_NUMBER_CHARS)."""
    expected = _read_by(text, yaml.SafeLoader)
    if expected is None or re.search(f"[0-9.]{{{MAX_NUMBER_CHARS + 1}}}", text):
        with pytest.raises(InputError):
            load_yaml_text(text, "f.yaml")
    else:
        assert repr(load_yaml_text(text, "f.yaml")) == expected


def test_problem_files_are_read_without_importing_pyyaml():
    """The plain subset holds the bundled problem and obstacle files and every shape of
    PLAIN_DOCUMENTS (PyYAML's import is some 100 M instructions of ``companion plan``'s
    start-up); a quoted string is read by PyYAML."""
    code = ("import sys, glob\n"
            "from companion.mission.problem import load_yaml\n"
            "from companion.mission.safe_load import load_yaml_text\n"
            "for f in sorted(glob.glob('missions/*.yaml')): load_yaml(f)\n"
            "for t in sys.argv[1:]: load_yaml_text(t, 'f.yaml')\n"
            "assert 'yaml' not in sys.modules, sorted(sys.modules)\n"
            "load_yaml_text(\"a: 'q'\", 'f.yaml')\n"
            "assert 'yaml' in sys.modules\n")
    root = Path(__file__).resolve().parents[1]
    assert list(root.glob("missions/*.yaml"))
    run = subprocess.run([sys.executable, "-c", code, *PLAIN_DOCUMENTS], cwd=root,
                         capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(root)})
    assert run.returncode == 0, run.stderr[-2000:]


def _read_by(text: str, loader: type) -> str | None:
    try:
        return repr(yaml.load(text, Loader=loader))  # repr: nan == nan, 1 ≠ 1.0 ≠ True
    except yaml.YAMLError:
        return None


@settings(max_examples=400, deadline=None)
@given(subset_documents, st.sampled_from(["", "\n", "\n\n"]))
def test_block_documents_are_read_as_pure_pythons_pyyaml_reads_them(text: str, end: str):
    """Block documents in and around the plain subset (read without PyYAML: problem files as
    ours are written, runs of waypoints too) have the value PyYAML's pure-Python SafeLoader (a
    reader that is not ours) gives them, or are an InputError where it refuses them (where
    libyaml reads one differently, a tab after a value or ``[x:]``, there is no one answer)."""
    text += end
    expected = _read_by(text, yaml.SafeLoader)
    if expected != _read_by(text, getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
        return
    if expected is None:
        with pytest.raises(InputError):
            load_yaml_text(text, "f.yaml")
        return
    try:
        got = load_yaml_text(text, "f.yaml")
    except InputError as e:  # the one limit such a document can pass: a number's length
        assert "characters (at most" in str(e)
        assert re.search(f"[0-9.]{{{MAX_NUMBER_CHARS + 1}}}", text)
        return
    assert repr(got) == expected
