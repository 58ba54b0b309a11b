"""Keep a real-tier ``sync``-and-fly flight as test data: ``tests/data/real-sync/NAME/``.

Run: PYTHONPATH=. python tools/digest_real_sync.py ARTIFACTS_DIR NAME

``ARTIFACTS_DIR`` is what ``sitl_tests/real``'s flying scenarios leave in
``sitl_tests/artifacts/<test>/`` (docs/real-sitl.md): the ground station's ``station.tlog``,
``sync.json`` (``companion sync --json``: the plan, the parameters read, the forecast) and
``replay.json`` (``companion replay`` of the tlog against that plan: what the real autopilot
flew). Kept, without the tlog (megabytes of telemetry):

* ``original.json``: the mission the ground station uploaded (the first transfer in the log);
* ``stored.json``: the mission as the real autopilot held it after ``sync`` (the last transfer);
* ``sync.json`` and ``replay.json`` as written.

``tests/test_real_sync_forecast.py`` flies ``stored.json`` again with the models and holds the
forecast to ``replay.json``.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from companion.link.flight_log import read_tlog
from companion.mission.formats import write_items_json
from companion.mission.model import MissionSet

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "real-sync"


def main() -> None:
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    src, name = Path(sys.argv[1]), sys.argv[2]
    flight = read_tlog(src / "station.tlog")
    out = OUT / name
    out.mkdir(parents=True, exist_ok=True)
    write_items_json(MissionSet(flight.missions[0].mission), out / "original.json")
    write_items_json(MissionSet(flight.mission), out / "stored.json")
    for f in ("sync.json", "replay.json"):
        shutil.copyfile(src / f, out / f)
    replay = json.loads((src / "replay.json").read_text())
    print(f"{out}: {len(flight.mission)} items stored; flown "
          + ", ".join(f"{w['index']}: {w['flown_closest_m']:.2f}" for w in replay["waypoints"])
          + f"; RMS {replay['cross_track_m']['rms']:.2f} m")


if __name__ == "__main__":
    main()
