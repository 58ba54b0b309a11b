"""Fuzz campaign of ``companion plan`` (issue 9): N mutated inputs (tests/fuzz_mutations.py —
problem files, obstacle fields, .plan, .waypoints, .json items, hostile options), each run
in-process in a worker with a 20 s hang guard. Prints the counts per exit code, the tracebacks
(by last frame), the hangs, the exit-2 messages without the file or option, and the slowest
inputs.

First the reproducers of tests/data/fuzz-repro/ (their exit codes and the slowest time).

Run: python benchmarks/fuzz_campaign.py [N=20000] [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import multiprocessing
import random
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.fuzz_mutations import Case, draw_case, run_case  # noqa: E402

TIMEOUT_S = 20.0
SLOW_S = 5.0


def _run(seed: int) -> tuple[int, Case, int | None, list[str], float]:
    case = draw_case(random.Random(seed))
    with tempfile.TemporaryDirectory() as d:
        outcome = run_case(case, Path(d), TIMEOUT_S)
        return seed, case, outcome.exit_code, outcome.violations(d, case.args), outcome.seconds


def _reproducers() -> None:
    """The minimal inputs of tests/data/fuzz-repro/ (exit 2 or 3 in < 5 s each, issue 9)."""
    repro = Path(__file__).resolve().parent.parent / "tests" / "data" / "fuzz-repro"
    worst = (0.0, "")
    codes: Counter[str] = Counter()
    for path in sorted(repro.glob("F*")):
        text = path.read_bytes().decode("utf-8", errors="surrogateescape")
        with tempfile.TemporaryDirectory() as d:
            outcome = run_case(Case(((path.name, text),), ("{dir}/" + path.name,)), Path(d),
                               TIMEOUT_S)
        codes[str(outcome.exit_code)] += 1
        worst = max(worst, (outcome.seconds, path.name))
    print(f"reproducers: exit codes {dict(sorted(codes.items()))}, slowest {worst[0]:.2f} s "
          f"({worst[1]})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("n", type=int, nargs="?", default=20_000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0, help="first case seed (cases are seed … "
                                                       "seed + n − 1)")
    args = p.parse_args()
    _reproducers()
    codes: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    examples: dict[str, tuple[int, Case]] = {}
    slow: list[tuple[float, int]] = []
    start = time.perf_counter()
    with multiprocessing.Pool(args.workers, maxtasksperchild=500) as pool:
        for k, (seed, case, code, violations, seconds) in enumerate(pool.imap_unordered(
                _run, range(args.seed, args.seed + args.n), chunksize=20), start=1):
            codes["traceback/hang" if code is None else str(code)] += 1
            if seconds > SLOW_S:
                slow.append((seconds, seed))
            for v in violations:
                key = v.split(":")[0] if v.startswith(("hang", "exit ")) else v[:160]
                kinds[key] += 1
                examples.setdefault(key, (seed, case))
            if k % 1000 == 0:
                print(f"{k} inputs, {time.perf_counter() - start:.0f} s", file=sys.stderr)
    wall = time.perf_counter() - start
    print(f"{args.n} mutated inputs in {wall:.0f} s ({args.workers} workers)")
    print("exit codes: " + ", ".join(f"{c}: {n}" for c, n in sorted(codes.items())))
    tracebacks = sum(n for k, n in kinds.items() if k.startswith("traceback"))
    hangs = kinds["hang"]
    unnamed = sum(n for k, n in kinds.items() if k.startswith("exit 2 without"))
    other = sum(kinds.values()) - tracebacks - hangs - unnamed
    print(f"tracebacks: {tracebacks}, hangs past {TIMEOUT_S:g} s: {hangs}, exit-2 messages "
          f"without the file or option: {unnamed}, other exit codes: {other}")
    print(f"inputs slower than {SLOW_S:g} s: {len(slow)}"
          + (f" (slowest {max(slow)[0]:.1f} s, seed {max(slow)[1]})" if slow else ""))
    for seconds, seed in sorted(slow, reverse=True)[:20]:
        print(f"  slow: seed {seed}, {seconds:.1f} s")
    for key, n in kinds.most_common():
        seed, case = examples[key]
        print(f"  {n:6d} × {key}\n         seed {seed}: plan {' '.join(case.args)}")


if __name__ == "__main__":
    main()
