"""Planning problem files (YAML, docs/file-formats.md): waypoints, vehicle, sensor range, obstacles.

Every error names the file and the key at fault (InputError, exit status 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.errors import InputError
from companion.geometry.vec import Vec3
from companion.mission.safe_load import MAX_SHOWN_CHARS, load_yaml_text, read_text, shown
from companion.planning.combined import validate_waypoints
from companion.planning.vehicle import Vehicle

TYPE_CHECKING = False  # typing.TYPE_CHECKING, without importing typing (plan's start-up)
if TYPE_CHECKING:
    from pathlib import Path as FilePath
    from typing import Any

PROBLEM_SUFFIXES = (".yaml", ".yml")  #: what a problem file's name ends with
TOP_KEYS = {"name", "frame", "origin", "vehicle", "sensor_range", "waypoints", "obstacles"}
REQUIRED = ("vehicle", "sensor_range", "waypoints")
VEHICLE_KEYS = ("airspeed", "max_load_factor")
ORIGIN_KEYS = ("lat", "lon", "alt")
OBSTACLE_KEYS = ("x", "y", "radius", "height")


@dataclass(frozen=True, slots=True)
class Origin:
    """The geodetic point of local (0, 0, 0): degrees and metres AMSL."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True, slots=True)
class CylinderSpec:
    """A vertical cylinder standing on z = 0, as the problem file gives it (metres)."""

    x_m: float
    y_m: float
    radius_m: float
    height_m: float


@dataclass(frozen=True, slots=True)
class Problem:
    """A validated planning problem in local ENU metres (x east, y north, z up)."""

    name: str
    waypoints: tuple[Vec3, ...]
    vehicle: Vehicle
    sensor_range_m: float
    origin: Origin | None = None
    obstacles: tuple[CylinderSpec, ...] = ()
    source: str = "problem"


#: The largest distance or coordinate a file may give (metres): a quarter of the Earth's
#: circumference. Larger values are typing errors, and they overflow the planner's arithmetic.
MAX_DISTANCE_M = 1e7
MAX_AIRSPEED_MPS = 300.0  #: faster than any fixed-wing MAV
MAX_LOAD_FACTOR = 100.0
MAX_ALTITUDE_M = 1e5  #: AMSL, metres


def _number(value: Any, source: str, field: str, *, positive: bool = False,
            minimum: float | None = None, maximum: float = MAX_DISTANCE_M) -> float:
    """A finite number of size at most ``maximum`` (and > 0 if ``positive``, ≥ ``minimum``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"must be a number, got {shown(value)}", source=source, field=field)
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise InputError(f"must be finite, got {shown(value)}", source=source, field=field)
    if positive and x <= 0.0:
        raise InputError(f"must be > 0, got {shown(value)}", source=source, field=field)
    if minimum is not None and x < minimum:
        raise InputError(f"must be ≥ {minimum:g}, got {shown(value)}", source=source,
                         field=field)
    if abs(x) > maximum:
        raise InputError(f"must be between {-maximum:g} and {maximum:g}, got {shown(value)}",
                         source=source, field=field)
    return x


def _mapping(value: Any, keys: tuple[str, ...], source: str, field: str,
             optional: tuple[str, ...] = ()) -> dict:
    if not isinstance(value, dict):
        raise InputError(f"must be a mapping with keys {', '.join(keys)}", source=source,
                         field=field)
    unknown = sorted(set(value) - set(keys) - set(optional), key=str)
    if unknown:
        raise InputError(f"unknown key {shown(unknown[0])}", source=source,
                         field=f"{field}.{str(unknown[0])[:MAX_SHOWN_CHARS]}")
    for k in keys:
        if k not in value:
            raise InputError("missing required key", source=source, field=f"{field}.{k}")
    return value


def parse_vehicle(value: Any, source: str) -> Vehicle:
    v = _mapping(value, VEHICLE_KEYS, source, "vehicle")
    airspeed = _number(v["airspeed"], source, "vehicle.airspeed", positive=True,
                       maximum=MAX_AIRSPEED_MPS)
    eta = _number(v["max_load_factor"], source, "vehicle.max_load_factor",
                  maximum=MAX_LOAD_FACTOR)
    if eta <= 1.0:
        raise InputError(f"η must be > 1, got {eta:g}", source=source,
                         field="vehicle.max_load_factor")
    return Vehicle(airspeed, eta)


def parse_obstacles(value: Any, source: str, field: str = "obstacles") -> tuple[CylinderSpec, ...]:
    """A list of ``{x, y, radius, height}`` mappings (metres)."""
    if value is None:
        return ()
    if not isinstance(value, list):
        raise InputError("must be a list of {x, y, radius, height}", source=source, field=field)
    out = []
    for i, item in enumerate(value):
        f = f"{field}[{i}]"
        m = _mapping(item, OBSTACLE_KEYS, source, f, optional=("name",))
        out.append(CylinderSpec(_number(m["x"], source, f"{f}.x"),
                                _number(m["y"], source, f"{f}.y"),
                                _number(m["radius"], source, f"{f}.radius", positive=True),
                                _number(m["height"], source, f"{f}.height", positive=True)))
    return tuple(out)


def _to_local(points: list, origin: Origin) -> list[Vec3]:
    """Exact ENU metres about the origin of (lat, lon, altitude above the origin) points."""
    from companion.geometry.geodesy import LocalFrame  # numpy, pymap3d: global frames only

    frame = LocalFrame(origin.lat_deg, origin.lon_deg, origin.alt_m)
    return [frame.to_local(lat, lon, origin.alt_m + alt_rel) for lat, lon, alt_rel in points]


def _stem(path: str) -> str:
    """``pathlib.PurePath(path).stem`` (pathlib is imported only when a problem has no name)."""
    from pathlib import PurePath

    return PurePath(path).stem


def check_document(doc: Any, keys: set[str], source: str) -> dict:
    """A parsed file's top level: a mapping with no key outside ``keys`` (else InputError)."""
    if not isinstance(doc, dict):
        raise InputError("the file must be a YAML mapping", source=source)
    unknown = sorted(set(doc) - keys, key=str)
    if unknown:
        raise InputError(f"unknown key {shown(unknown[0])}", source=source,
                         field=str(unknown[0])[:MAX_SHOWN_CHARS])
    return doc


def parse_problem(doc: Any, source: str) -> Problem:
    """Validate a parsed YAML document (docs/file-formats.md) into a :class:`Problem`."""
    if isinstance(doc, dict) and {"obstacles", "fences"} & set(doc) and \
            set(doc) <= {"name", "obstacles", "fences"}:
        raise InputError("this is an obstacle-field file, not a problem file: pass it with "
                         "--obstacles", source=source)
    check_document(doc, TOP_KEYS, source)
    for k in REQUIRED:
        if k not in doc:
            raise InputError("missing required key", source=source, field=k)
    frame = doc.get("frame", "local")
    if frame not in ("local", "global"):
        raise InputError(f"must be 'local' or 'global', got {shown(frame)}", source=source,
                         field="frame")
    origin = None
    if doc.get("origin") is not None:
        o = _mapping(doc["origin"], ORIGIN_KEYS, source, "origin")
        origin = Origin(_number(o["lat"], source, "origin.lat", maximum=90.0),
                        _number(o["lon"], source, "origin.lon", maximum=180.0),
                        _number(o["alt"], source, "origin.alt", maximum=MAX_ALTITUDE_M))
    raw = doc["waypoints"]
    if not isinstance(raw, list):
        raise InputError("must be a list of [x, y, z]", source=source, field="waypoints")
    limits = (90.0, 180.0, MAX_DISTANCE_M) if frame == "global" else (MAX_DISTANCE_M,) * 3
    lx, ly, lz = limits
    for i, w in enumerate(raw):
        if type(w) is list and len(w) == 3:
            x, y, z = w  # the common case at a glance (NaN and ±inf fail the comparisons)
            if type(x) is float and type(y) is float and type(z) is float and \
                    -lx <= x <= lx and -ly <= y <= ly and -lz <= z <= lz:
                continue
        if not isinstance(w, list) or len(w) != 3:
            raise InputError(f"must be [x, y, z], got {shown(w)}", source=source,
                             field=f"waypoints[{i}]")
        for k, (c, limit) in enumerate(zip(w, limits)):
            _number(c, source, f"waypoints[{i}][{k}]", maximum=limit)
    if frame == "global":
        if origin is None:
            raise InputError("a global-frame problem needs an origin", source=source,
                             field="origin")
        raw = _to_local(raw, origin)
    waypoints = validate_waypoints(raw, source)
    name = doc["name"] if "name" in doc else _stem(source)
    if not isinstance(name, str):
        raise InputError(f"must be a string, got {shown(name)}", source=source, field="name")
    return Problem(
        name=name,
        waypoints=waypoints,
        vehicle=parse_vehicle(doc["vehicle"], source),
        sensor_range_m=_number(doc["sensor_range"], source, "sensor_range", minimum=0.0),
        origin=origin,
        obstacles=parse_obstacles(doc.get("obstacles"), source),
        source=source,
    )


def load_yaml(path: str | FilePath) -> Any:
    """Read a YAML file; unreadable or malformed files are InputErrors naming the file (in
    bounded time and memory: :mod:`companion.mission.safe_load`)."""
    source = str(path)
    return load_yaml_text(read_text(path, source), source)


def load_problem(path: str | FilePath) -> Problem:
    """Load and validate a problem file."""
    return parse_problem(load_yaml(path), str(path))
