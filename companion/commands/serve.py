"""``companion serve``: the onboard daemon (``companion.service.daemon``), run by systemd
(``systemd/companion.service``) or by hand:

    companion serve --config /etc/companion/companion.yaml
    companion serve --connect udpin:0.0.0.0:14550 --sensor-range 40 --state-dir DIR

SIGTERM or SIGINT stop it: exit 0 within 2 s, or, when a write was in progress and could not
finish within 0.6 s, once it is rolled back and verified (exit 0: the vehicle holds a verified
mission; 4: the rollback failed; a second signal stops the rollback: 130 / 143, the mission
not known). SIGHUP re-reads the configuration (a bad one is logged and the running one kept).
Logs go to stderr; under systemd (``$JOURNAL_STREAM`` set) without timestamps of their own,
journald adds them.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import os
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

from companion.commands.options import add_densify_arguments
from companion.errors import CompanionError
from companion.service.config import ServeConfig, load_config
from companion.service.daemon import Service
from companion.service.notify import Notifier

log = logging.getLogger("companion.serve")


def configure(p: argparse.ArgumentParser) -> None:
    """The options of `companion serve`; sets ``func`` (args → exit status)."""
    p.description = ("Watch the flight controller's mission, smooth every new one a ground "
                     "station uploads and upload it back verified; restart-safe, for systemd "
                     "(Type=notify, watchdog).")
    p.add_argument("--config", type=Path, metavar="FILE.yaml",
                   help="configuration (systemd/companion.yaml is the commented example)")
    p.add_argument("--connect", metavar="URL", help="link to the flight controller "
                   "(overrides the file): /dev/ttyAMA0,921600, udpin:0.0.0.0:14550, tcp:H:P")
    p.add_argument("--sensor-range", type=float, metavar="M", help="dγ target in metres")
    add_densify_arguments(p)
    p.set_defaults(chord=None, capacity=None)  # not given: the file's, else its default
    p.add_argument("--state-dir", metavar="DIR", help="records, backups and status.json")
    p.add_argument("--source-system", type=int, metavar="ID", help="our MAVLink system id")
    p.add_argument("--signing-key-file", metavar="FILE",
                   help="sign MAVLink 2 with the key derived from the passphrase in FILE")
    p.add_argument("--attempts", type=int, metavar="N", help="runs of a failing transfer")
    p.add_argument("--check-interval", type=float, metavar="S",
                   help="download and compare the mission this often while disarmed")
    p.add_argument("--heading-replan", metavar="DEG", type=_deg_or_off,
                   help="re-plan our upload when the vehicle, disarmed on the ground, has "
                        "turned more than DEG from the launch heading it was planned for "
                        "(off: never; default 10)")
    p.add_argument("--heading-hold", type=float, metavar="S",
                   help="... once its heading has held this long (default 5 s)")
    p.add_argument("--log-level", choices=("debug", "info", "warning", "error"))
    p.add_argument("--replanner", action=argparse.BooleanOptionalAction, default=None,
                   help="the traffic replanner while armed in AUTO (docs/replanner.md)")
    p.set_defaults(func=run)


def overrides(args: argparse.Namespace) -> dict:
    return {"connect": args.connect, "sensor_range_m": args.sensor_range,
            "chord_m": args.chord, "capacity": args.capacity, "state_dir": args.state_dir,
            "system_id": args.source_system, "signing_key_file": args.signing_key_file,
            "attempts": args.attempts,
            "check_interval_s": args.check_interval, "log_level": args.log_level,
            "replanner": args.replanner, "heading_replan_deg": args.heading_replan,
            "heading_hold_s": args.heading_hold}


def _deg_or_off(text: str) -> float | str:
    """``--heading-replan``'s value: degrees, or ``off`` (validated as the file's key)."""
    if text == "off":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"degrees or off, got {text!r}") from None


def configure_logging(level: str) -> None:
    under_systemd = bool(os.environ.get("JOURNAL_STREAM"))
    fmt = "%(levelname)s %(name)s: %(message)s" if under_systemd else \
        "%(asctime)s %(levelname)s %(name)s: %(message)s"
    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(fmt))
    root.addHandler(handler)
    root.setLevel(level.upper())


@contextlib.contextmanager
def signal_handlers(handlers: dict[signal.Signals, Callable[[], None]]) -> Iterator[None]:
    """``handlers`` on the running loop for the block, removed after it."""
    loop = asyncio.get_running_loop()
    for sig, handler in handlers.items():
        loop.add_signal_handler(sig, handler)
    try:
        yield
    finally:
        for sig in reversed(list(handlers)):
            loop.remove_signal_handler(sig)


async def serve(config: ServeConfig, args: argparse.Namespace) -> int:
    stop = asyncio.Event()
    with Notifier() as notifier:
        service = Service(config, notifier=notifier)

        def reload() -> None:
            notifier.notify("RELOADING=1")
            try:
                new = load_config(args.config, overrides(args))
                service.reload(new)
                logging.getLogger().setLevel(new.log_level.upper())
            except CompanionError as e:
                log.error("reload refused, keeping the running configuration: %s", e)
            notifier.notify("READY=1")

        with signal_handlers({signal.SIGTERM: lambda: service.request_stop(signal.SIGTERM, stop),
                              signal.SIGINT: lambda: service.request_stop(signal.SIGINT, stop),
                              signal.SIGHUP: reload}):
            await service.run(stop)
    code = service.exit_status()
    log.info("stopped (exit %d)%s", code, "" if service.interrupted is None else
             f": {service.interrupted}")
    return code


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config, overrides(args))
    configure_logging(config.log_level)
    config.signing_key()  # a bad key file is an input error before anything starts
    return asyncio.run(serve(config, args))
