"""The simulated vehicle stores what a real ArduPlane stores. ``companion push`` (a separate
process) uploads home plus every item a real ArduPlane accepted in
``tests/data/ardupilot-storage.json`` (odd altitudes and params included: every command kind
of the data), with the accepted fence and rally items; the push must end verified, and MAVSDK
(an independent client) must download from the simulated vehicle exactly the items the real
autopilot handed back: compared with the data file, not with our model of it. A mission with an
item the real one refused must be refused before anything is written."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

from companion.mission.formats import write_items_json
from companion.mission.model import FIELDS, Mission, MissionItem, MissionSet, MissionType

from .harness import (
    Observer,
    mavsdk_gcs,
    run_companion,
    start_vehicle,
)

DATA = json.loads((Path(__file__).resolve().parents[1] / "tests" / "data" /
                   "ardupilot-storage.json").read_text())


def _item(fields: dict, seq: int, **over: int) -> MissionItem:
    kw = {f: fields.get(f, 0) for f in FIELDS if f != "seq"}
    kw.update(autocontinue=fields.get("autocontinue", 1), **over)
    for f in ("param1", "param2", "param3", "param4", "z"):
        kw[f] = math.nan if kw[f] is None else float(kw[f])
    return MissionItem(seq, **kw)


def _rows(mission_type: MissionType, ack: int) -> list[dict]:
    return [r for r in DATA["rows"]
            if r["sent"]["mission_type"] == mission_type and (r["ack"] == 0) == (ack == 0)]


def _bits(it: MissionItem) -> tuple:
    """Every field, floats as their float32 bits (NaN alike)."""
    return tuple(struct.pack("<f", v) if isinstance(v, float) and not math.isnan(v) else
                 ("nan" if isinstance(v, float) else v) for v in (getattr(it, f) for f in FIELDS))


def _download(port: int) -> dict[MissionType, Mission]:
    """The three lists, downloaded by MAVSDK."""
    sdk, raw = mavsdk_gcs(port)
    try:
        got = {MissionType.MISSION: raw.download_mission(),
               MissionType.FENCE: raw.download_geofence(),
               MissionType.RALLY: raw.download_rallypoints()}
    finally:
        sdk.destroy()
    return {t: Mission(tuple(MissionItem(**{f: getattr(it, f) for f in FIELDS}) for it in items),
                       t) for t, items in got.items()}


def test_push_of_every_item_kind_reads_back_as_the_real_autopilot_stores_it(run) -> None:
    v = run.add(start_vehicle(run.directory))
    obs = Observer(v.ports[2])
    try:
        assert obs.wait_heartbeat(), "no heartbeat from the vehicle"
    finally:
        obs.close()
    home = _download(v.ports[0])[MissionType.MISSION][0]
    accepted = {t: _rows(t, 0) for t in MissionType}
    assert len(accepted[MissionType.MISSION]) >= 100
    mission = Mission((home, *(_item(r["sent"], seq) for seq, r in
                               enumerate(accepted[MissionType.MISSION], start=1))))
    lists = MissionSet(mission, *(Mission(tuple(_item(r["sent"], seq) for seq, r in
                                                enumerate(accepted[t])), t)
                                  for t in (MissionType.FENCE, MissionType.RALLY)))
    path = write_items_json(lists, run.directory / "every-kind.json")
    url = ["--connect", f"udpout:127.0.0.1:{v.ports[1]}",
           "--state-dir", str(run.directory / "state")]
    res = run_companion(run.directory, "push", ["push", str(path), *url])
    assert res.returncode == 0, res.stderr
    assert "pushed and verified" in res.stdout
    back = _download(v.ports[0])
    for t in MissionType:
        first = 1 if t == MissionType.MISSION else 0
        got = back[t]
        assert len(got) == len(accepted[t]) + first, t
        for seq, row in enumerate(accepted[t], start=first):
            want = _item(row["stored"], seq, current=row["stored"]["current"])
            assert _bits(got[seq]) == _bits(want), (row["name"], got[seq], row["stored"])

    # the real autopilot refused these: companion refuses them before writing anything
    for row in _rows(MissionType.MISSION, 1):
        bad = Mission((home, _item(row["sent"], 1)))
        bad_path = write_items_json(MissionSet(bad), run.directory / "refused.json")
        res = run_companion(run.directory, "push-refused", ["push", str(bad_path), *url])
        assert res.returncode == 2, (row["name"], res.stderr)
        assert "mission item 1" in res.stderr and "nothing was written" in res.stderr
    after = _download(v.ports[0])
    assert [_bits(it) for it in after[MissionType.MISSION]] == [
        _bits(it) for it in back[MissionType.MISSION]]
