"""Mission → planning runs → mission (issue 4, part 2).

A *run* is a maximal sequence of consecutive ``NAV_WAYPOINT`` items in a plain global frame
(not terrain-relative) outside the landing sequence. Everything else is kept as it is and bounds
the runs: home (item 0), takeoff, loiters, landings, RTL, terrain-frame items, and everything
from ``DO_LAND_START`` on. A run is planned as the polyline *entry, corners…, exit*, where entry
and exit are the positions of the kept NAV items around it (or the run's own first/last
waypoint when the neighbour has no usable position); only the corners are replaced.

DO/CONDITION items belong to the NAV item before them: ArduPilot runs them as soon as that NAV
command starts, i.e. when the vehicle sets off on the *leg* towards it. When leg ``k`` (towards
original item ``k``) is replaced by new waypoints, its DO items go right after the first new
waypoint of that leg, so they still run when the vehicle sets off towards the old corner.
``DO_JUMP`` targets (param1) are renumbered to where their item (or the first waypoint of its
leg) now is; a waypoint followed by a ``DO_JUMP`` and the waypoint a jump lands on are kept
(they end and start runs), since the legs next to them depend on the jump.
``DO_CHANGE_SPEED`` (airspeed, param2 > 0) sets the airspeed of the legs after it;
each corner gets the larger airspeed of its two legs (the larger turn radius).

Geodetic ↔ local ENU (x east, y north, z up, metres, about home) with pymap3d; altitudes are
relative to home (``MAV_FRAME_GLOBAL_RELATIVE_ALT*``) or AMSL (``MAV_FRAME_GLOBAL*``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import pymap3d

from ..geometry.vec import Vec3
from .model import TERRAIN_FRAMES, Cmd, Frame, Mission, MissionItem, is_nav_command

#: Frames whose items a run may contain: altitude relative to home or AMSL.
RUN_FRAMES = frozenset({Frame.GLOBAL, Frame.GLOBAL_INT, Frame.GLOBAL_RELATIVE_ALT,
                        Frame.GLOBAL_RELATIVE_ALT_INT})
RELATIVE_FRAMES = frozenset({Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT})


@dataclass(frozen=True, slots=True)
class Run:
    """One smoothable run. ``seqs`` are the corner items (original seqs); ``entry_seq`` and
    ``exit_seq`` the kept NAV items whose positions start and end the polyline (they may be the
    run's own first/last waypoint, then not a corner). ``waypoints_enu`` is the polyline
    (entry, corners…, exit) and ``airspeeds_mps[i]`` the airspeed for corner ``seqs[i]``
    (``None``: the vehicle's default)."""

    entry_seq: int
    seqs: tuple[int, ...]
    exit_seq: int
    waypoints_enu: tuple[Vec3, ...]
    airspeeds_mps: tuple[float | None, ...]


@dataclass(frozen=True, slots=True)
class NewWaypoint:
    """A waypoint replacing part of a run: on the leg towards original item ``leg_seq`` (one of
    the run's corners, each of which needs at least one, or its exit), at ``enu`` (metres about
    home). ``acceptance_m`` sets ``NAV_WAYPOINT`` param2 (None: keep the leg item's)."""

    leg_seq: int
    enu: Vec3
    acceptance_m: float | None = None


class Geodesy:
    """Geodetic ↔ local ENU about the home item (item 0, AMSL)."""

    def __init__(self, home: MissionItem):
        self.home = home
        self.lat0, self.lon0, self.alt0 = home.x / 1e7, home.y / 1e7, home.z

    def to_enu(self, item: MissionItem) -> Vec3:
        amsl = item.z + self.alt0 if item.frame in RELATIVE_FRAMES else item.z
        e, n, u = pymap3d.geodetic2enu(item.x / 1e7, item.y / 1e7, amsl, self.lat0, self.lon0,
                                       self.alt0)
        return (float(e), float(n), float(u))

    def to_item(self, template: MissionItem, enu: Vec3) -> MissionItem:
        """``template`` moved to ``enu`` (lat/lon to 1e-7°, altitude in its own frame)."""
        lat, lon, amsl = pymap3d.enu2geodetic(enu[0], enu[1], enu[2], self.lat0, self.lon0,
                                              self.alt0)
        z = float(amsl) - self.alt0 if template.frame in RELATIVE_FRAMES else float(amsl)
        return replace(template, x=round(float(lat) * 1e7), y=round(float(lon) * 1e7),
                       z=round(z, 2))


def _smoothable(it: MissionItem) -> bool:
    return it.command == Cmd.NAV_WAYPOINT and it.frame in RUN_FRAMES


def _positioned(it: MissionItem) -> bool:
    return is_nav_command(it.command) and it.frame in RUN_FRAMES and it.frame not in \
        TERRAIN_FRAMES and (it.x, it.y) != (0, 0) and it.command != Cmd.NAV_RETURN_TO_LAUNCH


def _airspeed_per_leg(mission: Mission) -> dict[int, float | None]:
    """The airspeed in effect on the leg towards each NAV item (DO commands after a NAV item
    run when it starts)."""
    speed: float | None = None
    legs: dict[int, float | None] = {}
    nav = None
    for it in mission.items[1:]:
        if is_nav_command(it.command):
            nav = it.seq
            legs[nav] = speed
        elif it.command == Cmd.DO_JUMP:
            nav = None  # what follows a jump runs once the jump is done, on the next leg
        elif it.command == Cmd.DO_CHANGE_SPEED and it.param1 == 0 and it.param2 > 0:
            speed = it.param2
            if nav is not None:
                legs[nav] = speed
    return legs


def _jump_barriers(mission: Mission) -> set[int]:
    """NAV items a run must not smooth through: those followed by a DO_JUMP (the next leg may
    go back) and the NAV items jumps land on (the leg into them may come from elsewhere)."""
    out: set[int] = set()
    nav = None
    for it in mission.items[1:]:
        if is_nav_command(it.command):
            nav = it.seq
        elif it.command == Cmd.DO_JUMP:
            if nav is not None:
                out.add(nav)
            landing = next((t.seq for t in mission.items[max(int(it.param1), 1):]
                            if is_nav_command(t.command)), None)
            if landing is not None:
                out.add(landing)
    return out


def find_runs(mission: Mission) -> list[Run]:
    """The runs of ``mission`` (item 0 must be home), in order."""
    if not mission.items:
        raise ValueError("the mission has no home item")
    geo = Geodesy(mission[0])
    navs = [it for it in mission.items[1:] if is_nav_command(it.command)]
    land_start = next((it.seq for it in mission if it.command == Cmd.DO_LAND_START), None)
    legs = _airspeed_per_leg(mission)
    barriers = _jump_barriers(mission)
    runs: list[Run] = []
    i = 0
    while i < len(navs):
        if not _smoothable(navs[i]) or (land_start is not None and navs[i].seq > land_start):
            i += 1
            continue
        j = i
        while j + 1 < len(navs) and _smoothable(navs[j + 1]) and (
                land_start is None or navs[j + 1].seq < land_start):
            j += 1
        before = navs[i - 1] if i > 0 and _positioned(navs[i - 1]) else None
        after = navs[j + 1] if j + 1 < len(navs) and _positioned(navs[j + 1]) else None
        for seg in _split(navs[i:j + 1], barriers):
            entry = seg[0] if seg[0].seq in barriers or before is None or seg[0] is not \
                navs[i] else before
            exit_ = seg[-1] if seg[-1].seq in barriers or after is None or seg[-1] is not \
                navs[j] else after
            corners = [m for m in seg if m is not entry and m is not exit_]
            if corners:
                runs.append(_run(geo, legs, entry, corners, exit_))
        i = j + 1
    return runs


def _split(members: list[MissionItem], barriers: set[int]) -> list[list[MissionItem]]:
    """``members`` cut at barrier items, each barrier ending one piece and starting the next."""
    pieces, cur = [], []
    for m in members:
        cur.append(m)
        if m.seq in barriers:
            pieces.append(cur)
            cur = [m]
    if len(cur) > 1 or not pieces:
        pieces.append(cur)
    return pieces


def _run(geo: Geodesy, legs: dict[int, float | None], entry: MissionItem,
         corners: list[MissionItem], exit_: MissionItem) -> Run:
    points = (entry, *corners, exit_)
    speeds = []
    for k, c in enumerate(corners):
        known = [s for s in (legs.get(c.seq), legs.get(points[k + 2].seq)) if s is not None]
        speeds.append(max(known) if known else None)
    return Run(entry.seq, tuple(c.seq for c in corners), exit_.seq,
               tuple(geo.to_enu(p) for p in points), tuple(speeds))


def rebuild(mission: Mission, runs: Sequence[Run],
            replacements: Sequence[Sequence[NewWaypoint]]) -> Mission:
    """``mission`` with each run's corners replaced by its new waypoints; every other item kept
    bit-identical (but renumbered), DO items of a replaced leg after its first new waypoint,
    ``DO_JUMP`` targets renumbered."""
    if len(runs) != len(replacements):
        raise ValueError("one list of new waypoints per run")
    b = _Builder(mission)
    replaced = {s for run in runs for s in run.seqs}
    first_of_run = {run.seqs[0]: (run, pts) for run, pts in zip(runs, replacements, strict=True)}
    owner = 0  # the NAV item the DO items being copied belong to
    for it in mission:
        if is_nav_command(it.command) or it.seq == 0:
            owner = it.seq
            if it.seq in first_of_run:
                b.run(*first_of_run[it.seq])
            if it.seq not in replaced:
                b.emit(it, it.seq)
        elif owner not in replaced:
            b.emit(it, it.seq)
    return Mission(tuple(_renumber_jumps(b.out, b.new_seq)))


class _Builder:
    def __init__(self, mission: Mission):
        self.mission = mission
        self.geo = Geodesy(mission[0])
        self.out: list[MissionItem] = []
        self.new_seq: dict[int, int] = {}  # old seq -> new seq

    def emit(self, it: MissionItem, old: int | None) -> None:
        if old is not None:
            self.new_seq.setdefault(old, len(self.out))
        self.out.append(replace(it, seq=len(self.out)))

    def attached(self, seq: int) -> list[MissionItem]:
        """The DO/CONDITION items after NAV item ``seq`` (up to the next NAV item)."""
        out = []
        for it in self.mission.items[seq + 1:]:
            if is_nav_command(it.command):
                break
            out.append(it)
        return out

    def point(self, p: NewWaypoint) -> MissionItem:
        item = self.geo.to_item(self.mission[p.leg_seq], p.enu)
        return item if p.acceptance_m is None else replace(item, param2=p.acceptance_m)

    def run(self, run: Run, points: Sequence[NewWaypoint]) -> None:
        legs = (*run.seqs, run.exit_seq)
        order = [legs.index(p.leg_seq) if p.leg_seq in legs else -1 for p in points]
        if -1 in order:
            raise ValueError(f"a new waypoint is on a leg that is not one of {legs}")
        if order != sorted(order):
            raise ValueError("new waypoints must follow the run's legs in order")
        for s in legs:
            on_leg = [p for p in points if p.leg_seq == s]
            if s == run.exit_seq:
                for p in on_leg:
                    self.emit(self.point(p), None)
                continue
            if not on_leg:  # its DO items would have no NAV item to start with
                raise ValueError(f"the leg towards corner {s} needs at least one new waypoint")
            self.new_seq[s] = len(self.out)  # jumps to corner s land at the start of its leg
            self.emit(self.point(on_leg[0]), None)
            for d in self.attached(s):
                self.emit(d, d.seq)
            for p in on_leg[1:]:
                self.emit(self.point(p), None)


def _renumber_jumps(items: list[MissionItem], new_seq: dict[int, int]) -> list[MissionItem]:
    out = []
    for it in items:
        if it.command == Cmd.DO_JUMP:
            target = int(it.param1)
            if target not in new_seq:
                raise ValueError(f"DO_JUMP (now item {it.seq}) targets item {target}, which "
                                 "no longer exists")
            it = replace(it, param1=float(new_seq[target]))
        out.append(it)
    return out
