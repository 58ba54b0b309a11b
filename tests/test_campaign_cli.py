"""`companion campaign --local`: the summary is computed from the encounters it prints."""

import json
import subprocess
import sys


def _run(*args):
    return subprocess.run([sys.executable, "-m", "companion.cli", "campaign", *args],
                          capture_output=True, text=True, timeout=300)


def test_local_campaign_summary_agrees_with_its_rows():
    run = _run("--encounters", "12", "--local", "--json")
    assert run.returncode == 0, run.stderr
    doc = json.loads(run.stdout)
    rows, s = doc["encounters"], doc["summary"]
    assert [r["seed"] for r in rows] == list(range(12))
    assert s["encounters"] == 12
    assert s["losses_baseline"] == sum(r["baseline"] < 1.0 for r in rows)
    assert s["losses_replanner"] == sum(r["replanned"] < 1.0 for r in rows)
    clear = [r for r in rows if r["baseline"] >= 1.0]
    fa = [r for r in clear if r["replans"] or r["fallbacks"]]
    assert s["false_alarm_rate"] == (len(fa) / len(clear) if clear else 0.0)
    assert s["losses_replanner"] <= s["losses_baseline"]


def test_bad_encounter_count_is_exit_2_naming_the_option():
    run = _run("--encounters", "0", "--local")
    assert run.returncode == 2
    assert "--encounters" in run.stderr and "Traceback" not in run.stderr
