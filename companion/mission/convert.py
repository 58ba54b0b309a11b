"""Mission → planning problems → smoothed mission (issue 4 item 2, issue 10 items 2–3).

NAV items are joined by legs. Kept NAV items are fixed points (bit-identical, in order):
takeoff, loiters, landings, terrain-frame items, items without a fixed place (RTL, NAV_DELAY),
other NAV commands, waypoints with a hold time, DO_JUMP targets, the first NAV after
DO_LAND_START, the waypoint before a DO_JUMP, and both ends of a leg with a CONDITION_DISTANCE.
Every other ``NAV_WAYPOINT`` in a global frame with a leg in and a leg out is replaced: runs go
from a kept item over the replaced waypoints to the next kept item, planned in the exact local
ENU metres about home (:mod:`companion.geometry.geodesy`) and densified into ``NAV_WAYPOINT``
items. Each kept end counts with its own semantics: a takeoff is left where its climb ends, at
its altitude; a loiter is entered and left on the tangent of its circle
toward the neighbouring waypoint; a landing is reached on the straight approach from the last
new point. :data:`SHARP_REASONS` says why each corner that is not smoothed stays sharp
(docs/smoothing-rules.md). Each replaced waypoint gets a densified point exactly at the path's
closest approach to it (its *representative*).

DO/CONDITION commands keep their meaning. AP_Mission starts the DO items that follow a NAV item
once that NAV item is complete (reached), so the items that followed a replaced waypoint are
placed right after its representative: they run where the vehicle passes it. DO items after a
kept item stay right after it; DO_LAND_START stays right before the landing sequence's first
NAV. ``DO_JUMP`` targets are renumbered. ``DO_CHANGE_SPEED`` sets the airspeed, and so the turn
radius (Eq. 5), of the legs after the NAV item it follows (and of a whole DO_JUMP loop flown
again at the speed in force at the jump); a corner flown at two speeds takes the larger radius.

What is planned is what is flown: every new item is given the values the target vehicle keeps
of it (a ``keep`` function from the caller, who knows the autopilot: ArduPilot stores altitudes
in whole centimetres, radii in whole metres), and the closest approach reported for each
replaced waypoint is measured from those kept items: the nearer of the two legs of the uploaded
path that meet at its representative.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from companion.errors import InfeasibleError, InputError
from companion.geometry.geodesy import LocalFrame
from companion.geometry.pieces import Arc, Line, Piece, arc_between
from companion.geometry.vec import Vec3, axpy
from companion.mission.model import (
    TERRAIN_FRAMES,
    Cmd,
    Frame,
    Mission,
    MissionItem,
    is_nav_command,
)
from companion.mission.problem import MAX_AIRSPEED_MPS
from companion.planning.atmosphere import eas2tas
from companion.planning.avoidance import BlockedLegError
from companion.planning.combined import Plan, plan
from companion.planning.encoding import (
    Encoding,
    Entry,
    Loiter,
    LoiterSpan,
    Waypoint,
    encode,
    with_extra,
)
from companion.planning.fences import Fence, fence_from_item
from companion.planning.transitions import Kind
from companion.planning.vehicle import PAPER, Flyable

#: The radius of a loiter that gives none: ArduPlane's default WP_LOITER_RAD (autopilot-facts).
LOITER_RADIUS_M = 60.0

#: NAV items closer than this are at the same place: no leg between them is planned.
SAME_PLACE_M = 0.5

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
#: How a run's plan is uploaded: loitered arcs, pre-compensated stretches
#: (:class:`companion.planning.encoding.Encoding`).
Encoder = Callable[[Plan], Encoding]


@dataclass(frozen=True, slots=True)
class Home:
    """Home as ArduPilot reports it in item 0: degrees and metres above mean sea level. Local
    metres are the exact ENU frame at home (:mod:`companion.geometry.geodesy`), up included."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    @classmethod
    def of(cls, item: MissionItem) -> Home:
        return cls(item.x / 1e7, item.y / 1e7, item.z)

    @property
    def frame(self) -> LocalFrame:
        return LocalFrame(self.lat_deg, self.lon_deg, self.alt_amsl_m)

    def amsl_m(self, z: float, frame: int) -> float:
        """The altitude above mean sea level of ``z`` given in ``frame`` (relative or AMSL)."""
        return float(z) + self.alt_amsl_m if frame in RELATIVE_FRAMES else float(z)

    def to_local(self, item: MissionItem) -> Vec3:
        """ENU metres about home of a global-frame item (relative or AMSL altitude)."""
        return self.frame.to_local(item.x / 1e7, item.y / 1e7, self.amsl_m(item.z, item.frame))

    def east_north(self, item: MissionItem) -> tuple[float, float]:
        """East and north metres of an item's place at home's altitude (fence vertices: a
        boundary, whatever altitude the item gives)."""
        e, n, _ = self.frame.to_local(item.x / 1e7, item.y / 1e7, self.alt_amsl_m)
        return e, n

    def to_global(self, p: Vec3, frame: int) -> tuple[int, int, float]:
        """(lat 1e-7°, lon 1e-7°, z in ``frame``) of the local point ``p``."""
        lat, lon, alt = self.frame.to_geodetic(p)
        z = alt - self.alt_amsl_m if frame in RELATIVE_FRAMES else alt
        return round(lat * 1e7), round(lon * 1e7), z


@dataclass(frozen=True, slots=True)
class Run:
    """A stretch to smooth: ``nav`` the seqs of its NAV items (a kept start, the waypoints that
    are replaced, a kept end), ``points`` where the path starts, passes each waypoint, and ends
    (local metres; a loiter's tangent point, a takeoff's end), for each NAV the DO items that
    follow it (replaced waypoints only) and the airspeed in force on the leg into it."""

    nav: tuple[int, ...]
    points: tuple[Vec3, ...]
    riders: tuple[tuple[int, ...], ...]
    leg_speed_mps: tuple[float, ...]


def _cut(run: Run, k: int) -> tuple[Run, Run]:
    """``run`` cut at its k-th NAV item, which ends the first part and starts the second as a
    kept item (its DO items stay with it)."""
    riders = (*run.riders[:k], ())
    return (Run(run.nav[:k + 1], run.points[:k + 1], riders, run.leg_speed_mps[:k + 1]),
            Run(run.nav[k:], run.points[k:], ((), *run.riders[k + 1:]), run.leg_speed_mps[k:]))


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
    sharp: dict[int, str]  #: NAV items not smoothed → key of SHARP_REASONS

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
    ``param1`` consecutive vertex items), each vertex taken at home's altitude. ArduPilot keeps
    fence altitudes in parameters, so these have no floor or ceiling."""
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
            try:
                out.append(fence_from_item(it.command, [home.east_north(g) for g in group]))
            except ValueError as e:  # e.g. every vertex the same point
                raise InputError(str(e), field=f"fence[{i}]") from None
            i += count
        elif it.command in (Cmd.FENCE_CIRCLE_INCLUSION, Cmd.FENCE_CIRCLE_EXCLUSION):
            out.append(fence_from_item(it.command, center=home.east_north(it),
                                       radius_m=float(it.param1)))
            i += 1
        else:
            i += 1  # e.g. a breach return point: not a boundary
    return out


#: Why a corner is kept sharp: the reasons ``Smoothed.sharp`` gives, one per NAV item that is not
#: smoothed (docs/smoothing-rules.md explains each; tests/test_real_missions.py holds both).
SHARP_REASONS = {
    "takeoff": "kept item: a takeoff ends at its altitude on the launch course, wherever that is",
    "loiter": "kept item: the loiter circle is the turn (entered and left on its tangents)",
    "landing": "kept item: the landing point; the approach leg into it is flown straight",
    "hold": "kept item: a waypoint with a hold time is flown to and held",
    "jump target": "kept item: a DO_JUMP lands on it, so it is approached from two places",
    "landing sequence": "kept item: the first NAV after DO_LAND_START, where an RTL or abort "
                        "joins the landing from wherever the vehicle is",
    "terrain": "kept item: its altitude follows the terrain, which the planner does not know",
    "no position": "kept item: a NAV command without a fixed place (RTL, NAV_DELAY, a local or "
                   "mission frame, latitude and longitude 0)",
    "other nav": "kept item: a NAV command flown its own way (spline, VTOL, ...), passed "
                 "through as a fixed point",
    "start": "the first NAV item of the mission with no takeoff before it: the vehicle comes "
             "to it from wherever it is when AUTO starts",
    "end": "the last NAV item: there is no leg out of it",
    "jump": "a DO_JUMP follows it: the vehicle leaves it for two places (the jump target, "
            "then the item after the jump)",
    "condition distance": "a CONDITION_DISTANCE measures the distance to the next NAV item, "
                          "so the leg after it stays one leg",
    "land start": "DO items between DO_LAND_START and the landing sequence's first NAV: they "
                  "must stay right before it, and run when this item is reached",
    "unlimited loiter": "after a LOITER_UNLIM, which is never left in AUTO",
    "after landing": "after a landing: the flight has ended",
    "same place": "the NAV item next to it is at the same place: a zero-length leg has no "
                  "direction",
    "no leg": "its neighbour NAV item has no fixed place, so the leg between them has no "
              "direction",
    "no clear transition": "every transition the planner may fly here meets the ground, a "
                           "fence or a building (a loop in the steep plane of a near-reversal, "
                           "say): the vehicle turns there its own way",
}

_LOITERS = frozenset({Cmd.NAV_LOITER_UNLIM, Cmd.NAV_LOITER_TURNS, Cmd.NAV_LOITER_TIME,
                      Cmd.NAV_LOITER_TO_ALT})


@dataclass(frozen=True, slots=True)
class _Nav:
    """A NAV item: where it is (None: no fixed place), and why it is kept (None: a plain
    waypoint, replaced when it has a leg in and a leg out)."""

    item: MissionItem
    at: Vec3 | None
    keep: str | None


def _nav(item: MissionItem, home: Home, jump_targets: set[int], after_land_start: bool) -> _Nav:
    global_frame = item.frame in RELATIVE_FRAMES | AMSL_FRAMES
    located = global_frame and (item.x, item.y) != (0, 0)
    if item.command == Cmd.NAV_TAKEOFF and global_frame:  # no place given: the launch point
        at = home.to_local(item if located else replace(item, x=round(home.lat_deg * 1e7),
                                                         y=round(home.lon_deg * 1e7)))
        return _Nav(item, at, "takeoff")
    at = home.to_local(item) if located else None
    if item.frame in TERRAIN_FRAMES:
        return _Nav(item, None, "terrain")
    if at is None:
        return _Nav(item, None, "no position")
    reasons = ((item.command in _LOITERS, "loiter"), (item.command == Cmd.NAV_LAND, "landing"),
               (item.command != Cmd.NAV_WAYPOINT, "other nav"),
               (item.param1 != 0.0, "hold"), (item.seq in jump_targets, "jump target"),
               (after_land_start, "landing sequence"))
    return _Nav(item, at, next((why for cond, why in reasons if cond), None))


def _kept_for_gap(gap: Sequence[MissionItem]) -> str | None:
    """Why the NAV item before the non-NAV items ``gap`` is kept (None: it need not be)."""
    commands = [it.command for it in gap]
    if Cmd.DO_JUMP in commands:
        return "jump"
    if Cmd.CONDITION_DISTANCE in commands:
        return "condition distance"
    if Cmd.DO_LAND_START in commands and commands[-1] != Cmd.DO_LAND_START:
        return "land start"
    return None


def _broken(a: _Nav, b: _Nav) -> str | None:
    """Why the leg from NAV ``a`` to the next NAV ``b`` cannot be planned (None: it can)."""
    if a.item.command == Cmd.NAV_LOITER_UNLIM:
        return "unlimited loiter"
    if a.item.command == Cmd.NAV_LAND:
        return "after landing"
    if a.at is None or b.at is None:
        return "no leg"
    if math.dist(a.at, b.at) < SAME_PLACE_M:
        return "same place"
    return None


def _loiter_radius(item: MissionItem, default_m: float) -> float:
    """Signed loiter radius (m, negative counter-clockwise): param2 of LOITER_TO_ALT, param3 of
    the others; 0 is the vehicle's WP_LOITER_RAD (``default_m``)."""
    r = item.param2 if item.command == Cmd.NAV_LOITER_TO_ALT else item.param3
    return float(r) if math.isfinite(r) and r != 0.0 else default_m


def _tangent(center: Vec3, radius_m: float, outside: Vec3, entering: bool) -> Vec3:
    """The point of the loiter circle (``radius_m`` signed, at the centre's height) where a
    straight line from ``outside`` joins it (``entering``) or, flown the other way, leaves it
    toward ``outside``, on the circle's direction of travel; the centre if ``outside`` is in."""
    dx, dy = center[0] - outside[0], center[1] - outside[1]
    d = math.hypot(dx, dy)
    r = abs(radius_m)
    if d <= r:
        return center
    clockwise = radius_m > 0
    turn = math.asin(r / d) * (1.0 if clockwise == entering else -1.0)
    length = math.sqrt(d * d - r * r)
    c, s = math.cos(turn), math.sin(turn)
    ux, uy = dx / d, dy / d
    return (outside[0] + length * (c * ux - s * uy), outside[1] + length * (s * ux + c * uy),
            center[2])


def _climb_out(launch: Vec3, toward: Vec3, pitch_deg: float,
               heading_rad: float | None = None) -> Vec3:
    """Where a takeoff that gives no place ends: launched from home along ``heading_rad``
    (compass radians; the vehicle's launch heading when known) or else toward the next
    waypoint, at its altitude after climbing at its minimum pitch (param1; 15° when 0), at most
    half the way to the next waypoint."""
    dx, dy = toward[0] - launch[0], toward[1] - launch[1]
    d = math.hypot(dx, dy)
    pitch = math.radians(pitch_deg) if 0.0 < pitch_deg < 90.0 else math.radians(15.0)
    climb_m = min(max(launch[2], 0.0) / math.tan(pitch), d / 2.0)
    if d == 0.0:
        return launch
    ux, uy = (dx / d, dy / d) if heading_rad is None else \
        (math.sin(heading_rad), math.cos(heading_rad))
    return (launch[0] + ux * climb_m, launch[1] + uy * climb_m, launch[2])


def takeoff_at_home(mission: Mission) -> bool:
    """Whether ``mission`` (item 0 is home) has a takeoff that gives no place (``NAV_TAKEOFF``
    at latitude and longitude 0: ArduPlane climbs out from where it launches): its climb-out,
    and so the path to the first corner, is planned along the launch heading
    (:func:`_climb_out`), which a vehicle turned on the ground changes."""
    return any(it.command == Cmd.NAV_TAKEOFF and (it.x, it.y) == (0, 0)
               for it in mission.items[1:])


def _leg_speeds(items: Sequence[MissionItem], airspeed_mps: float) -> dict[int, float]:
    """The airspeed on the leg into each NAV item. A DO_CHANGE_SPEED runs when the NAV item
    before it is reached, so it sets the legs after that item; inside a DO_JUMP loop the legs
    may also be flown at the speed in force at the jump (a later pass): the larger counts."""
    speed = airspeed_mps
    out: dict[int, float] = {}
    for it in items[1:]:
        if is_nav_command(it.command):
            out[it.seq] = speed
        elif it.command == Cmd.DO_JUMP:
            for seq in out:
                if int(it.param1) <= seq:
                    out[seq] = max(out[seq], speed)
        speed = _changed_speed(it, speed)
    return out


def _changed_speed(item: MissionItem, speed: float) -> float:
    """DO_CHANGE_SPEED: param2 is the new speed (m/s), −1 or 0 for no change; more than
    :data:`MAX_AIRSPEED_MPS` is an InputError (no fixed-wing MAV flies it)."""
    if item.command == Cmd.DO_CHANGE_SPEED and math.isfinite(item.param2) and item.param2 > 0:
        if item.param2 > MAX_AIRSPEED_MPS:
            raise InputError(f"DO_CHANGE_SPEED to {item.param2:g} m/s: more than "
                             f"{MAX_AIRSPEED_MPS:g} m/s", field=f"mission[{item.seq}].param2")
        return float(item.param2)
    return speed


def analyse(mission: Mission, airspeed_mps: float,
            loiter_radius_m: float = LOITER_RADIUS_M, launch_heading_rad: float | None = None
            ) -> tuple[list[Run], dict[int, str]]:
    """The runs of ``mission`` (item 0 is home) and, for every NAV item that is not replaced,
    the key in :data:`SHARP_REASONS` of why its corner is kept sharp; a takeoff at home climbs
    out along ``launch_heading_rad`` when it is known (:func:`_climb_out`).

    NAV items are joined by legs; a leg breaks where :func:`_broken` says. Along each stretch
    of unbroken legs every plain waypoint with a leg in and a leg out is replaced; kept items
    (:func:`_nav`, :func:`_kept_for_gap`) and the waypoints at a stretch's ends are the fixed
    points between runs.
    """
    items = mission.items
    home = Home.of(items[0])
    jump_targets = {int(it.param1) for it in items if it.command == Cmd.DO_JUMP}
    navs: list[_Nav] = []
    gaps: list[list[MissionItem]] = []  # the non-NAV items after each NAV
    land_start = False
    for it in items[1:]:
        if is_nav_command(it.command):
            navs.append(_nav(it, home, jump_targets, land_start))
            gaps.append([])
            land_start = False
        else:
            land_start = land_start or it.command == Cmd.DO_LAND_START
            if gaps:
                gaps[-1].append(it)
    for k, gap in enumerate(gaps):
        why = _kept_for_gap(gap)
        for m in ((k, k + 1) if why == "condition distance" else (k,)) if why else ():
            if m < len(navs) and navs[m].keep is None:
                navs[m] = replace(navs[m], keep=why)
    breaks = [_broken(a, b) for a, b in zip(navs, navs[1:])]
    speeds = _leg_speeds(items, airspeed_mps)
    sharp: dict[int, str] = {}
    runs: list[Run] = []
    i = 0
    while i < len(navs):  # one stretch of unbroken legs: navs[i..j]
        j = i
        while j < len(breaks) and breaks[j] is None:
            j += 1
        for k in range(i, j + 1):
            n = navs[k]
            if n.keep is not None:
                sharp[n.item.seq] = n.keep
            elif k == i:
                sharp[n.item.seq] = breaks[k - 1] if k > 0 else "start"
            elif k == j:
                sharp[n.item.seq] = breaks[k] if k < len(breaks) else "end"
        fixed = [k for k in range(i, j + 1) if navs[k].item.seq in sharp]
        for a, b in zip(fixed, fixed[1:]):
            if b - a >= 2:
                runs.append(_run(navs[a:b + 1], gaps[a:b + 1], speeds, loiter_radius_m,
                                 launch_heading_rad))
        i = j + 1
    return runs, sharp


def _run(navs: Sequence[_Nav], gaps: Sequence[Sequence[MissionItem]], speeds: dict[int, float],
         loiter_radius_m: float, launch_heading_rad: float | None = None) -> Run:
    """A run from kept ``navs[0]`` over replaced waypoints to kept ``navs[-1]``; a loiter at
    either end is left or entered on its tangent toward the neighbouring waypoint, a takeoff
    that gives no place is left where its climb ends (:func:`_climb_out`)."""
    pts = [n.at for n in navs]
    assert all(p is not None for p in pts)
    points: list[Vec3] = [p for p in pts if p is not None]
    for end, neighbour, entering in ((0, 1, False), (-1, -2, True)):
        it = navs[end].item
        if it.command in _LOITERS:
            points[end] = _tangent(points[end], _loiter_radius(it, loiter_radius_m),
                                   points[neighbour], entering)
        elif it.command == Cmd.NAV_TAKEOFF and (it.x, it.y) == (0, 0):
            points[end] = _climb_out(points[end], points[neighbour], it.param1,
                                     launch_heading_rad)
    riders = [()] + [tuple(g.seq for g in gap if g.command != Cmd.DO_LAND_START)
                     for gap in gaps[1:-1]] + [()]
    return Run(tuple(n.item.seq for n in navs), tuple(points), tuple(riders),
               tuple(speeds[n.item.seq] for n in navs))


def find_runs(mission: Mission, airspeed_mps: float) -> list[Run]:
    """The runs of ``mission`` (see :func:`analyse`)."""
    return analyse(mission, airspeed_mps)[0]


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
                   planner: Callable[..., Plan] = plan, keep: Keep | None = None,
                   loiter_radius_m: float = LOITER_RADIUS_M,
                   flyable: Flyable = PAPER,
                   encoder: Encoder | None = None,
                   launch_heading_rad: float | None = None) -> Smoothed:
    """Smooth every run of ``mission`` (item 0 must be home) within ``capacity`` items.

    ``densifier(pieces, budget)`` turns a run's pieces (already cut at every waypoint's
    closest approach) into NAV points after the run's start, the last one at its end;
    ``acceptance_radius_m`` goes into param2 of every new point (0: the autopilot's WP_RADIUS);
    ``loiter_radius_m`` is the radius of loiters that give none (the vehicle's WP_LOITER_RAD).
    ``keep`` gives every new point the values the vehicle keeps (None: exactly as computed).
    ``flyable`` is what each γ is shaped for (:class:`~companion.planning.vehicle.Flyable`;
    :data:`~companion.planning.vehicle.PAPER`: the paper's γ). ``encoder`` picks
    the arcs of each run's plan to upload as NAV_LOITER_TURNS and the stretches whose points
    are pre-compensated (:mod:`companion.planning.encoding`; None: every arc densified on the
    plan). ``launch_heading_rad``: where a takeoff at home climbs out (None: toward the next
    waypoint).
    """
    if len(mission) == 0:
        raise InputError("the mission is empty: item 0 must be home", field="mission")
    if not 0 <= acceptance_radius_m <= 255:
        raise InputError("must be a whole number of metres 0–255", field="acceptance_radius")
    home = Home.of(mission[0])
    runs, sharp = analyse(mission, airspeed_mps, loiter_radius_m, launch_heading_rad)
    plans = []
    todo = list(runs)
    runs = []
    while todo:
        r = todo.pop(0)
        speeds = r.leg_speed_mps
        vehicles = [flyable.vehicle(max(speeds[i], speeds[i + 1]), max_load_factor)
                    for i in range(1, len(r.points) - 1)]
        try:
            plans.append(planner(list(r.points), vehicles, sensor_range_m,
                                 source=f"mission items {r.nav[0]}–{r.nav[-1]}"))
        except BlockedLegError as e:
            raise e.in_mission(r.nav) from None
        except InfeasibleError as e:
            if e.corner is None:
                raise
            # that corner stays sharp; the stretches on either side are smoothed on their own
            sharp[r.nav[e.corner]] = "no clear transition"
            todo[:0] = [part for part in _cut(r, e.corner) if len(part.nav) >= 3]
            continue
        runs.append(r)
    replaced = {s: r for r in runs for s in r.nav[1:-1]}
    absorbed = set(replaced) | {s for r in runs for riders in r.riders for s in riders}
    kept = len(mission) - len(replaced)
    spare = capacity - kept - len(replaced)  # beyond one new point per replaced waypoint
    if spare < 0:
        raise InputError(f"{kept} items to keep and a point for each of {len(replaced)} "
                         f"smoothed corners exceed the vehicle's capacity of {capacity}",
                         field="--capacity")
    total_len = sum(p.length_m for p in plans) or 1.0
    by_start = {r.nav[1]: (r, p) for r, p in zip(runs, plans)}

    encodings = {start: encoder(p) if encoder is not None else Encoding()
                 for start, (_, p) in by_start.items()}
    done = _emit(mission, home, densifier, by_start, encodings, spare, total_len,
                 acceptance_radius_m, keep, absorbed)
    if len(done[0]) > capacity and encoder is not None:
        # the encoder's extra points do not fit: every arc densified on the plan does
        done = _emit(mission, home, densifier, by_start, dict.fromkeys(by_start, Encoding()),
                     spare, total_len, acceptance_radius_m, keep, absorbed)
    items, seq_map, smoothed = done
    if len(items) > capacity:
        raise InputError(f"the smoothed mission needs {len(items)} items, more than the "
                         f"capacity of {capacity}", field="--capacity")
    return Smoothed(Mission(tuple(items), mission.mission_type), seq_map, tuple(smoothed), home,
                    sharp)


def _emit(mission: Mission, home: Home, densifier: Densifier,
          by_start: dict[int, tuple[Run, Plan]], encodings: dict[int, Encoding], spare: int,
          total_len: float, acceptance_radius_m: int, keep: Keep | None, absorbed: set[int]
          ) -> tuple[list[MissionItem], dict[int, int], list[SmoothedRun]]:
    """The smoothed mission's items, where every original item went, and the runs emitted."""
    out: list[MissionItem] = []
    seq_map: dict[int, int] = {}
    smoothed: list[SmoothedRun] = []
    for item in mission.items:
        if item.seq in by_start:  # a run's new points go where its first waypoint was
            r, p = by_start[item.seq]
            budget = len(r.nav) - 1 + math.floor(spare * p.length_m / total_len)
            smoothed.append(_emit_run(r, p, mission, home, densifier, budget,
                                      acceptance_radius_m, out, seq_map, keep,
                                      encodings[item.seq]))
        if item.seq in absorbed:
            continue
        seq_map[item.seq] = len(out)
        out.append(item)
    items = [_retarget(it, seq_map) for it in Mission.of(out, mission.mission_type).items]
    return items, seq_map, smoothed


def _retarget(item: MissionItem, seq_map: dict[int, int]) -> MissionItem:
    if item.command != Cmd.DO_JUMP:
        return item
    target = int(item.param1)
    if target not in seq_map:
        raise InputError(f"DO_JUMP item {item.seq} targets item {target}, which does not exist",
                         field=f"mission[{item.seq}].param1")
    return replace(item, param1=float(seq_map[target]))


def _emit_run(r: Run, p: Plan, mission: Mission, home: Home, densifier: Densifier, budget: int,
              acceptance_radius_m: int, out: list[MissionItem], seq_map: dict[int, int],
              keep: Keep | None, encoding: Encoding) -> SmoothedRun:
    """Append the run's new items (its kept ends are the mission's own items), record where
    its waypoints and their DO items went, and measure each waypoint's closest approach on the
    uploaded items.

    The densified points P1 … Pm end at the run's end (not written: the kept item stands there);
    the loitered arcs of ``encoding`` replace their points by a roll-in waypoint and a
    NAV_LOITER_TURNS (:func:`companion.planning.encoding.encode`), and its pre-compensated
    stretches move their points sideways. Waypoint k stands at the entry of its closest
    approach (the loiter, when that lies on a loitered arc). Its closest approach is measured
    on the uploaded items, except where they are pre-compensated: there the plan's (the items
    are placed so that the flight makes it). Its DO items ran when it was
    reached (AP_Mission starts the DO items after a NAV item once that item is complete), so
    they follow that entry and run when the vehicle passes waypoint k (or ends that loiter).
    """
    closest_s = [p.corner_s_m(i) for i in range(len(p.transitions))]
    points = with_extra(list(densifier(_split(p.path.pieces, closest_s), budget))[:-1],
                        encoding.sample_s, p.path.point_at)

    def target_of(span: LoiterSpan) -> Vec3 | None:
        return next((r.points[k + 1] for k, c in enumerate(closest_s)
                     if span.s_m - 1e-6 <= c <= span.end_s_m + 1e-6), None)

    entries = [_offset(e, p, encoding) for e in
               encode(points, encoding.spans, encoding.lead_m,
                      lambda c: eas2tas(home.alt_amsl_m + c[2]), target_of)]
    rep = [_representative(entries, c) for c in closest_s]  # of waypoints nav[1:-1]
    riders: dict[int, list[int]] = {}
    standing: dict[int, list[int]] = {}  # entry index → the waypoints it stands for
    for k, j in enumerate(rep, start=1):
        riders.setdefault(j, []).extend(r.riders[k])
        standing.setdefault(j, []).append(r.nav[k])
    waypoints = [mission[s] for s in r.nav[1:-1]]
    uploaded: list[Vec3] = []  # each entry as the vehicle keeps it (a loiter: its centre)
    for j, e in enumerate(entries):
        template = waypoints[min(bisect.bisect_left(rep, j), len(rep) - 1)]
        at = e.center if isinstance(e, Loiter) else e.point
        lat, lon, z = home.to_global(at, template.frame)
        if isinstance(e, Loiter):
            p1, p2, p3, p4 = e.params
            item = replace(template, command=Cmd.NAV_LOITER_TURNS, current=0, param1=p1,
                           param2=p2, param3=p3, param4=p4, x=lat, y=lon, z=z)
        else:
            accept = acceptance_radius_m if e.acceptance_m is None else e.acceptance_m
            item = replace(template, current=0, param1=0.0, param2=float(accept),
                           param3=0.0, param4=0.0, x=lat, y=lon, z=z)
        if keep is not None:
            item = keep(item)
        uploaded.append(home.to_local(item))
        for seq in standing.get(j, ()):
            seq_map[seq] = len(out)
        out.append(item)
        for s in riders.get(j, ()):
            seq_map[s] = len(out)
            out.append(mission[s])
    # the run as flown, from its start to its end: a loiter's vertex is where it is left
    nav = [r.points[0], *(e.span.arc.end if isinstance(e, Loiter) else at
                          for e, at in zip(entries, uploaded)), r.points[-1]]
    closest = tuple(p.transitions[k - 1].closest_m if encoding.covers(closest_s[k - 1])
                    else _closest_on_loiter_m(r.points[k], entries[rep[k - 1]],
                                              uploaded[rep[k - 1]], home)
                    if isinstance(entries[rep[k - 1]], Loiter)
                    else _closest_leg_m(r.points[k], nav, rep[k - 1] + 1)
                    for k in range(1, len(r.nav) - 1))
    return SmoothedRun(r, p, closest)


def _offset(e: Entry, p: Plan, encoding: Encoding) -> Entry:
    """A densified point moved sideways by the encoding's offset at its arc length."""
    if not isinstance(e, Waypoint) or e.acceptance_m is not None:
        return e
    off = encoding.offset_at(e.s_m)
    if off == 0.0:
        return e
    t = p.path.tangent_at(e.s_m)
    h = math.hypot(t[0], t[1])
    if h == 0.0:
        return e
    left = (-t[1] / h, t[0] / h, 0.0)
    return replace(e, point=axpy(off, left, e.point))


def _representative(entries: Sequence[Entry], s: float) -> int:
    """The entry that stands for the waypoint whose closest approach is ``s`` along the path:
    the loiter whose arc holds it, else the waypoint nearest to it."""
    for j, e in enumerate(entries):
        if isinstance(e, Loiter) and e.span.s_m - 1e-6 <= s <= e.span.end_s_m + 1e-6:
            return j
    plain = [(j, e.s_m) for j, e in enumerate(entries) if isinstance(e, Waypoint)]
    k = _nearest([sm for _, sm in plain], s)
    return plain[k][0]


def _closest_on_loiter_m(w: Vec3, loiter: Loiter, center: Vec3, home: Home) -> float:
    """Distance from ``w`` to the circle the loiter flies: about its centre as kept, at its
    whole-metre radius scaled back by EAS2TAS² at its altitude."""
    flown = loiter.radius_m * eas2tas(home.alt_amsl_m + center[2]) ** 2
    horizontal = math.hypot(w[0] - center[0], w[1] - center[1]) - flown
    return math.hypot(horizontal, w[2] - center[2])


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
