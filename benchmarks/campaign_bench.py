"""Encounter campaign (issue 13): 1,000 random encounters on Ray, baseline vs replanner.

Run: python benchmarks/campaign_bench.py [N]   (needs the campaign extra: pip install -e
'.[campaign]'; prints the campaign's summary and its wall time)
"""

from __future__ import annotations

import subprocess
import sys


def main() -> None:
    n = sys.argv[1] if len(sys.argv) > 1 else "1000"
    subprocess.run([sys.executable, "-m", "companion.cli", "campaign", "--encounters", n],
                   check=True)


if __name__ == "__main__":
    main()
