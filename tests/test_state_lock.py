"""One companion at a time in a state directory (:mod:`companion.service.state_lock`): a second
``sync`` or ``serve`` on a state directory in use stops at once, before it connects to anything,
with exit 4 and one line naming the holder; the lock goes with its holder, however it ends;
``sync --dry-run``, which writes nothing, runs beside a holder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from companion.errors import InputError
from companion.service import state_lock
from companion.service.config import ServeConfig
from companion.service.daemon import Service
from companion.service.state_lock import LOCK_NAME, StateDirBusy, hold_state_dir
from tests.ports import free_udp_port

REPO = Path(__file__).resolve().parents[1]


def test_a_second_holder_is_refused_naming_the_first(tmp_path: Path) -> None:
    state = tmp_path / "state"
    with hold_state_dir(state, "companion serve"), pytest.raises(StateDirBusy) as e, \
            hold_state_dir(state, "companion sync"):
        pass
    assert e.value.exit_code == 4
    assert "companion serve (pid " in str(e.value) and "--state-dir" in str(e.value)
    # released with its holder: the next one gets it
    with hold_state_dir(tmp_path / "state", "companion sync") as path:
        assert path.read_text().startswith("companion sync (pid ")


def test_another_state_directory_is_not_held(tmp_path: Path) -> None:
    with hold_state_dir(tmp_path / "a", "companion serve"), \
            hold_state_dir(tmp_path / "b", "companion sync"):
        pass


def _companion(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "companion.cli", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("command", ["sync", "serve"])
def test_sync_and_serve_stop_before_connecting_when_the_state_directory_is_in_use(
        tmp_path: Path, command: str) -> None:
    """Nothing listens on the port: a sync that went on would end in a heartbeat timeout (exit 4
    with another message), a serve would wait for ever (the run's timeout fails the test);
    refused, each exits 4, its one line naming the holder."""
    state = tmp_path / "state"
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    with hold_state_dir(state, "companion serve"):
        res = _companion(command, "--connect", url, "--state-dir", str(state))
    assert res.returncode == 4, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert "in use by companion serve (pid " in lines[0] and str(state) in lines[0]
    assert "nothing was written to the vehicle" in lines[0]


def _holder(state: Path) -> subprocess.Popen:
    """Another process holding ``state`` as ``companion serve`` does (for 60 s at most), once
    it has said so."""
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time; from pathlib import Path;"
         "from companion.service.state_lock import hold_state_dir;"
         "cm = hold_state_dir(Path(sys.argv[1]), 'companion serve'); cm.__enter__();"
         "print('held', flush=True); time.sleep(60)", str(state)],
        cwd=REPO, stdout=subprocess.PIPE, text=True)
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    return holder


def test_a_holder_killed_releases_the_state_directory(tmp_path: Path) -> None:
    """A process that dies without unwinding (SIGKILL) leaves the lock file, not the lock."""
    state = tmp_path / "state"
    holder = _holder(state)
    try:
        with pytest.raises(StateDirBusy), hold_state_dir(state, "companion sync"):
            pass
        holder.kill()
        holder.wait(10)
        with hold_state_dir(state, "companion sync"):
            pass
    finally:
        holder.kill()
        holder.wait(10)


def test_a_state_directory_that_cannot_be_made_is_exit_2_naming_it(tmp_path: Path) -> None:
    """A state directory under a plain file: one line, exit 2, naming the directory."""
    (tmp_path / "afile").write_text("")
    state = tmp_path / "afile" / "state"
    with pytest.raises(InputError) as e, hold_state_dir(state, "companion sync"):
        pass
    assert e.value.exit_code == 2 and str(state) in str(e.value)
    res = _companion("sync", "--connect", f"udpout:127.0.0.1:{free_udp_port()}",
                     "--state-dir", str(state))
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and str(state) in res.stderr.strip().splitlines()[-1]


def test_another_users_lock_file_is_held_read_only(tmp_path: Path, monkeypatch) -> None:
    """A lock file this process may not write (an operator's `sudo companion sync` made it
    before the service's first start) is opened read-only: the lock still excludes."""
    state = tmp_path / "state"
    with hold_state_dir(state, "companion sync"):
        pass
    real_open = os.open

    def no_write(path, flags, *args):
        if str(path).endswith(LOCK_NAME) and flags & (os.O_RDWR | os.O_WRONLY):
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(state_lock.os, "open", no_write)
    with hold_state_dir(state, "companion serve"), pytest.raises(StateDirBusy), \
            hold_state_dir(state, "companion sync"):
        pass


def test_serve_keeps_its_state_directory_on_reload(tmp_path: Path) -> None:
    """SIGHUP with another state_dir is refused (the running configuration is kept): the lock
    is on the directory serve started with."""
    config = ServeConfig(connect="udpin:127.0.0.1:1", state_dir=tmp_path / "a")
    service = Service(config)
    with pytest.raises(InputError, match="state_dir"):
        service.reload(replace(config, state_dir=tmp_path / "b"))
    assert service.config.state_dir == tmp_path / "a"
    service.reload(replace(config, sensor_range_m=30.0))
    assert service.config.sensor_range_m == 30.0


def _files(directory: Path) -> dict[str, tuple[bytes, int]]:
    """Every file under ``directory``: its bytes and modification time."""
    return {str(p.relative_to(directory)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(directory.rglob("*")) if p.is_file()}


def test_a_dry_run_beside_a_holder_plans_and_writes_nothing_and_a_sync_is_refused(
        tmp_path: Path, capsys, monkeypatch) -> None:
    """``serve`` holds the state directory (another process) in the middle of an upload (its
    pending records): ``sync --dry-run`` reads the vehicle, plans and forecasts, says an
    upload is pending and leaves it (a recovery would write to the vehicle and remove the
    records under serve's feet); not a byte of the state directory and nothing on the vehicle
    changes. A real sync is still refused, exit 4, naming the holder. A record that another
    companion writes while a dry run reads them is said."""
    from companion.cli import main
    from companion.commands import sync as sync_command
    from companion.mission.demo_mission import demo_mission
    from companion.service.mission_sync import Records

    from .test_mission_cli import MISSIONS, plane, served
    from .test_sync import ANSWERED

    v = plane(boot_busy_s=0.0)
    state = tmp_path / "state"
    with served(v, params=ANSWERED) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}"]
        assert main(["push", str(MISSIONS / "survey.plan"), *url,
                     "--state-dir", str(tmp_path / "push")]) == 0
        on_vehicle = v.stored()
        records = Records.of(state, 1)
        records.write(records.pending_before, on_vehicle)  # serve's upload, under way
        records.write(records.pending, demo_mission())
        holder = _holder(state)
        try:
            files = _files(state)
            capsys.readouterr()
            assert main(["sync", *url, "--state-dir", str(state), "--dry-run", "--json"]) == 0
            doc = json.loads(capsys.readouterr().out)
            assert doc["uploaded_items"] == 0 and doc["verified"] is False
            assert doc["smoothed_items"] > doc["original_items"] == len(on_vehicle)
            assert doc["predicted_cross_track_m"]["rms"] > 0.0
            assert [w for w in doc["warnings"] if "an upload is pending in " + str(
                records.pending.parent) in w and "left it" in w], doc["warnings"]
            assert _files(state) == files and v.stored() == on_vehicle

            plan = sync_command.sync_mission

            async def written_meanwhile(*args, **kw):  # type: ignore[no-untyped-def]
                records.write(records.uploaded, on_vehicle)  # another companion's upload
                return await plan(*args, **kw)

            monkeypatch.setattr(sync_command, "sync_mission", written_meanwhile)
            assert main(["sync", *url, "--state-dir", str(state), "--dry-run"]) == 0
            out = capsys.readouterr().out
            assert "expected: corners within" in out and "nothing uploaded" in out
            assert f"warning: the records in {records.pending.parent} changed while the dry " \
                   "run read them" in out
            monkeypatch.undo()
            records.uploaded.unlink()
            assert _files(state) == files

            assert main(["sync", *url, "--state-dir", str(state)]) == 4
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and "in use by companion serve (pid " in err[0], err
            assert str(state) in err[0] and "nothing was written to the vehicle" in err[0]
            assert _files(state) == files and v.stored() == on_vehicle
        finally:
            holder.kill()
            holder.wait(10)
