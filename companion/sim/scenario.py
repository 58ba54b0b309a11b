"""Scenario files for the simulated vehicle: scripted link faults, reboots and ADS-B traffic.

A scenario is a YAML mapping; every key is optional and unknown keys are errors naming the file
and the key. Times are seconds of *simulated* time since the vehicle process started (an
intruder's with ``clock: armed``: since the vehicle was first armed).

```yaml
seed: 7                       # the link's random faults are reproducible for a given seed
model: rigid-body             # what flies AUTO: point-mass (default; flight_model, fitted) or
                              # rigid-body (the point mass through the launch and takeoffs,
                              # then rigid_body_mission, as the rigid-body forecast flies it);
                              # RTL and LOITER circles are the point mass's either way
home: {lat: -35.3632622, lon: 149.1652374, alt: 584.0}   # alt AMSL, metres; optional
                              # heading (degrees, compass): where the vehicle stands and
                              # launches, as SITL's --home lat,lon,alt,heading (default: facing
                              # the first waypoint of the first mission it stores)
params: {NAVL1_PERIOD: 7}     # ArduPlane parameters changed from the vehicle's defaults
mission: ../missions/demo.plan   # stored on the vehicle at boot (path relative to this file)
link:
  drop: 0.3                   # probability that a message is lost, in each direction
  duplicate: 0.05             # probability that a message arrives twice
outages:                      # nothing gets through in either direction
  - {start_s: 40, end_s: 50}
reboots:                      # the vehicle power-cycles: silent for down_s, then boots again
  - {after_upload_items: 5, upload: 2, down_s: 3}   # once the 2nd upload (default the 1st)
                                                    # has stored this many items
  - {at_s: 100, down_s: 3}               # or at a time
traffic:                      # ADSB_VEHICLE intruders on constant-velocity tracks (ENU m, m/s)
  - {icao: 0xC0FFEE, callsign: INTR1, start: [800, -300, 120], velocity: [-15, 10, 0],
     from_s: 0, to_s: 600}
  - {icao: 0xBEEF01, start: [0, 0, 150], velocity: [20, 0, 0], clock: armed, from_s: 60}
                              # clock: armed — from_s, to_s and the track count from the
                              # vehicle's first arming (silent before it)
  - {icao: 0xABCDEF, echo: true, clock: armed}   # own ship's ADS-B out heard back: own
                              # position and velocity (no start or velocity)
turns:                        # the vehicle turned on the ground (carried, or turned into the
                              # wind): it points, reports and launches along the new heading
  - {at_s: 30, heading: 225}  # to a compass heading, at a time
  - {at_s: 10, by: 90, clock: uploaded}   # or by degrees clockwise, counted from the time the
                              # first upload was stored (upload: 2 for the second, ...)
  - {at_s: 5, by: -90, clock: armed}      # or from the first arming; a vehicle in the air is
                              # not turned (the event log says so)
```
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.autopilot.predict import MODELS, POINT_MASS
from companion.errors import InputError
from companion.geometry.vec import Vec3
from companion.mission.formats import read_file
from companion.mission.model import Mission
from companion.mission.problem import load_yaml
from companion.mission.safe_load import cut, shown

#: SITL's CMAC home (docs/autopilots.md): latitude, longitude (degrees), altitude AMSL (m).
DEFAULT_HOME = (-35.3632622, 149.1652374, 584.0)


@dataclass(frozen=True, slots=True)
class LinkFaults:
    drop: float = 0.0
    duplicate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v < 1.0):
                raise InputError(f"must be a probability in [0, 1), got {v}", field=f"link.{name}")


@dataclass(frozen=True, slots=True)
class Outage:
    start_s: float
    end_s: float

    def covers(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True, slots=True)
class Reboot:
    """A power cycle at ``at_s``, or once upload number ``upload`` (1-based, counting the
    uploads the vehicle started) has stored ``after_upload_items`` items."""

    at_s: float | None = None
    after_upload_items: int | None = None
    down_s: float = 3.0
    upload: int = 1


#: the clocks an intruder's times count on: the vehicle process's, or from its first arming
CLOCKS = ("boot", "armed")


@dataclass(frozen=True, slots=True)
class Intruder:
    """An ADS-B target flying ``start + velocity·(t − from_s)`` (ENU metres about home), ``t``
    on its ``clock`` (:data:`CLOCKS`); an ``echo`` reports own ship's position and velocity
    instead (its transponder heard back)."""

    icao: int
    callsign: str
    start: Vec3
    velocity: Vec3
    from_s: float = 0.0
    to_s: float = math.inf
    clock: str = "boot"
    echo: bool = False

    def position(self, t_s: float) -> Vec3:
        dt = t_s - self.from_s
        return (self.start[0] + self.velocity[0] * dt, self.start[1] + self.velocity[1] * dt,
                self.start[2] + self.velocity[2] * dt)

    def active(self, t_s: float) -> bool:
        return self.from_s <= t_s < self.to_s


#: the clocks a turn's time counts on: the process's, the first arming's, an upload's end
TURN_CLOCKS = ("boot", "armed", "uploaded")


@dataclass(frozen=True, slots=True)
class Turn:
    """The vehicle turned on the ground at ``at_s`` on its ``clock`` (:data:`TURN_CLOCKS`;
    ``uploaded``: since upload number ``upload`` was stored), to the compass ``heading_deg``
    or by ``by_deg`` clockwise."""

    at_s: float
    heading_deg: float | None = None
    by_deg: float | None = None
    clock: str = "boot"
    upload: int = 1


@dataclass(frozen=True, slots=True)
class Scenario:
    seed: int = 0
    home: tuple[float, float, float] = DEFAULT_HOME
    params: Mapping[str, float] = field(default_factory=dict)
    link: LinkFaults = LinkFaults()
    outages: tuple[Outage, ...] = ()
    reboots: tuple[Reboot, ...] = ()
    traffic: tuple[Intruder, ...] = ()
    mission: Mission | None = None  #: stored at boot (item 0, home, is the vehicle's own)
    #: the heading (compass degrees) the vehicle stands at on the ground and launches along
    #: (``home.heading``); None: facing the first waypoint of the first mission it stores
    heading_deg: float | None = None
    turns: tuple[Turn, ...] = ()  #: turned on the ground (``turns``)
    #: what flies AUTO (``model``): ``predict.POINT_MASS`` or ``predict.RIGID_BODY``
    model: str = POINT_MASS

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise InputError(f"must be one of {', '.join(MODELS)}, got {shown(self.model)}",
                             field="model")


_KEYS = {"seed", "home", "params", "link", "outages", "reboots", "traffic", "mission",
         "turns", "model"}


class _Reader:
    def __init__(self, src: str):
        self.src = src

    def fail(self, where: str, message: str) -> InputError:
        return InputError(message, source=self.src, field=where)

    def mapping(self, v: Any, where: str, keys: set[str], required: set[str] = frozenset()
                ) -> dict[str, Any]:
        if not isinstance(v, dict):
            raise self.fail(where, "must be a mapping")
        for k in v:
            if k not in keys:
                raise self.fail(f"{where}.{cut(str(k))}" if where else cut(str(k)),
                                "unknown key")
        for k in required:
            if k not in v:
                raise self.fail(f"{where}.{k}" if where else k, "missing")
        return v

    def number(self, v: Any, where: str, lo: float = -math.inf, hi: float = math.inf) -> float:
        x = math.nan
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            try:
                x = float(v)
            except OverflowError:
                x = math.inf
        if not (math.isfinite(x) and lo <= x <= hi):
            bounds = f"in [{lo:g}, {hi:g}]" if math.isfinite(hi) else f"≥ {lo:g}"
            raise self.fail(where, f"must be a finite number {bounds}, got {shown(v)}")
        return x

    def vec3(self, v: Any, where: str) -> Vec3:
        if not isinstance(v, list) or len(v) != 3:
            raise self.fail(where, "must be a list of 3 numbers")
        return (self.number(v[0], f"{where}[0]"), self.number(v[1], f"{where}[1]"),
                self.number(v[2], f"{where}[2]"))

    def items(self, v: Any, where: str) -> list[Any]:
        if not isinstance(v, list):
            raise self.fail(where, "must be a list")
        return v


def parse_scenario(doc: Any, src: str = "scenario") -> Scenario:
    """A :class:`Scenario` from a loaded YAML document (errors name ``src`` and the key)."""
    r = _Reader(src)
    if doc is None:
        return Scenario()
    d = r.mapping(doc, "", _KEYS)
    kw: dict[str, Any] = {}
    if "seed" in d:
        if isinstance(d["seed"], bool) or not isinstance(d["seed"], int):
            raise r.fail("seed", "must be an integer")
        kw["seed"] = d["seed"]
    if "model" in d:
        if d["model"] not in MODELS:
            raise r.fail("model", f"must be one of {', '.join(MODELS)}, got {shown(d['model'])}")
        kw["model"] = d["model"]
    if "home" in d:
        h = r.mapping(d["home"], "home", {"lat", "lon", "alt", "heading"},
                      {"lat", "lon", "alt"})
        kw["home"] = (r.number(h["lat"], "home.lat", -90.0, 90.0),
                      r.number(h["lon"], "home.lon", -180.0, 180.0),
                      r.number(h["alt"], "home.alt"))
        if "heading" in h:
            kw["heading_deg"] = r.number(h["heading"], "home.heading", 0.0, 360.0)
    if "params" in d:
        p = r.mapping(d["params"], "params", set(d["params"] or {}))
        kw["params"] = {str(k): r.number(v, f"params.{cut(str(k))}") for k, v in p.items()}
    if "link" in d:
        lk = r.mapping(d["link"], "link", {"drop", "duplicate"})
        try:
            kw["link"] = LinkFaults(**{k: r.number(v, f"link.{k}") for k, v in lk.items()})
        except InputError as e:
            raise InputError(str(e), source=src) from None
    outages = []
    for i, o in enumerate(r.items(d.get("outages", []), "outages")):
        w = f"outages[{i}]"
        o = r.mapping(o, w, {"start_s", "end_s"}, {"start_s", "end_s"})
        start, end = r.number(o["start_s"], f"{w}.start_s", 0.0), r.number(o["end_s"], f"{w}.end_s")
        if end <= start:
            raise r.fail(f"{w}.end_s", "must be after start_s")
        outages.append(Outage(start, end))
    kw["outages"] = tuple(outages)
    reboots = []
    for i, b in enumerate(r.items(d.get("reboots", []), "reboots")):
        w = f"reboots[{i}]"
        b = r.mapping(b, w, {"at_s", "after_upload_items", "down_s", "upload"})
        if ("at_s" in b) == ("after_upload_items" in b):
            raise r.fail(w, "give exactly one of at_s and after_upload_items")
        n = b.get("after_upload_items")
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise r.fail(f"{w}.after_upload_items", "must be an integer ≥ 1")
        k = b.get("upload", 1)
        if isinstance(k, bool) or not isinstance(k, int) or k < 1 or "at_s" in b and "upload" in b:
            raise r.fail(f"{w}.upload", "an integer ≥ 1, only with after_upload_items")
        reboots.append(Reboot(
            r.number(b["at_s"], f"{w}.at_s", 0.0) if "at_s" in b else None, n,
            r.number(b.get("down_s", 3.0), f"{w}.down_s", 0.0), k))
    kw["reboots"] = tuple(reboots)
    traffic = []
    for i, t in enumerate(r.items(d.get("traffic", []), "traffic")):
        w = f"traffic[{i}]"
        echo = t.get("echo", False) if isinstance(t, dict) else False
        t = r.mapping(t, w, {"icao", "callsign", "start", "velocity", "from_s", "to_s",
                             "clock", "echo"},
                      {"icao"} if echo is True else {"icao", "start", "velocity"})
        if not isinstance(echo, bool):
            raise r.fail(f"{w}.echo", "must be true or false")
        clock = t.get("clock", "boot")
        if clock not in CLOCKS:
            raise r.fail(f"{w}.clock", f"must be one of {', '.join(CLOCKS)}")
        icao = t["icao"]
        if isinstance(icao, bool) or not isinstance(icao, int) or not 0 < icao < 2**24:
            raise r.fail(f"{w}.icao", "must be a 24-bit ICAO address")
        callsign = str(t.get("callsign", f"{icao:06X}"))
        if len(callsign) > 8:
            raise r.fail(f"{w}.callsign", "at most 8 characters")
        from_s = r.number(t.get("from_s", 0.0), f"{w}.from_s", 0.0)
        to_s = math.inf if t.get("to_s") is None else r.number(t["to_s"], f"{w}.to_s")
        zero = (0.0, 0.0, 0.0)
        traffic.append(Intruder(
            icao, callsign, r.vec3(t["start"], f"{w}.start") if "start" in t else zero,
            r.vec3(t["velocity"], f"{w}.velocity") if "velocity" in t else zero, from_s, to_s,
            clock, echo))
    kw["traffic"] = tuple(traffic)
    turns = []
    for i, t in enumerate(r.items(d.get("turns", []), "turns")):
        w = f"turns[{i}]"
        t = r.mapping(t, w, {"at_s", "heading", "by", "clock", "upload"}, {"at_s"})
        if ("heading" in t) == ("by" in t):
            raise r.fail(w, "give exactly one of heading and by")
        clock = t.get("clock", "boot")
        if clock not in TURN_CLOCKS:
            raise r.fail(f"{w}.clock", f"must be one of {', '.join(TURN_CLOCKS)}")
        k = t.get("upload", 1)
        if isinstance(k, bool) or not isinstance(k, int) or k < 1 or \
                "upload" in t and clock != "uploaded":
            raise r.fail(f"{w}.upload", "an integer ≥ 1, only with clock: uploaded")
        turns.append(Turn(
            r.number(t["at_s"], f"{w}.at_s", 0.0),
            r.number(t["heading"], f"{w}.heading", 0.0, 360.0) if "heading" in t else None,
            r.number(t["by"], f"{w}.by", -360.0, 360.0) if "by" in t else None, clock, k))
    kw["turns"] = tuple(turns)
    if "mission" in d:
        if not isinstance(d["mission"], str):
            raise r.fail("mission", "must be a mission file name")
        try:
            kw["mission"] = read_file(Path(src).parent / d["mission"]).mission
        except InputError as e:  # named as the scenario's key, the mission file cut short
            where = ": ".join(x for x in (cut(e.source or ""), e.field) if x)
            raise r.fail("mission", f"{where}: {e.message}") from None
    return Scenario(**kw)


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """A scenario file, read in bounded time and memory (:mod:`companion.mission.safe_load`)."""
    return parse_scenario(load_yaml(path), str(path))
