"""`companion sim` and the clients' URLs: the README's pairing (the sim on
``udpin:127.0.0.1:PORT``, the client on ``udpout:127.0.0.1:PORT``) works, and a second sim on a
port already served is refused with a clear error."""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path

import pytest

from companion.cli import main
from companion.errors import LinkError
from companion.mission.formats import read_file
from companion.sim.vehicle import SimVehicle, VehicleServer
from tests.ports import free_udp_port


def test_second_sim_on_the_same_port_is_refused() -> None:
    port = free_udp_port()

    async def both() -> None:
        async with VehicleServer(SimVehicle(), [f"udpin:127.0.0.1:{port}"]):
            with pytest.raises(LinkError, match=f"cannot serve udpin:127.0.0.1:{port}.*--connect"):
                async with VehicleServer(SimVehicle(), [f"udpin:127.0.0.1:{port}"]):
                    pass

    asyncio.run(both())


def test_the_readme_pairing_pulls_from_the_sim(tmp_path: Path, capsys) -> None:
    port = free_udp_port()
    ready, stop = threading.Event(), threading.Event()

    async def serve() -> None:
        done = asyncio.Event()
        async with VehicleServer(SimVehicle(), [f"udpin:127.0.0.1:{port}"],
                                 speedup=5.0) as server:
            task = asyncio.create_task(server.run(done))
            ready.set()
            while not stop.is_set():
                await asyncio.sleep(0.02)
            done.set()
            await task

    t = threading.Thread(target=asyncio.run, args=(serve(),), daemon=True)
    t.start()
    assert ready.wait(5.0)
    try:
        out = tmp_path / "m.plan"
        assert main(["pull", "--connect", f"udpout:127.0.0.1:{port}", "-o", str(out)]) == 0
        assert len(read_file(out).mission) >= 1  # home at least
    finally:
        stop.set()
        t.join(5.0)


def test_a_client_that_listens_says_why_nothing_came(capsys) -> None:
    port = free_udp_port()
    code = main(["pull", "--connect", f"udpin:127.0.0.1:{port}", "-o", "/tmp/never.plan",
                 "--heartbeat-timeout", "0.3"])
    assert code == 4
    assert "udpout:" in capsys.readouterr().err
