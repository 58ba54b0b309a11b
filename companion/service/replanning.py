"""The traffic replanner inside ``companion serve`` (issue 13): while the vehicle is armed in
AUTO, the daemon's :class:`~companion.service.state.StateFeed` goes through
:meth:`~companion.service.replanner.OnboardReplanner.observe` (the path ``companion replay
--replanner`` uses), and every decision that changes the plan is written to the vehicle ahead
of its current item by :func:`~companion.link.safe_write.safe_write_ahead` (backup, write,
read back, restore on failure: never a partial rewrite left), with one STATUSTEXT per decision.

What is planned is the *run* of the original mission (:func:`~companion.mission.convert.
find_runs`) that the vehicle is flying: the ground station's mission, or the original behind
the daemon's own smoothed upload (its records). A rewrite keeps the vehicle's items up to the
current one (and the few it passes while the write goes on), then the decision's path from the
closest point to the last kept item, densified into ``NAV_WAYPOINT`` items, then the original's
items from the run's end on. A revert (the traffic is clear) writes the original plan back the
same way. The rewrite is recorded as the daemon's own upload (it is never processed again).

A fallback (nothing ahead resolves the conflict) is commanded: LOITER where own ship is
(``replanner_fallback: loiter``, the default) and AUTO again once the traffic is past (the
mission resumes at its current item), or RTL; each with its STATUSTEXT saying whether the
vehicle took the mode. While in its own fallback LOITER the replanner keeps watching (a track
meeting the loiter takes AUTO again early, with the mission resolved afresh or as it was); a
mode a pilot chose ends it for that flight.

Not handled (the replanner stays off, and says so once): a run with DO items between its
waypoints or a mission with DO_JUMP (their items would move), and a current item off the run.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path as FilePath
from types import MappingProxyType
from typing import NamedTuple, Protocol

from companion.errors import CompanionError, LinkError
from companion.geometry.pieces import Arc, Line, Path, Piece, arc_between
from companion.link.connection import MavlinkLink, VehicleInfo
from companion.link.safe_write import NotAhead, retrying, safe_write_ahead
from companion.link.session import dialect_of
from companion.mission.convert import Home, Run, find_runs
from companion.mission.messages import SEVERITY_INFO, SEVERITY_WARNING
from companion.mission.model import Cmd, Mission, MissionItem
from companion.mission.protocol import SetCurrentItem
from companion.planning.avoidance import Environment
from companion.planning.combined import Plan, plan
from companion.planning.densify import densify
from companion.planning.replan import (
    CornerChange,
    Decision,
    Fallback,
    FallbackAction,
    LegOffset,
    Resolution,
)
from companion.planning.vehicle import Vehicle
from companion.service.config import ServeConfig
from companion.service.mission_sync import Records
from companion.service.replanner import OnboardReplanner, ReplannerConfig, arc_length_near
from companion.service.state import StateFeed, Traffic, VehicleState


class Host(Protocol):
    """What :class:`TrafficReplanning` needs of the daemon that runs it
    (:class:`companion.service.daemon.Service`): named here, so this module never imports the
    daemon (which imports it)."""

    config: ServeConfig
    environment: Environment | None

    @property
    def link(self) -> MavlinkLink | None: ...

    @property
    def vehicle(self) -> VehicleInfo | None: ...

    @property
    def state_dir(self) -> FilePath: ...

    def say(self, text: str, severity: int = ..., *, force: bool = False) -> None: ...

    def decide(self, action: str, reason: str, items: int, ck: str,
               detail: str = "") -> None: ...

    def error(self, text: str) -> None: ...

    def lead_items(self) -> int: ...

log = logging.getLogger("companion.serve")

#: own ship's airspeed for the plan until its positions give its ground speed (ArduPlane's
#: AIRSPEED_CRUISE default), m/s
CRUISE_MPS = 22.0
#: the plan's turns at 45° of bank (as ``replay --replanner`` plans)
BANK_RAD = math.radians(45.0)
#: the vehicle's current item farther than this from the run's plan: not flying the run, m
ON_RUN_M = 150.0
#: what the vehicle holds after a decision's rewrite (the STATUSTEXT's end)
NEW, OLD, UNKNOWN = "new verified", "old verified", "NOT VERIFIED, see status"
KEPT = "not written, old kept"  #: nothing was written (no link, too late, position unknown)
#: the new path begins this many seconds of flight ahead of own ship when it leaves the leg
#: being flown (the write lands meanwhile)
WRITE_LEAD_S = 3.0
#: a decision whose rewrite fails is decided again (from the plan the vehicle holds) until it
#: has been tried this many times
TRIES_PER_DECISION = 2
#: items passed meanwhile: a write that came too late is tried again this many items further
RETRIES = 3
#: ArduPlane's custom modes the replanner commands (MAV_CMD_DO_SET_MODE)
AUTO_MODE, RTL_MODE, LOITER_MODE = 10, 11, 12
MAV_CMD_DO_SET_MODE = 176


@dataclass(frozen=True, slots=True)
class FlownRun:
    """The run of ``original`` being flown, in ``home``'s frame, and its plan."""

    original: Mission
    home: Home
    run: Run
    plan: Plan


def flown_run(original: Mission, sensor_range_m: float,
              airspeed_mps: float = CRUISE_MPS) -> FlownRun | str:
    """The plan of ``original``'s longest run (or why there is none to replan)."""
    if len(original) < 4:
        return "no mission to replan"
    if any(it.command == Cmd.DO_JUMP for it in original.items):
        return "the mission has a DO_JUMP: not replanned"
    runs = [r for r in find_runs(original, airspeed_mps) if not any(r.riders)]
    if not runs:
        return "no run of waypoints without DO items between them: not replanned"
    run = max(runs, key=lambda r: len(r.nav))
    try:
        pl = plan(list(run.points), Vehicle(airspeed_mps, 1.0 / math.cos(BANK_RAD)),
                  sensor_range_m, source=f"mission items {run.nav[0]}–{run.nav[-1]}")
    except CompanionError as e:
        return f"the run cannot be planned: {e}"
    return FlownRun(original, Home.of(original[0]), run, pl)


def path_from(path: Path, s_m: float) -> list[Piece]:
    """The pieces of ``path`` from arc length ``s_m`` on."""
    i, ds = path.locate(s_m)
    first = path.pieces[i]
    p = first.point_at(ds)
    if isinstance(first, Line):
        cut: Piece = Line(p, first.end)
    else:
        assert isinstance(first, Arc)
        cut = arc_between(first.center, first.normal, first.radius, p, first.end)
    rest = [cut] if cut.length > 1e-6 else []
    return [*rest, *path.pieces[i + 1:]]


@dataclass(frozen=True, slots=True)
class Ahead:
    """A mission to write from ``start`` on; ``jump``: then make ``start`` current (the kept
    current item is a waypoint far ahead, on the old path: the new path leaves before it)."""

    mission: Mission
    start: int
    jump: bool


#: a vehicle item this close to a plan's waypoint is that waypoint's item, m
SAME_PLACE_M = 1.0


def _rejoin(vehicle: Mission, keep: int, home: Home, pl: Plan,
            change: CornerChange | LegOffset | None) -> tuple[int, float] | None:
    """Where ``change`` (on ``pl``) is over: the vehicle's item at the first waypoint after
    it (the item nearest ``keep`` at that place) and the arc length on ``pl`` where the turn
    at that waypoint begins; None when the change is not known or that item is not there."""
    if isinstance(change, CornerChange):
        e = change.waypoint + 1
    elif isinstance(change, LegOffset):
        e = change.waypoint + change.inserted  # after the points it inserted
    else:
        return None
    if e >= len(pl.waypoints) - 1:
        return None
    w = pl.waypoints[e]
    at = [i for i, it in enumerate(vehicle.items) if i > 0 and it.command == Cmd.NAV_WAYPOINT
          and math.dist(home.to_local(it), w) < SAME_PLACE_M]
    if not at:
        return None
    idx = min(at, key=lambda i: abs(i - keep))
    tr = pl.transitions[e - 1]
    end_s_m = pl.path.piece_start_s(pl.first_pieces[e - 1]) if tr.pieces else pl.corner_s_m(e - 1)
    return idx, end_s_m


def replanned_ahead(vehicle: Mission, keep: int, flown: FlownRun, pl: Plan, own_s_m: float,
                    lead_m: float, chord_m: float,
                    change: CornerChange | LegOffset | None = None) -> Ahead:
    """``vehicle``'s items up to ``keep``, then ``pl``'s path densified (``chord_m`` of chord
    error), then the rest (see the module docstring). The path is taken from the point
    closest to item ``keep``; when that lies more than two ``lead_m`` ahead of own ship (at
    ``own_s_m`` on ``pl``), from ``lead_m`` ahead of own ship instead, and the first new item
    is to be made current.

    With the ``change`` the decision made, only its stretch is new: up to the turn at the
    first waypoint after it, then the vehicle's own items from that waypoint's on (again
    after the new stretch when that item is kept, the current one say): the fewest items
    written and appended. Otherwise (a revert, or that waypoint is no item of the vehicle's:
    it holds a densified mission) ``pl``'s path to the run's end, then the original's items
    from the run's end on."""
    home = flown.home
    keep_s_m = arc_length_near(pl.path, home.to_local(vehicle[keep]), own_s_m)
    jump = keep_s_m > own_s_m + 2.0 * lead_m
    from_s_m = own_s_m + lead_m if jump else keep_s_m
    rejoin = _rejoin(vehicle, keep, home, pl, change)
    if rejoin is not None and rejoin[1] > from_s_m and (rejoin[0] > keep or jump):
        idx, end_s_m = rejoin
        points = [d.point for d in densify(path_from(pl.path, from_s_m), chord_m).points
                  if d.s_m < end_s_m - from_s_m - SAME_PLACE_M]
        points.append(pl.path.point_at(end_s_m))
        tail: Sequence[MissionItem] = [replace(vehicle[idx], current=0),
                                       *vehicle.items[idx + 1:]]
    else:
        # the points after the start; the last at the run's end, where its kept end item is
        points = [d.point for d in densify(path_from(pl.path, from_s_m), chord_m).points[:-1]]
        tail = flown.original.items[flown.run.nav[-1]:]
    template = flown.original[flown.run.nav[1]]
    new = []
    for point in points:
        lat, lon, z = home.to_global(point, template.frame)
        new.append(replace(template, current=0, param1=0.0, param2=0.0, param3=0.0,
                           param4=0.0, x=lat, y=lon, z=z))
    return Ahead(Mission.of([*vehicle.items[:keep + 1], *new, *tail]), keep + 1, jump)


def statustext_of(d: Decision, outcome: str) -> str:
    """The decision's STATUSTEXT (ASCII, at most 50 characters, the outcome always kept), the
    issue's form shortened: ``C0FFEE 23s 40m; w5 g1>loop +6.1s; new verified``."""
    detail = d.detail
    if isinstance(detail, Resolution):
        c = min(detail.conflicts, key=lambda p: p.time_to_conflict_s or math.inf)
        ch = detail.change
        if isinstance(ch, LegOffset):
            side = "left" if ch.lateral_m > 0 else "right"
            what = f"w{ch.waypoint} {abs(ch.lateral_m):.0f}m {side}" if ch.lateral_m else \
                f"w{ch.waypoint} {ch.dz_m:+.0f}m"
        else:
            short = {"gamma1": "g1", "gamma2": "g2", "simple": "arc"}
            what = (f"w{ch.waypoint} {short.get(ch.old.kind.value, ch.old.kind.value)}>"
                    f"{short.get(ch.new.kind.value, ch.new.kind.value)}")
        head = (f"{c.ident} {c.time_to_conflict_s or 0.0:.0f}s {c.horizontal_m:.0f}m; {what} "
                f"{detail.added_time_s:+.1f}s")
    elif isinstance(detail, Fallback):
        head = f"{','.join(sorted(d.tracks))}: no fix ahead, {detail.action.value}"
    else:
        head = "traffic clear, plan back"
    tail = f"; {outcome}"
    return head[:50 - len(tail)] + tail


class Rewrite(NamedTuple):
    """One decision acted on: its kind, what the vehicle holds after it, and how long the
    write took (decision → verified, or → restored), s."""

    kind: str
    outcome: str
    took_s: float


class TrafficReplanning:
    """The daemon's planner (``Service(planners=[TrafficReplanning(service)])``): see the module
    docstring. ``decisions`` counts the rewrites by outcome."""

    def __init__(self, service: Host) -> None:
        self.service = service
        self.onboard: OnboardReplanner | None = None
        self.flown: FlownRun | None = None
        self.refused: str | None = None
        self.rewrites: list[Rewrite] = []
        self.held: Plan | None = None  #: the plan the vehicle holds (None: the original's)
        self.failed = 0                #: rewrites failed since the last one verified
        #: the fallback mode the replanner commanded and the vehicle is in (None: none)
        self.fallback_mode: int | None = None
        #: AUTO commanded after the fallback, not yet heard from the vehicle
        self.resuming = False
        self._dated: dict[int, tuple[Traffic, Traffic]] = {}  #: targets on the vehicle clock
        self._before: VehicleState | None = None
        self.__name__ = "replanner"

    def _start(self, s: VehicleState) -> None:
        """The replanner for the mission the vehicle flies (or why there is none)."""
        assert s.mission is not None and s.system is not None
        svc = self.service
        records = Records.of(svc.state_dir, s.system)
        vehicle = svc.vehicle
        ours = vehicle is not None and records.is_ours(s.mission, dialect_of(vehicle))
        original = (records.read(records.original) if ours else None) or s.mission
        flown = flown_run(original, svc.config.sensor_range_m)
        if isinstance(flown, str):
            if self.refused != flown:
                self.refused = flown
                log.warning("replanner: %s", flown)
            return
        self.flown = flown
        config = ReplannerConfig(own_icao=svc.config.own_icao,
                                 fallback=FallbackAction(svc.config.replanner_fallback))
        self.onboard = OnboardReplanner(flown.plan, flown.home.frame, CRUISE_MPS, config,
                                        env=svc.environment)
        log.info("replanner: watching traffic on items %d–%d", flown.run.nav[0],
                 flown.run.nav[-1])

    def _on_vehicle_clock(self, s: VehicleState, wall_s: float) -> VehicleState:
        """``s`` with its traffic dated on the vehicle's clock (``time_boot_ms`` of its latest
        position, the clock own ship's positions move on; a simulated vehicle's runs faster
        than the wall), each target replaced once per report (identity marks a new one)."""
        assert s.time_boot_ms is not None
        now_s = s.time_boot_ms / 1000.0
        traffic = {}
        for icao, t in s.traffic.items():
            seen = self._dated.get(icao)
            if seen is None or seen[0] is not t:
                seen = (t, replace(t, heard_s=now_s - max(0.0, wall_s - t.heard_s)))
                self._dated[icao] = seen
            traffic[icao] = seen[1]
        return replace(s, traffic=MappingProxyType(traffic))

    async def __call__(self, feed: StateFeed) -> None:
        loop = asyncio.get_running_loop()
        version = feed.version
        while True:
            version, new = await feed.next(version)
            if new.time_boot_ms is None:
                continue
            new = self._on_vehicle_clock(new, loop.time())
            before = self._before or replace(new, lat_deg=None, traffic=MappingProxyType({}))
            self._before = new
            if new.in_auto:
                self.resuming = False
            ours = (self.fallback_mode is not None and new.custom_mode == self.fallback_mode
                    or self.resuming and new.custom_mode == LOITER_MODE)
            if not (new.armed and (new.in_auto or ours) and new.mission is not None
                    and new.current_seq is not None):
                self.onboard = self.flown = self.held = None
                self.fallback_mode, self.resuming = None, False
                continue
            if self.onboard is None:
                self._start(new)
                if self.onboard is None:
                    continue
            for d in self.onboard.observe(before, new, new.time_boot_ms / 1000.0):
                await self._act(d, feed)

    async def _act(self, d: Decision, feed: StateFeed) -> None:
        """Write ``d``'s plan ahead of the current item, verified; say what the vehicle has."""
        svc = self.service
        log.info("replanner: %s (%s)", d.describe(), d.kind)
        if d.plan is None:  # a fallback: LOITER (or RTL), commanded
            await self._fallback(d)
            return
        t0 = asyncio.get_running_loop().time()
        resumed = self.fallback_mode is not None
        if resumed and d.kind == "resume":  # the plan is the one the vehicle holds
            outcome = "unchanged"
        else:
            change = d.detail.change if isinstance(d.detail, Resolution) else None
            outcome = await self._write(d.plan, feed, change)
        if resumed:  # the traffic is past: back to the mission after our LOITER
            if self.fallback_mode == LOITER_MODE:
                self.fallback_mode = None
                took = await self._mode(AUTO_MODE)
                self.resuming = took == "taken"
                svc.say(f"companion: traffic clear; AUTO {took}", SEVERITY_INFO, force=True)
            if d.kind == "resume":
                self.rewrites.append(Rewrite(d.kind, outcome, 0.0))
                svc.decide("traffic-resume", "traffic", 0, "", d.describe())
                return
        took_s = asyncio.get_running_loop().time() - t0
        self.rewrites.append(Rewrite(d.kind, outcome, took_s))
        assert self.onboard is not None and self.flown is not None
        if outcome == NEW:
            self.held, self.failed = d.plan, 0
        elif self.failed < TRIES_PER_DECISION - 1:  # the vehicle flies what it held: decide
            self.failed += 1                         # again (once more) from there
            self.onboard.replanner.not_flown(self.held or self.flown.plan)
        svc.say(statustext_of(d, outcome),
                SEVERITY_INFO if outcome == NEW else SEVERITY_WARNING, force=True)
        svc.decide(f"traffic-{d.kind}", "traffic", 0, "",
                   f"{d.describe()}; {outcome} in {took_s:.2f} s")

    async def _mode(self, mode: int) -> str:
        """Command ArduPlane custom ``mode``: "taken" or why not."""
        link = self.service.link
        if link is None:
            return "not sent (no link)"
        try:
            result = await link.command(MAV_CMD_DO_SET_MODE, 1, mode)
        except LinkError as e:
            return f"not acknowledged ({e})"
        return "taken" if result == 0 else f"refused (MAV_RESULT {result})"

    async def _fallback(self, d: Decision) -> None:
        """LOITER where own ship is (or RTL), with its STATUSTEXT."""
        svc = self.service
        assert isinstance(d.detail, Fallback)
        mode = RTL_MODE if d.detail.action is FallbackAction.RTL else LOITER_MODE
        took = await self._mode(mode)
        if took == "taken":
            self.fallback_mode = mode
            outcome = "commanded"
        else:
            outcome = f"NOT commanded: {took}"
        self.rewrites.append(Rewrite(d.kind, outcome, 0.0))
        svc.say(statustext_of(d, outcome if took == "taken" else "NOT commanded"),
                SEVERITY_WARNING, force=True)
        svc.decide("traffic-fallback", "traffic", 0, "", f"{d.describe()}; {outcome}")

    async def _write(self, pl: Plan, feed: StateFeed,
                     change: CornerChange | LegOffset | None = None) -> str:
        svc, flown, onboard = self.service, self.flown, self.onboard
        link, vehicle = svc.link, svc.vehicle
        assert flown is not None and onboard is not None
        if link is None or vehicle is None:
            return KEPT
        extra = 0
        for _ in range(RETRIES):
            s = feed.state
            if s.mission is None or s.current_seq is None or s.lat_deg is None or \
                    s.lon_deg is None or s.alt_amsl_m is None:
                return KEPT
            own = flown.home.frame.to_local(s.lat_deg, s.lon_deg, s.alt_amsl_m)
            own_s_m = arc_length_near(pl.path, own, onboard.s_m)
            keep = min(s.current_seq + svc.lead_items() + extra, len(s.mission) - 2)
            ahead = replanned_ahead(s.mission, keep, flown, pl, own_s_m,
                                    onboard.speed_mps * WRITE_LEAD_S, svc.config.chord_m,
                                    change)
            try:
                report = await safe_write_ahead(
                    link.run, ahead.mission, start=ahead.start,
                    current=lambda: feed.state.current_seq, dialect=dialect_of(vehicle),
                    state_dir=svc.state_dir, label=f"sys{vehicle.system}-replan",
                    attempts=svc.config.attempts)
            except NotAhead as e:
                log.warning("replanner: %s; again further ahead", e)
                extra = 2 * extra + 1
                continue
            except LinkError as e:  # the restore's verdict: what the vehicle holds now
                svc.error(f"replanner rewrite failed: {e}")
                return OLD if "back (" in str(e) or "still has its previous" in str(e) \
                    else UNKNOWN
            records = Records.of(svc.state_dir, vehicle.system)
            records.write(records.uploaded, report.stored, settings={"replanner": True})
            records.write(records.original, flown.original)
            feed.publish(replace(feed.state, mission=report.stored))
            if ahead.jump and (feed.state.current_seq or 0) < ahead.start:
                out = await retrying(link.run, svc.config.attempts)(SetCurrentItem(ahead.start))
                if not out.ok:
                    svc.error(f"replanner: making item {ahead.start} current: {out}")
            return NEW
        return KEPT
