"""The daemon's configuration: a YAML file (``systemd/companion.yaml`` is the commented
example), read by the bounded YAML reader every input file goes through
(:mod:`companion.mission.safe_load`: size, depth and alias limits), every key validated; an
error names the file and the key, or the line (exit status 2).
Command-line flags override the file; with ``--connect`` no file is needed at all."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from enum import Enum
from pathlib import Path
from typing import Any

from companion.errors import InputError
from companion.link.connection import MAV_COMP_ID_ONBOARD_COMPUTER
from companion.link.safe_write import default_state_dir
from companion.mission.safe_load import load_yaml_text, read_text
from companion.service.launch_heading import HOLD_S, REPLAN_HEADING_DEG


class Policy(str, Enum):
    """When a ground station's new mission is smoothed."""

    ON_UPLOAD = "on-upload"          #: at once (armed in AUTO: deferred until not in AUTO)
    DISARMED_ONLY = "disarmed-only"  #: only while disarmed (deferred until then)
    OFF = "off"                      #: never: watch and report only


LOG_LEVELS = ("debug", "info", "warning", "error")
#: the replanner's fallbacks (``replanner_fallback``)
FALLBACKS = ("loiter", "rtl")


@dataclass(frozen=True, slots=True)
class ServeConfig:
    connect: str
    system_id: int = 1
    component_id: int = MAV_COMP_ID_ONBOARD_COMPUTER
    signing_key_file: Path | None = None
    state_dir: Path = Path()
    sensor_range_m: float = 40.0
    chord_m: float = 2.0
    capacity: int = 655
    policy: Policy = Policy.ON_UPLOAD
    obstacle_fields: tuple[Path, ...] = ()
    log_level: str = "info"
    check_interval_s: float = 10.0
    settle_s: float = 0.2
    link_timeout_s: float = 5.0
    attempts: int = 5
    statustext_interval_s: float = 1.0
    check_timeout_s: float = 600.0
    #: the traffic replanner (docs/replanner.md) while armed in AUTO
    replanner: bool = False
    #: own ship's 24-bit ICAO address: its ADS-B out heard back is not traffic
    own_icao: int | None = None
    #: when no change ahead resolves a conflict: "loiter" (LOITER where it is, then AUTO
    #: again once the traffic is past) or "rtl"
    replanner_fallback: str = "loiter"
    #: our upload is planned again when the vehicle, disarmed on the ground, has turned more
    #: than this from the launch heading it was planned for (None, ``off``: never)
    heading_replan_deg: float | None = REPLAN_HEADING_DEG
    #: ... once its heading has held (within 5°) this long, on the vehicle's clock
    heading_hold_s: float = HOLD_S

    def signing_key(self) -> bytes | None:
        """The MAVLink 2 signing key: SHA-256 of the passphrase in ``signing_key_file``."""
        from companion.link.connection import signing_key

        if self.signing_key_file is None:
            return None
        src = str(self.signing_key_file)
        try:
            text = self.signing_key_file.read_text().strip()
        except OSError as e:
            raise InputError(f"cannot read: {e.strerror}", source=src,
                             field="signing_key_file") from None
        if not text:
            raise InputError("empty passphrase", source=src, field="signing_key_file")
        return signing_key(text)


def _check_number(src: str, key: str, v: Any, *, integer: bool, lo: float, hi: float = math.inf,
                  open_lo: bool = False) -> float | int:
    kind = "an integer" if integer else "a number"
    if isinstance(v, bool) or not isinstance(v, int if integer else (int, float)):
        raise InputError(f"must be {kind}, got {v!r}", source=src, field=key)
    ok = math.isfinite(v) and (v > lo if open_lo else v >= lo) and v <= hi
    if not ok:
        rng = f"> {lo:g}" if open_lo else f"≥ {lo:g}"
        if hi < math.inf:
            rng += f" and ≤ {hi:g}"
        raise InputError(f"must be {rng}, got {v!r}", source=src, field=key)
    return int(v) if integer else float(v)


#: key → (integer?, lower bound, upper bound, lower bound excluded?)
_NUMBERS: dict[str, tuple[bool, float, float, bool]] = {
    "system_id": (True, 1, 255, False),
    "component_id": (True, 1, 255, False),
    "sensor_range_m": (False, 0.0, math.inf, False),
    "chord_m": (False, 0.0, math.inf, True),
    "capacity": (True, 2, 65535, False),
    "check_interval_s": (False, 0.0, math.inf, True),
    "settle_s": (False, 0.0, math.inf, False),
    "link_timeout_s": (False, 0.0, math.inf, True),
    "attempts": (True, 1, 100, False),
    "statustext_interval_s": (False, 0.0, math.inf, False),
    "check_timeout_s": (False, 0.0, math.inf, True),
    "heading_hold_s": (False, 0.0, math.inf, False),
}


def validate(doc: Mapping[str, Any], src: str, base_dir: Path) -> ServeConfig:
    """A configuration from a mapping of keys (paths relative to ``base_dir``)."""
    known = {f.name for f in fields(ServeConfig)}
    for key in doc:
        if key not in known:
            raise InputError(f"unknown key (known: {', '.join(sorted(known))})", source=src,
                             field=str(key))
    kw: dict[str, Any] = {}
    for key, v in doc.items():
        if key in _NUMBERS:
            integer, lo, hi, open_lo = _NUMBERS[key]
            kw[key] = _check_number(src, key, v, integer=integer, lo=lo, hi=hi,
                                    open_lo=open_lo)
        elif key == "connect":
            if not isinstance(v, str) or not v.strip():
                raise InputError("must be a pymavlink URL such as /dev/ttyAMA0,921600, "
                                 "udpin:0.0.0.0:14550 or tcp:HOST:PORT", source=src, field=key)
            kw[key] = v.strip()
        elif key in ("state_dir", "signing_key_file"):
            if v is None and key == "signing_key_file":
                continue
            if not isinstance(v, str) or not v:
                raise InputError("must be a path", source=src, field=key)
            kw[key] = base_dir / Path(v).expanduser()
        elif key == "obstacle_fields":
            if not isinstance(v, list) or not all(isinstance(p, str) and p for p in v):
                raise InputError("must be a list of file paths", source=src, field=key)
            kw[key] = tuple(base_dir / Path(p).expanduser() for p in v)
        elif key == "policy":
            if v is False:  # YAML 1.1 reads a bare `off` as false
                v = Policy.OFF.value
            try:
                kw[key] = Policy(v)
            except ValueError:
                raise InputError(f"must be one of {', '.join(p.value for p in Policy)}, "
                                 f"got {v!r}", source=src, field=key) from None
        elif key == "replanner":
            if v in ("on", "off"):  # YAML 1.2 readers, and the flag
                v = v == "on"
            if not isinstance(v, bool):
                raise InputError(f"must be on or off, got {v!r}", source=src, field=key)
            kw[key] = v
        elif key == "heading_replan_deg":
            if v is None or v is False or v == "off":  # YAML 1.1 reads a bare off as false
                kw[key] = None
                continue
            kw[key] = _check_number(src, key, v, integer=False, lo=0.0, hi=180.0,
                                    open_lo=True)
        elif key == "own_icao":
            if v is None:
                continue
            kw[key] = _check_number(src, key, v, integer=True, lo=1, hi=2**24 - 1)
        elif key == "replanner_fallback":
            if v not in FALLBACKS:
                raise InputError(f"must be one of {', '.join(FALLBACKS)}, got {v!r}",
                                 source=src, field=key)
            kw[key] = v
        elif key == "log_level":
            if not isinstance(v, str) or v.lower() not in LOG_LEVELS:
                raise InputError(f"must be one of {', '.join(LOG_LEVELS)}, got {v!r}",
                                 source=src, field=key)
            kw[key] = v.lower()
    if "connect" not in kw:
        raise InputError("missing (or give --connect)", source=src, field="connect")
    kw.setdefault("state_dir", default_state_dir())
    return ServeConfig(**kw)


def load_config(path: Path | None, overrides: Mapping[str, Any]) -> ServeConfig:
    """The file's configuration (none: defaults) with ``overrides`` (flag values; ``None``
    means not given) applied and validated as if they were keys of the file."""
    doc: dict[str, Any] = {}
    src = "argument"
    base = Path.cwd()
    if path is not None:
        src = str(path)
        loaded = load_yaml_text(read_text(path, src), src)
        if loaded is not None and not isinstance(loaded, dict):
            raise InputError("must be a mapping of keys", source=src)
        doc = dict(loaded or {})
        base = path.resolve().parent
    given = {k: v for k, v in overrides.items() if v is not None}
    if "connect" in given and "connect" not in doc:
        doc["connect"] = given["connect"]
    config = validate(doc, src, base)
    if not given:
        return config
    flags = validate({"connect": config.connect, **given}, "argument", Path.cwd())
    return replace(config, **{k: getattr(flags, k) for k in given})
