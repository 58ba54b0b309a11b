"""push and sync through a loopback UDP proxy that drops 30 % of datagrams each way,
duplicates 5 % and reorders 20 %: the vehicle always ends with a verified mission (the new one,
or the old one back) and the command says which; never a partial mission."""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from companion.cli import main
from companion.mission.dialect import Dialect, mismatches
from companion.mission.formats import read_items_json, read_plan
from companion.mission.model import MissionType

from .test_mission_cli import MISSIONS, free_port, plane, served
from .test_sync import PARAMS
from .udp_proxy import LossyUdpProxy


@contextmanager
def proxied(server_port: int, seed: int) -> Iterator[int]:
    port = free_port()
    ready, stop = threading.Event(), threading.Event()

    async def serve() -> None:
        async with LossyUdpProxy(port, server_port, drop=0.3, duplicate=0.05, reorder=0.2,
                                 seed=seed):
            ready.set()
            while not stop.is_set():
                await asyncio.sleep(0.02)

    t = threading.Thread(target=asyncio.run, args=(serve(),), daemon=True)
    t.start()
    assert ready.wait(5.0)
    try:
        yield port
    finally:
        stop.set()
        t.join(5.0)


@pytest.mark.parametrize("seed", [1])
def test_lossy_sync_ends_verified(tmp_path: Path, capsys, seed: int) -> None:
    v = plane(boot_busy_s=0.0)
    state = tmp_path / "state"
    with served(v, params=PARAMS) as vport:
        direct = ["--connect", f"udpout:127.0.0.1:{vport}", "--state-dir", str(state)]
        assert main(["push", str(MISSIONS / "survey.plan"), *direct]) == 0
        original = v.stored(MissionType.MISSION)
        capsys.readouterr()
        with proxied(vport, seed) as pport:
            lossy = ["--connect", f"udpout:127.0.0.1:{pport}", "--state-dir", str(state),
                     "--attempts", "8"]
            code = main(["sync", *lossy, "--json", "--sensor-range", "40"])
        out, err = capsys.readouterr()
    stored = v.stored(MissionType.MISSION)
    if code == 0:  # the smoothed mission, verified, and the record matches the vehicle
        doc = json.loads(out)
        assert doc["verified"] is True and doc["uploaded_items"] == len(stored)
        record = read_items_json(state / "synced" / "sys1-uploaded.json").mission
        assert mismatches(record, stored, Dialect.EXACT) == []
    else:  # a clean error that says the old mission is back (or was never touched)
        assert code == 4, err
        assert "previous mission" in err and "NOT known" not in err
        assert mismatches(original, stored, Dialect.EXACT) == []
    assert read_plan(MISSIONS / "survey.plan").fence == v.stored(MissionType.FENCE)
