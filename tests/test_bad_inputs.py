"""The fuzz corpus ``tests/data/bad-inputs/``: every bad input exits with its status and one
line of stderr that names the file (or option) and the field at fault, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from companion.cli import main

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "bad-inputs"
CASES = yaml.safe_load((DATA / "cases.yaml").read_text())


@pytest.mark.parametrize("case", CASES, ids=lambda c: " ".join(c["argv"][:3]))
def test_bad_input_exits_with_one_line(case: dict, capsys) -> None:
    argv = [a.format(data=DATA, missions=ROOT / "missions") for a in case["argv"]]
    assert main(argv) == case["exit"]
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for words in case["says"]:
        assert words in lines[0]
    assert "Traceback" not in err and "ours's" not in err


def test_every_file_of_the_corpus_is_used() -> None:
    used = {Path(a.format(data=DATA, missions="")).name for c in CASES for a in c["argv"]
            if a.startswith("{data}")}
    assert used == {p.name for p in DATA.iterdir() if p.name != "cases.yaml"}


def test_no_directory_is_created_for_a_bad_output(tmp_path: Path, capsys) -> None:
    target = tmp_path / "no" / "such" / "x.plan"
    assert main(["plan", str(ROOT / "missions" / "survey.plan"), "-o", str(target)]) == 2
    assert not (tmp_path / "no").exists()


def test_version_is_the_package_version(capsys) -> None:
    import re

    from companion import __version__

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"companion {__version__}"
    # pyproject.toml's [project] version (tomllib is not in Python 3.10)
    declared = re.search(r'^version = "([^"]+)"', (ROOT / "pyproject.toml").read_text(), re.M)
    assert declared is not None and declared.group(1) == __version__
