"""Bounded readers (companion/mission/safe_load.py): each limit refuses with an InputError
naming the file, in bounded time, and the limits leave ordinary files alone."""

from __future__ import annotations

import math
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
