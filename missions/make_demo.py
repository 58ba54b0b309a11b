"""Write ``missions/demo.plan`` (:func:`companion.mission.demo_mission.demo_mission`). Run from the
repository root: ``python missions/make_demo.py``."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from companion.mission.demo_mission import demo_mission  # noqa: E402
from companion.mission.formats import write_plan  # noqa: E402
from companion.mission.model import MissionSet  # noqa: E402

if __name__ == "__main__":
    print(f"wrote {write_plan(MissionSet(demo_mission()), ROOT / 'missions' / 'demo.plan')}")
