"""Mutated inputs of ``companion plan`` for the fuzz test and ``benchmarks/fuzz_campaign.py``.

A :class:`Case` is a mission or problem file (and maybe an obstacle-field file) made from one of
the project's own files by a few random mutations, with ``plan`` options around it. Both users
draw them from a :class:`random.Random` (hypothesis gives one with ``st.randoms()``), so the
test shrinks failures and the campaign runs many thousands in a few processes.

:func:`run_case` runs one in-process and classifies it (:class:`Outcome`): its exit code, and
what breaks the rules — a traceback, a hang, an exit code outside {0, 2, 3}, or an exit-2 message
that names neither the file nor the option.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import random
import signal
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from companion.cli import main
from companion.mission.formats import items_document, read_mission_file

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
PROBLEMS = ("paper-table3.yaml", "paper-table4.yaml", "paper-table4-d40.yaml")
OBSTACLE_FIELD = "urban-table4.yaml"
PLANS = ("survey.plan", "demo.plan")
WAYPOINTS = ("survey.waypoints",)


def _seeds() -> dict[str, tuple[str, str]]:
    """name → (suffix, text) of every seed file; the ``.json`` seed is survey.plan's dump."""
    out = {n: (".yaml", (MISSIONS / n).read_text()) for n in PROBLEMS + (OBSTACLE_FIELD,)}
    out.update({n: (".plan", (MISSIONS / n).read_text()) for n in PLANS})
    out.update({n: (".waypoints", (MISSIONS / n).read_text()) for n in WAYPOINTS})
    loaded = read_mission_file(MISSIONS / "survey.plan")
    out["survey.json"] = (".json", json.dumps(items_document(loaded.missions,
                                                             like=loaded.template), indent=1))
    return out


SEEDS = _seeds()
MISSION_SEEDS = tuple(n for n in SEEDS if n != OBSTACLE_FIELD)

#: Values a mutation puts in place of a value of a parsed document.
HOSTILE_VALUES: tuple[Any, ...] = (
    None, True, False, 0, -1, 1, 2, 91, -181, 255, 256, 65535, 65536, 2**31, 2**63, 10**30,
    10**400, 0.0, -0.0, 1e-320, 0.5, 1e9, 3.3e38, 3.5e38, 1e39, 1e154, 1e200, 1e308,
    -1e308, math.inf, -math.inf, math.nan, "", "x", "1", "nan", "é\u202e\x00", "x" * 300,
    [], [0], [0, 0], [0, 0, 0], [1e308, 1e308, 1e308], [[0, 0], [0, 0], [0, 0]], {},
    {"x": 1}, {"type": "inclusion_polygon", "points": []}, [[[[[[[[[[]]]]]]]]]],
)
#: Text put into a file at a random place (or in place of a ``.waypoints`` column); "\udcff"
#: is written as the byte 0xff (not UTF-8).
HOSTILE_SNIPPETS = (
    "1e999999", "-1e999999", "9" * 5000, "nan", "NaN", "inf", "-Infinity", "Infinity",
    "0x1p99999", "1_000", "0b", "0o9", "1:2:3", "-0", "1e-400", "99999999999999999999",
    "&a [*a]", "*nope", "!!python/object:os.system", "[" * 200, "{" * 200, "]", "}", ":",
    "\t", "\n", "\r\n", "\x00", "\udcff", "\ufeff", "é", "- ", "? [1]\n: 2\n", "'", '"', ",",
    "#", "%YAML 1.1\n---\n", "---\n", "...\n", "<<: *a", "&a x", "~", "null",
)
#: Option → values a case may give it.
OPTIONS: dict[str, tuple[str, ...]] = {
    "--sensor-range": ("0", "40", "80", "-1", "nan", "inf", "1e308", "1e-308", "abc"),
    "--transition": ("auto", "simple", "gamma1", "gamma2", "loop", "bogus"),
    "--airspeed": ("22", "0", "-5", "1e308", "nan", "inf", "1e-9", "300", "301"),
    "--bank": ("35", "0", "89", "88.9", "-1", "nan", "1e-9", "90"),
    "--chord": ("2", "0", "1e-9", "1e308", "nan", "inf", "-1"),
    "--capacity": ("655", "2", "1", "0", "-1", "22", "99999999999999999999", "x", "1.5"),
    "--acceptance-radius": ("0", "255", "256", "-1", "x"),
    "--safety-margin": ("0", "10", "-1", "nan", "inf", "1e308"),
    "--nu": ("10", "1", "0", "-1", "100000", "x"),
    "--epsilon": ("1", "0", "-1", "nan", "inf", "1e-300", "1e308"),
}
OUTPUT_SUFFIXES = (".plan", ".waypoints", ".json", ".txt", "")


@dataclass(frozen=True, slots=True)
class Case:
    """One run of ``companion plan``: the files to write and the arguments after ``plan``."""

    files: tuple[tuple[str, str], ...]  #: (file name, text) written into the case directory
    args: tuple[str, ...]  #: with ``{dir}`` for the case directory


# --- mutations -------------------------------------------------------------------------------
def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) to a value inside ``doc``."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.extend(_paths(v, prefix + (k,)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.extend(_paths(v, prefix + (i,)))
    return out


def _mutate_doc(doc: Any, rnd: random.Random) -> Any:
    """``doc`` with one value replaced, removed, repeated or given an unknown key."""
    path = rnd.choice(_paths(doc))
    if not path:
        return rnd.choice(HOSTILE_VALUES)
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    key = path[-1]
    action = rnd.randrange(5)
    if action == 0 and isinstance(parent, dict):
        del parent[key]
    elif action == 0:
        parent.pop(key)
    elif action == 1 and isinstance(parent, list):
        parent[key:key] = [parent[key]] * rnd.choice((1, 2, 50))
    elif action == 2 and isinstance(parent, dict):
        parent[rnd.choice(("bogus", 1, None, "x" * 200, "type"))] = rnd.choice(HOSTILE_VALUES)
    elif action == 3 and isinstance(parent[key], (int, float)) \
            and not isinstance(parent[key], bool):
        parent[key] = parent[key] * rnd.choice((-1, 10, 10**6, 10**30, 0)) + rnd.choice((0, 1))
    else:
        parent[key] = rnd.choice(HOSTILE_VALUES)
    return doc


def _mutate_text(text: str, rnd: random.Random) -> str:
    """``text`` with a snippet inserted, a stretch cut or repeated, or one character changed."""
    if not text:
        return rnd.choice(HOSTILE_SNIPPETS)
    i = rnd.randrange(len(text))
    j = min(len(text), i + rnd.choice((1, 5, 50, 500)))
    action = rnd.randrange(4)
    if action == 0:
        return text[:i] + rnd.choice(HOSTILE_SNIPPETS) + text[i:]
    if action == 1:
        return text[:i] + text[j:]
    if action == 2:
        return text[:j] + text[i:j] * rnd.choice((2, 20)) + text[j:]
    return text[:i] + chr(rnd.choice((0, 9, 10, 32, 34, 44, 45, 46, 48, 57, 58, 91, 93, 101,
                                      123, 125, 0xE9, 0x2028))) + text[i + 1:]


def _mutate_waypoints(text: str, rnd: random.Random) -> str:
    lines = text.splitlines()
    n = rnd.randrange(len(lines))
    cols = lines[n].split("\t")
    action = rnd.randrange(4)
    if action == 0:
        cols[rnd.randrange(len(cols))] = rnd.choice(HOSTILE_SNIPPETS + ("0", "1", "3", "16",
                                                                        "178", "177", "5001"))
        lines[n] = "\t".join(cols)
    elif action == 1:
        del lines[n]
    elif action == 2:
        lines[n:n] = [lines[n]] * rnd.choice((1, 2, 300))
    else:
        lines[n] = "\t".join(cols[:rnd.randrange(len(cols) + 1)])
    return "\n".join(lines) + rnd.choice(("\n", "", "\r\n"))


def _dump(doc: Any, suffix: str) -> str:
    if suffix == ".yaml":
        return yaml.safe_dump(doc, default_flow_style=None)
    return json.dumps(doc, indent=1)


def mutate(name: str, rnd: random.Random, count: int) -> str:
    """The seed file ``name`` after ``count`` mutations."""
    return mutated(*SEEDS[name], rnd, count)


def mutated(suffix: str, text: str, rnd: random.Random, count: int) -> str:
    """``text`` (a file with this suffix) after ``count`` mutations, of the parsed document
    or of the text."""
    for _ in range(count):
        if suffix == ".waypoints" and rnd.random() < 0.7:
            text = _mutate_waypoints(text, rnd)
        elif suffix != ".waypoints" and rnd.random() < 0.7:
            try:
                doc = yaml.safe_load(text) if suffix == ".yaml" else json.loads(text)
            except (yaml.YAMLError, ValueError, RecursionError):
                text = _mutate_text(text, rnd)
                continue
            text = _dump(_mutate_doc(doc, rnd), suffix)
        else:
            text = _mutate_text(text, rnd)
    return text


def draw_case(rnd: random.Random, *, max_mutations: int = 3) -> Case:
    """A random case: a mutated mission or problem file, maybe a mutated obstacle field, and
    a few options (hostile or not)."""
    name = rnd.choice(MISSION_SEEDS)
    suffix = SEEDS[name][0]
    files = [(f"input{suffix}", mutate(name, rnd, rnd.randrange(max_mutations + 1)))]
    args = ["{dir}/" + files[0][0]]
    if rnd.random() < 0.25:
        files.append(("field.yaml", mutate(OBSTACLE_FIELD, rnd,
                                           rnd.randrange(max_mutations + 1))))
        args += ["--obstacles", "{dir}/field.yaml"]
    for option in rnd.sample(sorted(OPTIONS), rnd.choice((0, 0, 1, 1, 2, 3))):
        args += [option, rnd.choice(OPTIONS[option])]
    if rnd.random() < 0.3:
        args += ["-o", rnd.choice(("{dir}/out", "{dir}/missing/out")) +
                 rnd.choice(OUTPUT_SUFFIXES)]
    if rnd.random() < 0.3:
        args.append("--json")
    return Case(tuple(files), tuple(args))


# --- running ---------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Outcome:
    exit_code: int | None  #: None: a traceback or a hang
    stderr: str
    seconds: float
    traceback: str | None = None  #: the last frame and the exception, if one escaped
    hang: bool = False

    def violations(self, case_dir: str, args: tuple[str, ...]) -> list[str]:
        """What breaks the rules: a traceback, a hang, an exit code outside {0, 2, 3}, an
        exit-2 message that names neither a file nor an option of the command line."""
        if self.hang:
            return ["hang"]
        if self.traceback is not None or "Traceback" in self.stderr:
            return [f"traceback: {self.traceback or self.stderr[-300:]}"]
        if self.exit_code not in (0, 2, 3):
            return [f"exit {self.exit_code}: " + self.stderr[-300:].replace(case_dir, "{dir}")]
        if self.exit_code == 2:
            named = [a.replace("{dir}", case_dir) for a in args
                     if a.startswith("-") or "{dir}" in a]
            if not any(n in self.stderr for n in named):
                return ["exit 2 without the file or option: "
                        + self.stderr[-300:].replace(case_dir, "{dir}")]
        return []


class _Hang(Exception):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Hang


def run_case(case: Case, case_dir: Path, timeout_s: float = 20.0) -> Outcome:
    """Write the case's files into ``case_dir`` and run ``companion plan`` in this process
    (a SIGALRM after ``timeout_s`` counts as a hang; main thread only)."""
    for name, text in case.files:
        (case_dir / name).write_text(text, encoding="utf-8", errors="surrogateescape")
    argv = ["plan", *(a.replace("{dir}", str(case_dir)) for a in case.args)]
    err = io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    start = time.perf_counter()
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            try:
                code: int | None = main(argv)
            except SystemExit as e:  # argparse
                code = e.code if isinstance(e.code, int) else 2
        return Outcome(code, err.getvalue(), time.perf_counter() - start)
    except _Hang:
        return Outcome(None, err.getvalue(), time.perf_counter() - start, hang=True)
    except Exception as e:  # noqa: BLE001 - the fuzzer's finding: what escaped main
        frame = traceback.extract_tb(e.__traceback__)[-1]
        return Outcome(None, err.getvalue(), time.perf_counter() - start,
                       traceback=f"{type(e).__name__} at {Path(frame.filename).name}:"
                                 f"{frame.lineno} ({frame.name}): {str(e)[:200]}")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
