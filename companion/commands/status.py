"""``companion status [--json]``: what the daemon is doing, from its state directory only
(``status.json``, written atomically by ``companion serve``); never touches the link."""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import asdict
from pathlib import Path

from companion.errors import InputError
from companion.link.safe_write import default_state_dir
from companion.service.launch_heading import heading_line
from companion.service.state import read_status


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion status`; sets ``func`` (args → exit status)."""
    p.description = ("Link health, vehicle, last mission and its checksum, last action and "
                     "errors, from the daemon's state directory.")
    p.add_argument("--state-dir", type=Path, metavar="DIR",
                   help=f"the daemon's state directory (default {default_state_dir()}; "
                        f"under systemd /var/lib/companion)")
    p.add_argument("--json", action="store_true", help="print the status record as JSON")
    p.set_defaults(func=run)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process (the service user's): it exists
        return True
    return True


def run(args: argparse.Namespace) -> int:
    state = args.state_dir or default_state_dir()
    record = read_status(state)
    if record is None:
        raise InputError("no status record: companion serve has not run with this state "
                         "directory", source=str(state / "status.json"))
    running = record.link_state != "stopped" and _alive(record.pid)
    if args.json:
        json.dump({**asdict(record), "running": running}, sys.stdout)
        sys.stdout.write("\n")
        return 0
    v = record.vehicle
    print(f"daemon:   pid {record.pid} {'running' if running else 'not running'}, "
          f"started {record.started_utc}, updated {record.updated_utc}")
    print(f"link:     {record.link} {record.link_state}, {record.reconnects} reconnects")
    if v:
        where = f" at {v['lat_deg']:.7f} {v['lon_deg']:.7f} {v['alt_amsl_m']:.1f} m" \
            if "lat_deg" in v else ""
        print(f"vehicle:  system {v.get('system')}, {'armed' if v.get('armed') else 'disarmed'}"
              f", mode {v.get('custom_mode')}{where}, item {v.get('current_seq')} of "
              f"{v.get('mission_total')}, {v.get('traffic', 0)} ADS-B targets")
    if record.mission_items is not None:
        print(f"mission:  {record.mission_items} items, checksum {record.mission_checksum}")
    d = record.last_decision
    if d is not None:
        print(f"last:     {d.utc} {d.action} ({d.reason}) {d.detail}")
    h = record.launch_heading
    if h.get("planned"):
        now = f", now {h['now_deg']:.0f}°" if "now_deg" in h else ""
        print(f"heading:  upload planned for {heading_line(h['planned'])}{now}; "
              f"{h.get('watch', '')}")
    counts = ", ".join(f"{k} {n}" for k, n in sorted(record.decisions.items()))
    print(f"counts:   {counts or 'none'}")
    for e in record.errors:
        print(f"error:    {e}")
    return 0
