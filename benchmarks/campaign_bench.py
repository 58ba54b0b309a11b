"""Encounter campaign (issue 13): 1,000 random encounters on Ray, baseline vs replanner.

Run: python benchmarks/campaign_bench.py [N] [FIRST_SEED]   (needs the campaign extra: pip
install -e '.[campaign]'; prints the campaign's summary, its wall time, the CPU time of the
encounters and the load average; seeds 3000–3999 are the ones tuned on, see
docs/replanner.md)
"""

from __future__ import annotations

import subprocess
import sys


def main() -> None:
    n = sys.argv[1] if len(sys.argv) > 1 else "1000"
    seed = sys.argv[2] if len(sys.argv) > 2 else "0"
    subprocess.run([sys.executable, "-m", "companion.cli", "campaign", "--encounters", n,
                    "--seed", seed], check=True)


if __name__ == "__main__":
    main()
