"""Mission → planning problems → smoothed mission (issue 4, item 2).

A mission is cut into *runs*: maximal stretches of consecutive ``NAV_WAYPOINT`` items in one
global, non-terrain frame, with the DO/CONDITION items between them riding along. Everything
else is kept exactly as it is and bounds the runs: home (item 0), takeoff, loiters, landings,
RTL, terrain-frame items, waypoints with a hold time, ``DO_JUMP`` (the vehicle turns back
there, not on to the next item), a waypoint repeated at the same place (no zero-length leg is
planned), the waypoint a ``DO_JUMP`` lands on (it is approached from two
places, so it ends one run and starts the next, unchanged), and ``DO_LAND_START`` with
everything after it.

Each run of three or more waypoints is planned in local ENU metres about home (pymap3d), and
its path densified into ``NAV_WAYPOINT`` items. The first and last waypoint of a run are kept
bit-identical; every waypoint in between is replaced, and gets a densified point exactly at the
path's closest approach to it (its *representative*).

What is planned is what is flown: every new item is given the values the target vehicle keeps
of it (a ``keep`` function from the caller, who knows the autopilot: ArduPilot stores altitudes
in whole centimetres, radii in whole metres), and the closest approach reported for each
replaced waypoint is measured from those kept items: the nearer of the two legs of the uploaded
path that meet at its representative.

DO/CONDITION commands keep their meaning. ArduPilot runs the DO items that follow a NAV item as
soon as that NAV item starts, i.e. when the previous NAV item is reached; so the items that
followed waypoint k are placed right after the first new NAV item past the representative of
waypoint k − 1: they still run when the vehicle passes waypoint k − 1. ``DO_JUMP`` targets are
renumbered (a replaced waypoint maps to its representative). ``DO_CHANGE_SPEED`` sets the
airspeed, and so the turn radius (Eq. 5), of the corners after it; a corner flown at two speeds
takes the larger radius.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import pymap3d

from companion.errors import InputError
from companion.geometry.pieces import Arc, Line, Piece, arc_between
from companion.geometry.vec import Vec3
from companion.mission.model import TERRAIN_FRAMES, Cmd, Frame, Mission, MissionItem
from companion.planning.combined import Plan, plan
from companion.planning.fences import Fence, fence_from_item
from companion.planning.transitions import Kind
from companion.planning.vehicle import Vehicle

#: A loop at a corner turning less than this is the mark of an already densified mission.
GENTLE_RAD = math.radians(30.0)

#: Frames whose altitude is above home (relative) and above mean sea level.
RELATIVE_FRAMES = frozenset({Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT})
AMSL_FRAMES = frozenset({Frame.GLOBAL, Frame.GLOBAL_INT})

#: A densifier: pieces of one run → the NAV points to upload after the run's first waypoint,
#: each with the arc length along the pieces where it lies, given the item budget.
Densifier = Callable[[Sequence[Piece], int], Sequence[tuple[Vec3, float]]]
#: What the vehicle keeps of an item, as the item to upload.
Keep = Callable[[MissionItem], MissionItem]


@dataclass(frozen=True, slots=True)
class Home:
    """Home as ArduPilot reports it in item 0: degrees and metres above mean sea level."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    @classmethod
    def of(cls, item: MissionItem) -> Home:
        return cls(item.x / 1e7, item.y / 1e7, item.z)

    def east_north(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """Metres east and north of home (on home's altitude)."""
        e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, self.alt_amsl_m, self.lat_deg,
                                       self.lon_deg, self.alt_amsl_m)
        return float(e), float(n)

    def to_local(self, item: MissionItem) -> Vec3:
        """ENU metres about home, z above home."""
        e, n = self.east_north(item.x / 1e7, item.y / 1e7)
        z = item.z if item.frame in RELATIVE_FRAMES else item.z - self.alt_amsl_m
        return (e, n, float(z))

    def to_global(self, p: Vec3, frame: int) -> tuple[int, int, float]:
        """(lat 1e-7°, lon 1e-7°, z in ``frame``) of the local point ``p``."""
        lat, lon, _ = pymap3d.enu2geodetic(p[0], p[1], 0.0, self.lat_deg, self.lon_deg,
                                           self.alt_amsl_m)
        z = p[2] if frame in RELATIVE_FRAMES else p[2] + self.alt_amsl_m
        return round(float(lat) * 1e7), round(float(lon) * 1e7), float(z)


@dataclass(frozen=True, slots=True)
class Run:
    """Consecutive NAV_WAYPOINTs to smooth: their original seqs, and for each the DO items
    that follow it (seqs) and the airspeed in force on the leg into it."""

    nav: tuple[int, ...]
    riders: tuple[tuple[int, ...], ...]
    leg_speed_mps: tuple[float, ...]
    frame: int


@dataclass(frozen=True, slots=True)
class SmoothedRun:
    """A run, its plan, and per replaced waypoint the closest approach (m) of the uploaded
    items to it; where its items went is in :attr:`Smoothed.seq_map`."""

    run: Run
    plan: Plan
    closest_m: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Smoothed:
    """The smoothed mission, where every original item went, and the plans behind it."""

    mission: Mission
    seq_map: dict[int, int]
    runs: tuple[SmoothedRun, ...]
    home: Home

    @property
    def waypoints(self) -> list[dict]:
        """Per smoothed corner: its original seq and the planned closest approach (m) of the
        items as the vehicle keeps them."""
        out = []
        for sr in self.runs:
            for seq, tr, closest in zip(sr.run.nav[1:-1], sr.plan.transitions, sr.closest_m,
                                        strict=True):
                out.append({"index": seq, "planned_closest_m": round(closest, 3),
                            "kind": tr.kind.value})
        return out

    def pieces(self) -> list[Piece]:
        return [p for sr in self.runs for p in sr.plan.path.pieces]

    @property
    def warnings(self) -> list[str]:
        """Runs that look densified already: loops at gentle corners between short legs are
        what the paper's selection (step 7(d)) gives a mission that was smoothed before."""
        out = []
        for sr in self.runs:
            gentle = [tr for tr in sr.plan.transitions
                      if tr.kind is Kind.LOOP and math.pi - tr.corner.beta_rad < GENTLE_RAD]
            if gentle:
                out.append(f"items {sr.run.nav[0]}–{sr.run.nav[-1]}: {len(gentle)} loop(s) at "
                           f"corners that turn less than {math.degrees(GENTLE_RAD):.0f}° between "
                           "short legs; this looks like a mission that was smoothed already "
                           "(plan the original instead)")
        return out


def mission_from_waypoints(waypoints: Sequence[Vec3], home: Home) -> Mission:
    """A mission of home and one NAV_WAYPOINT (relative altitude) per local waypoint."""
    items = [MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=round(home.lat_deg * 1e7),
                         y=round(home.lon_deg * 1e7), z=home.alt_amsl_m)]
    for w in waypoints:
        lat, lon, z = home.to_global(w, Frame.GLOBAL_RELATIVE_ALT_INT)
        items.append(MissionItem(0, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_WAYPOINT, x=lat,
                                 y=lon, z=z))
    return Mission.of(items)


def fences_from_mission(fence: Mission, home: Home) -> list[Fence]:
    """Geofences in local metres from a MAVLink fence list (5001–5004; a polygon is its
    ``param1`` consecutive vertex items). ArduPilot keeps fence altitudes in parameters, so
    these have no floor or ceiling."""
    out: list[Fence] = []
    items = fence.items
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in (Cmd.FENCE_POLYGON_VERTEX_INCLUSION, Cmd.FENCE_POLYGON_VERTEX_EXCLUSION):
            count = int(it.param1)
            group = items[i:i + count]
            if count < 3 or len(group) < count or any(g.command != it.command for g in group):
                raise InputError(f"polygon of {count} vertices is malformed",
                                 field=f"fence[{i}]")
            out.append(fence_from_item(it.command, [home.to_local(g)[:2] for g in group]))
            i += count
        elif it.command in (Cmd.FENCE_CIRCLE_INCLUSION, Cmd.FENCE_CIRCLE_EXCLUSION):
            out.append(fence_from_item(it.command, center=home.to_local(it)[:2],
                                       radius_m=float(it.param1)))
            i += 1
        else:
            i += 1  # e.g. a breach return point: not a boundary
    return out


def _is_plain_waypoint(item: MissionItem) -> bool:
    return (item.command == Cmd.NAV_WAYPOINT and item.frame in (RELATIVE_FRAMES | AMSL_FRAMES)
            and item.frame not in TERRAIN_FRAMES and item.param1 == 0.0)


def _same_place(a: MissionItem, b: MissionItem) -> bool:
    return (a.x, a.y, a.z) == (b.x, b.y, b.z)


def _changed_speed(item: MissionItem, speed: float) -> float:
    """DO_CHANGE_SPEED: param2 is the new speed (m/s), −1 or 0 for no change."""
    if item.command == Cmd.DO_CHANGE_SPEED and math.isfinite(item.param2) and item.param2 > 0:
        return float(item.param2)
    return speed


def find_runs(mission: Mission, airspeed_mps: float) -> list[Run]:
    """The runs of ``mission`` (see the module docstring), with ≥ 3 waypoints each."""
    runs: list[Run] = []
    nav: list[int] = []
    riders: list[list[int]] = []
    speeds: list[float] = []
    speed = airspeed_mps
    frame = -1

    def close() -> None:
        if len(nav) >= 3:
            runs.append(Run(tuple(nav), tuple(tuple(r) for r in riders), tuple(speeds), frame))
        nav.clear()
        riders.clear()
        speeds.clear()

    items = mission.items
    jump_targets = {int(it.param1) for it in items if it.command == Cmd.DO_JUMP}
    for item in items[1:]:
        if item.command == Cmd.DO_LAND_START:
            break
        if _is_plain_waypoint(item):
            if nav and (item.frame != frame or _same_place(items[nav[-1]], item)):
                close()  # a repeated point would be a zero-length leg: it starts a new run
            if nav and item.seq in jump_targets:  # approached from two places: keep it
                nav.append(item.seq)
                riders.append([])
                speeds.append(speed)
                close()
            frame = item.frame
            nav.append(item.seq)
            riders.append([])
            speeds.append(speed)
        elif item.command < 95 or item.command == Cmd.DO_JUMP:  # other NAV, or a jump: bound
            close()
            if item.command < 95:
                continue
        if item.command >= 95:
            speed = _changed_speed(item, speed)
            if nav and item.command != Cmd.DO_JUMP:
                riders[-1].append(item.seq)
                speeds[-1] = speed
    close()
    return runs


def _split(pieces: Sequence[Piece], cuts: Sequence[float]) -> list[Piece]:
    """``pieces`` with a joint at every arc length in ``cuts`` (sorted)."""
    out: list[Piece] = []
    s0 = 0.0
    k = 0
    for piece in pieces:
        s1 = s0 + piece.length
        rest = piece
        at = s0
        while k < len(cuts) and cuts[k] < s1 - 1e-9:
            cut = cuts[k] - at
            k += 1
            if cut <= 1e-9:
                continue
            point = rest.point_at(cut)
            if isinstance(rest, Line):
                out.append(Line(rest.start, point))
                rest = Line(point, rest.end)
            else:
                end = rest.end
                out.append(Arc(rest.center, rest.normal, rest.radius, rest.start,
                               cut / rest.radius))
                rest = arc_between(rest.center, rest.normal, rest.radius, point, end)
            at += cut
        out.append(rest)
        s0 = s1
    return out


def smooth_mission(mission: Mission, sensor_range_m: float, max_load_factor: float,
                   airspeed_mps: float, densifier: Densifier, capacity: int = 655,
                   acceptance_radius_m: int = 0,
                   planner: Callable[..., Plan] = plan, keep: Keep | None = None) -> Smoothed:
    """Smooth every run of ``mission`` (item 0 must be home) within ``capacity`` items.

    ``densifier(pieces, budget)`` turns a run's pieces (already cut at every waypoint's
    closest approach) into NAV points after the run's start, the last one at its end;
    ``acceptance_radius_m`` goes into param2 of every new point (0: the autopilot's WP_RADIUS);
    ``keep`` gives every new point the values the vehicle keeps (None: exactly as computed).
    """
    if len(mission) == 0:
        raise InputError("the mission is empty: item 0 must be home", field="mission")
    if not 0 <= acceptance_radius_m <= 255:
        raise InputError("must be a whole number of metres 0–255", field="acceptance_radius")
    home = Home.of(mission[0])
    runs = find_runs(mission, airspeed_mps)
    plans = []
    for r in runs:
        pts = [home.to_local(mission[s]) for s in r.nav]
        speeds = r.leg_speed_mps
        vehicles = [Vehicle(max(speeds[i], speeds[i + 1]), max_load_factor)
                    for i in range(1, len(pts) - 1)]
        plans.append(planner(pts, vehicles, sensor_range_m,
                             source=f"mission items {r.nav[0]}–{r.nav[-1]}"))
    absorbed = {s for r in runs for s in r.nav[1:]} | {
        s for r in runs for riders in r.riders for s in riders}
    kept = len(mission) - sum(len(r.nav) - 2 for r in runs)  # all but the replaced waypoints
    spare = capacity - kept
    if spare < 0:
        raise InputError(f"{kept} items to keep exceed the vehicle's capacity of {capacity}",
                         field="capacity")
    total_len = sum(p.length_m for p in plans) or 1.0
    by_start = {r.nav[0]: (r, p) for r, p in zip(runs, plans)}

    out: list[MissionItem] = []
    seq_map: dict[int, int] = {}
    smoothed: list[SmoothedRun] = []
    for item in mission.items:
        if item.seq in absorbed:
            continue
        seq_map[item.seq] = len(out)
        out.append(item)
        seq = item.seq
        while seq in by_start:  # a run, and the runs that start where it ends
            r, p = by_start[seq]
            budget = len(r.nav) - 1 + math.floor(spare * p.length_m / total_len)
            smoothed.append(_emit_run(r, p, mission, home, densifier, budget,
                                      acceptance_radius_m, out, seq_map, keep))
            seq = r.nav[-1]
    items = [_retarget(it, seq_map) for it in Mission.of(out, mission.mission_type).items]
    if len(items) > capacity:
        raise InputError(f"the smoothed mission needs {len(items)} items, more than the "
                         f"capacity of {capacity}", field="capacity")
    return Smoothed(Mission(tuple(items), mission.mission_type), seq_map, tuple(smoothed), home)


def _retarget(item: MissionItem, seq_map: dict[int, int]) -> MissionItem:
    if item.command != Cmd.DO_JUMP:
        return item
    target = int(item.param1)
    if target not in seq_map:
        raise InputError(f"DO_JUMP item {item.seq} targets item {target}, which does not exist",
                         field=f"mission[{item.seq}].param1")
    return replace(item, param1=float(seq_map[target]))


def _emit_run(r: Run, p: Plan, mission: Mission, home: Home, densifier: Densifier, budget: int,
              acceptance_radius_m: int, out: list[MissionItem],
              seq_map: dict[int, int], keep: Keep | None) -> SmoothedRun:
    """Append the run after its first waypoint (already in ``out`` at ``seq_map[r.nav[0]]``)
    and record new seqs.

    Points P0 (the kept first waypoint), P1 … Pm (Pm the kept last waypoint); waypoint k
    stands at P[rep[k]], the point at its closest approach. The riders of waypoint k ran when
    NAV k started, i.e. when waypoint k − 1 was reached: they follow P[rep[k − 1] + 1].
    """
    path = p.path
    closest_s = [p.corner_s_m(i) for i in range(len(p.transitions))]
    points = list(densifier(_split(path.pieces, closest_s), budget))
    along = [s for _, s in points]
    rep = [0] + [1 + _nearest(along, c) for c in closest_s] + [len(points)]
    followers: dict[int, list[int]] = {}
    for k in range(1, len(r.nav)):  # (never past the run's last item, so none is dropped)
        followers.setdefault(min(rep[k - 1] + 1, len(points)), []).extend(r.riders[k])
    template = mission[r.nav[0]]
    new_seq = [seq_map[r.nav[0]]]

    def place(riders: Sequence[int]) -> None:
        for s in riders:
            seq_map[s] = len(out)
            out.append(mission[s])

    place(r.riders[0])
    for j, (pt, _) in enumerate(points, start=1):
        if j == len(points):
            item = mission[r.nav[-1]]
        else:
            lat, lon, z = home.to_global(pt, r.frame)
            item = replace(template, current=0, param1=0.0, param2=float(acceptance_radius_m),
                           param3=0.0, param4=0.0, x=lat, y=lon, z=z)
            if keep is not None:
                item = keep(item)
        new_seq.append(len(out))
        out.append(item)
        place(followers.get(j, ()))
    for k, seq in enumerate(r.nav[1:], start=1):
        seq_map[seq] = new_seq[rep[k]]
    nav = [home.to_local(out[s]) for s in new_seq]  # the run as uploaded
    closest = tuple(_closest_leg_m(home.to_local(mission[seq]), nav, rep[k])
                    for k, seq in enumerate(r.nav[1:-1], start=1))
    return SmoothedRun(r, p, closest)


def _closest_leg_m(w: Vec3, nav: Sequence[Vec3], j: int) -> float:
    """Distance from ``w`` to the legs of the polyline ``nav`` that meet at point ``j``."""
    return min(Line(nav[i], nav[i + 1]).closest(w).distance for i in (j - 1, j)
               if 0 <= i < len(nav) - 1)


def _nearest(sorted_s: Sequence[float], s: float) -> int:
    """Index of the value of ``sorted_s`` nearest to ``s``."""
    j = bisect.bisect_left(sorted_s, s)
    if j == len(sorted_s) or (j > 0 and s - sorted_s[j - 1] <= sorted_s[j] - s):
        return j - 1
    return j
