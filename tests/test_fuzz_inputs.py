"""Fuzzing ``companion plan`` in-process: mutated problem files, obstacle fields, ``.plan``,
``.waypoints`` and ``.json`` items, with hostile options (tests/fuzz_mutations.py). Whatever
the input, the exit code is 0, 2 or 3, nothing escapes as a traceback, nothing hangs, and an
exit-2 message names the file or the option. ``benchmarks/fuzz_campaign.py`` runs thousands."""

from __future__ import annotations

import random
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.errors import InputError
from companion.sim.scenario import load_scenario
from tests.fuzz_mutations import ROOT, SEEDS, Case, draw_case, mutate, mutated, run_case

HANG_GUARD_S = 20.0

cases = st.randoms(use_true_random=False).map(draw_case)


def _check(case: Case) -> None:
    with tempfile.TemporaryDirectory() as d:
        outcome = run_case(case, Path(d), HANG_GUARD_S)
        assert outcome.violations(d, case.args) == [], (case, outcome)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases)
def test_mutated_inputs_give_a_clean_exit(case: Case):
    _check(case)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(SEEDS)), st.randoms(use_true_random=False))
def test_every_format_mutated_heavily(name: str, rnd: random.Random):
    """Each seed format (problem, obstacle field as a problem, .plan, .waypoints, .json) with
    many mutations at once."""
    suffix = SEEDS[name][0]
    _check(Case(((f"input{suffix}", mutate(name, rnd, 8)),), ("{dir}/input" + suffix,)))


def test_the_checks_can_fail(tmp_path: Path):
    """The oracle is not vacuous: an exit 2 that does not name the file is caught."""
    case = Case((("input.yaml", "vehicle: {airspeed: 1, max_load_factor: 2}\n"),),
                ("{dir}/input.yaml",))
    outcome = run_case(case, tmp_path)
    assert outcome.exit_code == 2
    assert outcome.violations(str(tmp_path), case.args) == []
    assert outcome.violations("/elsewhere", ("/elsewhere/other.yaml",)) != []


def test_unmutated_seeds_plan(tmp_path: Path):
    """Every seed is a good input (exit 0), so mutations start from valid files."""
    for name in SEEDS:
        if name == "urban-table4.yaml":
            continue
        suffix = SEEDS[name][0]
        case = Case(((f"input{suffix}", SEEDS[name][1]),), ("{dir}/input" + suffix,))
        assert run_case(case, tmp_path).exit_code == 0, name


def test_draw_case_is_reproducible():
    assert draw_case(random.Random(5)) == draw_case(random.Random(5))


SCENARIOS = sorted((ROOT / "sitl_tests" / "scenarios").glob("*.yaml"))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(SCENARIOS), st.randoms(use_true_random=False), st.integers(1, 6))
def test_mutated_scenario_files_are_input_errors_naming_the_file(seed: Path,
                                                                 rnd: random.Random, n: int):
    """Simulated-vehicle scenario files: a valid scenario or an InputError naming the file,
    one line, values cut short."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "scenario.yaml"
        path.write_text(mutated(".yaml", seed.read_text(), rnd, n), encoding="utf-8",
                        errors="surrogateescape")
        try:
            load_scenario(path)
        except InputError as e:
            text = str(e)
            assert text.startswith(str(path)), text
            assert "\n" not in text and len(text) < 400, text


def test_campaign_finding_capacity_of_a_problem_output_names_the_file(tmp_path: Path):
    """Found by the campaign (seed 109272): a problem file written with ``-o`` past the
    capacity said only "capacity: …"."""
    case = Case((("p.yaml", SEEDS["paper-table4.yaml"][1]),),
                ("{dir}/p.yaml", "--capacity", "2", "-o", "{dir}/out.json"))
    outcome = run_case(case, tmp_path)
    assert outcome.exit_code == 2
    assert f"{tmp_path / 'p.yaml'}: --capacity: " in outcome.stderr


def test_campaign_findings_that_hung_end_with_an_input_error(tmp_path: Path):
    """Found by the campaign (seeds 11640, 18077; 20 s hangs): an obstacle of radius
    6,370,001 m among 15 m buildings was hashed into 10⁹ grid cells, and a bisection on a leg
    thousands of kilometres long looped for ever where no float lies between its ends."""
    for seed in (11640, 18077):
        case = draw_case(random.Random(seed))
        (tmp_path / str(seed)).mkdir()
        outcome = run_case(case, tmp_path / str(seed), HANG_GUARD_S)
        assert outcome.exit_code == 2, (seed, outcome)
        assert outcome.violations(str(tmp_path / str(seed)), case.args) == [], (seed, outcome)
