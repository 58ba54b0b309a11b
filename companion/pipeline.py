"""The smoothing pipeline shared by ``companion plan`` (mission files) and ``companion sync``:
a mission set in, the smoothed mission set out, with the plans behind it.

Mission → runs → plan (with obstacles if any, Sec. 4.2) → densify (chord tolerance, item
budget) → mission. Fence and rally lists pass through untouched.

The target autopilot is known here (``SmoothingSettings.dialect``): every new point gets the
values that autopilot keeps (:func:`companion.autopilot.storage.kept_form`) before the closest
approaches are reported, and a mission with an item it would refuse is refused here, naming
the item, before anything is planned or written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from companion.autopilot.storage import Dialect, kept_form, refusal
from companion.errors import InputError
from companion.geometry.pieces import Piece
from companion.geometry.vec import Vec3
from companion.mission.convert import (
    Encoder,
    Home,
    Smoothed,
    fences_from_mission,
    smooth_mission,
)
from companion.mission.formats import fence_names
from companion.mission.model import GLOBAL_FRAMES, TERRAIN_FRAMES, Mission, MissionSet
from companion.planning.avoidance import Environment, plan_avoiding
from companion.planning.combined import Plan, plan
from companion.planning.densify import densify
from companion.planning.fences import GroundFloor
from companion.planning.vehicle import PAPER, Flyable


@dataclass(frozen=True, slots=True)
class SmoothingSettings:
    """How to smooth: the planning vehicle and sensor range, and how to densify.

    ``acceptance_radius_m`` goes into NAV_WAYPOINT param2 of every new point (0 leaves the
    autopilot's WP_RADIUS); ``max_chord_m`` caps the spacing of arc points; ``dialect`` is the
    autopilot that will store and fly the mission. ``flyable`` (:class:`Flyable`: roll
    dynamics and sustained turn) shapes each γ for the aircraft; :data:`PAPER` is algorithm.md's.
    """

    sensor_range_m: float
    airspeed_mps: float
    max_load_factor: float
    chord_tolerance_m: float = 2.0
    capacity: int = 655
    acceptance_radius_m: int = 0
    max_chord_m: float | None = None
    environment: Environment | None = None
    nu: int = 10
    epsilon_m: float | None = None
    dialect: Dialect = Dialect.ARDUPILOT
    flyable: Flyable = PAPER
    #: how each run is uploaded: loitered arcs, pre-compensated points (None: every arc
    #: densified on the plan)
    encoder: Encoder | None = None
    #: the direction a takeoff at home climbs out (compass radians; None: toward the next
    #: waypoint)
    launch_heading_rad: float | None = None

    def __post_init__(self) -> None:
        for name, value, ok in (
                ("sensor_range", self.sensor_range_m, self.sensor_range_m >= 0.0),
                ("chord_tolerance", self.chord_tolerance_m, self.chord_tolerance_m > 0.0),
                ("capacity", self.capacity, self.capacity >= 2),
                ("acceptance_radius", self.acceptance_radius_m,
                 0 <= self.acceptance_radius_m <= 255)):
            if not (math.isfinite(value) and ok):
                raise InputError(f"out of range: {value!r}", source="settings", field=name)
        self.flyable.vehicle(self.airspeed_mps, self.max_load_factor)  # validates them


def _densifier(settings: SmoothingSettings):
    def points(pieces: Sequence[Piece], budget: int) -> list[tuple[Vec3, float]]:
        try:
            d = densify(pieces, settings.chord_tolerance_m, budget=budget,
                        max_chord_m=settings.max_chord_m)
        except ValueError as e:  # the capacity cannot hold the smoothed mission
            raise InputError(f"the smoothed mission does not fit: {e}",
                             field="--capacity") from None
        return [(p.point, p.s_m) for p in d.points]

    return points


def _planner(settings: SmoothingSettings):
    env = settings.environment
    if not env:
        return plan

    def avoiding(pts, vehicles, sensor_range_m, source="waypoints") -> Plan:
        return plan_avoiding(pts, vehicles, sensor_range_m, env, settings.nu, settings.epsilon_m,
                             source=source).plan

    return avoiding


def ground_floor(mission: Mission) -> GroundFloor | None:
    """The lowest a transition may go: home's altitude, or the mission's lowest point with a
    known height where that is lower (terrain-frame items have none)."""
    if not mission.items:
        return None
    home = Home.of(mission[0])
    zs = [home.to_local(it)[2] for it in mission.items[1:]
          if it.command < 95 and it.frame in GLOBAL_FRAMES - TERRAIN_FRAMES
          and (it.x, it.y) != (0, 0)]
    return GroundFloor(min([0.0, *zs]))


def environment_for(ms: MissionSet, settings: SmoothingSettings) -> Environment | None:
    """The settings' buildings and fences plus the mission set's own geofence and the ground
    (:func:`ground_floor`)."""
    env = settings.environment
    floor = ground_floor(ms.mission)
    if floor is None:
        return env
    fences = fences_from_mission(ms.fence, Home.of(ms.mission[0])) if ms.fence.items else []
    return (env or Environment()).with_fences(
        [*fences, floor], [*(fence_names(ms.fence) if fences else []),
                           f"the ground ({floor.z_m:.0f} m from home's altitude)"])


def smooth(ms: MissionSet, settings: SmoothingSettings) -> tuple[MissionSet, Smoothed]:
    """The smoothed mission set (fence and rally unchanged) and what was planned; the
    transitions also stay inside the set's own geofence."""
    for items in (ms.mission, ms.fence, ms.rally):
        refused = refusal(items, settings.dialect)
        if refused is not None:
            raise InputError(str(refused), field=f"{items.mission_type.name.lower()}"
                                                 f"[{refused.seq}]")
    settings = replace(settings, environment=environment_for(ms, settings))
    result = smooth_mission(ms.mission, settings.sensor_range_m, settings.max_load_factor,
                            settings.airspeed_mps, _densifier(settings), settings.capacity,
                            settings.acceptance_radius_m, _planner(settings),
                            kept_form(settings.dialect),
                            flyable=settings.flyable,
                            encoder=settings.encoder,
                            launch_heading_rad=settings.launch_heading_rad)
    return replace(ms, mission=result.mission), result


def smoothed_document(original: MissionSet, result: Smoothed) -> dict:
    """The JSON summary of a smoothing (the `sync --json` fields that need no vehicle)."""
    return {
        "original_items": len(original.mission),
        "smoothed_items": len(result.mission),
        "kinds": [tr.kind.value for sr in result.runs for tr in sr.plan.transitions],
        "runs": [{"items": [sr.run.nav[0], sr.run.nav[-1]],
                  "length_m": round(sr.plan.length_m, 3),
                  "flight_time_s": round(sr.plan.flight_time_s, 3)} for sr in result.runs],
        "waypoints": result.waypoints,
        "sharp": [{"index": seq, "reason": why} for seq, why in sorted(result.sharp.items())],
        "warnings": result.warnings,
        "path": [p.to_dict() for p in result.pieces()],
    }
