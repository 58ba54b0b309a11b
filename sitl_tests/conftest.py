"""Fixtures for the scenarios: a fresh artefact directory per test (kept), the processes it
started stopped at the end, and their logs printed when the test fails."""

from __future__ import annotations

import shutil
from collections.abc import Iterator

import pytest

from .harness import ARTIFACTS, Proc


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)


class Run:
    """What a scenario started: processes to stop and print on failure."""

    def __init__(self, directory):
        self.directory = directory
        self.procs: list[Proc] = []

    def add(self, proc: Proc) -> Proc:
        self.procs.append(proc)
        return proc


@pytest.fixture
def run(request: pytest.FixtureRequest) -> Iterator[Run]:
    directory = ARTIFACTS / request.node.name
    shutil.rmtree(directory, ignore_errors=True)
    directory.mkdir(parents=True)
    r = Run(directory)
    yield r
    for p in reversed(r.procs):
        p.stop()
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        print(f"\nartefacts (tlog, process logs) kept in {directory}")
        for p in r.procs:
            print(p.logs())
    else:
        print(f"\nartefacts kept in {directory}")
