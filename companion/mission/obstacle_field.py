"""Obstacle-field files (YAML, ``missions/*.yaml``) for ``companion plan --obstacles FILE``.

```yaml
name: urban-table4                 # optional
obstacles:                         # vertical cylinders standing on z = 0 (as in problem files)
  - {x: 350, y: -150, radius: 40, height: 200}
fences:                            # optional geofences, local metres (MAVLink 5001–5004)
  - {type: inclusion_polygon, points: [[-500, -800], [1200, -800], [1200, 900], [-500, 900]]}
  - {type: exclusion_circle, center: [600, 0], radius: 30, floor: 0, ceiling: 120}
```
Polygon fences take ``points``; circle fences ``center`` and ``radius``; exclusion fences may
give ``floor`` and ``ceiling`` (metres, default: every height). Errors name the file and key.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

from companion.errors import InputError
from companion.mission.problem import (
    CylinderSpec,
    _mapping,
    _number,
    check_document,
    load_yaml,
    parse_obstacles,
)
from companion.mission.safe_load import shown
from companion.planning.avoidance import Environment
from companion.planning.fences import Fence, fence_from_item
from companion.planning.obstacles import Cylinder

FENCE_TYPES = {"inclusion_polygon": 5001, "exclusion_polygon": 5002,
               "inclusion_circle": 5003, "exclusion_circle": 5004}
TOP_KEYS = {"name", "obstacles", "fences"}


@dataclass(frozen=True, slots=True)
class ObstacleField:
    """Buildings and geofences from one file."""

    name: str
    cylinders: tuple[Cylinder, ...]
    fences: tuple[Fence, ...]
    source: str


def cylinders_from_specs(specs: Sequence[CylinderSpec]) -> tuple[Cylinder, ...]:
    return tuple(Cylinder(s.x_m, s.y_m, s.radius_m, s.height_m) for s in specs)


def environment_from_files(paths: Sequence[str | FilePath], *,
                           cylinders: Sequence[Cylinder] = (),
                           margin_m: float = 0.0) -> Environment:
    """``cylinders`` and every file's buildings and fences, with the safety margin; each fence
    named ``FILE: fences[i]`` for the messages about it."""
    all_cylinders, fences, names = list(cylinders), [], []
    for path in paths:
        extra = load_obstacle_field(path)
        all_cylinders.extend(extra.cylinders)
        fences.extend(extra.fences)
        names.extend(f"{path}: fences[{i}]" for i in range(len(extra.fences)))
    return Environment(all_cylinders, margin_m, fences, fence_names=names)


def _xy(value: Any, source: str, field: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise InputError(f"must be [x, y], got {shown(value)}", source=source, field=field)
    return _number(value[0], source, field), _number(value[1], source, field)


def parse_fence(value: Any, source: str, field: str) -> Fence:
    if not isinstance(value, dict) or "type" not in value:
        raise InputError(f"must be a mapping with a type ({', '.join(FENCE_TYPES)})",
                         source=source, field=field)
    kind = FENCE_TYPES.get(value["type"]) if isinstance(value["type"], str) else None
    if kind is None:
        raise InputError(f"unknown fence type {shown(value['type'])} "
                         f"({', '.join(FENCE_TYPES)})",
                         source=source, field=f"{field}.type")
    polygon = kind in (5001, 5002)
    required = ("type", "points") if polygon else ("type", "center", "radius")
    optional = () if kind in (5001, 5003) else ("floor", "ceiling")
    m = _mapping(value, required, source, field, optional=optional)
    floor = _number(m["floor"], source, f"{field}.floor") if "floor" in m else -math.inf
    ceiling = _number(m["ceiling"], source, f"{field}.ceiling") if "ceiling" in m else math.inf
    try:
        if polygon:
            if not isinstance(m["points"], list):
                raise InputError("must be a list of [x, y]", source=source,
                                 field=f"{field}.points")
            pts = [_xy(p, source, f"{field}.points[{i}]") for i, p in enumerate(m["points"])]
            return fence_from_item(kind, points=pts, floor_m=floor, ceiling_m=ceiling)
        return fence_from_item(kind, center=_xy(m["center"], source, f"{field}.center"),
                               radius_m=_number(m["radius"], source, f"{field}.radius",
                                                positive=True),
                               floor_m=floor, ceiling_m=ceiling)
    except ValueError as e:
        if isinstance(e, InputError):
            raise
        raise InputError(str(e), source=source, field=field) from None


def parse_obstacle_field(doc: Any, source: str) -> ObstacleField:
    check_document(doc, TOP_KEYS, source)
    fences = doc.get("fences") or []
    if not isinstance(fences, list):
        raise InputError("must be a list of fences", source=source, field="fences")
    name = doc.get("name", FilePath(source).stem)
    if not isinstance(name, str):
        raise InputError(f"must be a string, got {shown(name)}", source=source, field="name")
    return ObstacleField(
        name, cylinders_from_specs(parse_obstacles(doc.get("obstacles"), source)),
        tuple(parse_fence(f, source, f"fences[{i}]") for i, f in enumerate(fences)), source)


def load_obstacle_field(path: str | FilePath) -> ObstacleField:
    """Load and validate an obstacle-field file."""
    return parse_obstacle_field(load_yaml(path), str(path))


__all__ = ["ObstacleField", "cylinders_from_specs", "environment_from_files",
           "load_obstacle_field", "parse_fence",
           "parse_obstacle_field"]
