"""Recorded flights: what a telemetry log (``.tlog``) says was on the vehicle and was flown,
and how the flight compares with a plan (docs/autopilots.md, via
:mod:`companion.geometry.tracking`).

A tlog is a sequence of MAVLink messages, each after a big-endian 64-bit timestamp (µs); pymavlink
reads it. The vehicle is the sender of the first autopilot HEARTBEAT. Missions are rebuilt from
the mission-protocol traffic: an upload (``MISSION_COUNT`` and ``MISSION_ITEM(_INT)`` from a
ground station) counts once the vehicle ACCEPTs it with every item seen; a download once every
item the vehicle sent has been seen. Positions come from ``GLOBAL_POSITION_INT`` (exact local
ENU metres about home, :mod:`companion.geometry.geodesy`), home from ``HOME_POSITION`` (else
item 0 of a download, else the first position).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from companion.errors import InputError
from companion.geometry.pieces import Line, Path, Piece
from companion.geometry.tracking import (
    CornerComparison,
    TrackComparison,
    closest_approach_m,
    crosstrack_m,
)
from companion.geometry.vec import Vec3
from companion.mission.convert import Home
from companion.mission.model import GLOBAL_FRAMES, Cmd, Mission, MissionItem

MAV_AUTOPILOT_INVALID = 8
#: Until its EKF has an origin ArduPilot reports positions about latitude 0, longitude 0 (its
#: offsets from a zero origin, a few metres; seen on ArduPlane SITL): reports within 0.01° of
#: (0°, 0°) are not part of a flight.
NO_ORIGIN_E7 = 100_000


@dataclass(frozen=True, slots=True)
class RecordedMission:
    t_s: float
    source: str  #: "upload" or "download"
    mission: Mission


@dataclass(frozen=True, slots=True)
class RecordedFlight:
    vehicle: tuple[int, int]
    home: tuple[float, float, float]  #: latitude, longitude (degrees), altitude AMSL (m)
    missions: tuple[RecordedMission, ...]
    track_t_s: tuple[float, ...]
    track: tuple[Vec3, ...]  #: ENU metres about home
    reached: tuple[tuple[float, int], ...]  #: (time, seq) of every MISSION_ITEM_REACHED
    status: tuple[str, ...]

    @property
    def mission(self) -> Mission:
        """The last mission transferred completely (what the vehicle had at the end)."""
        if not self.missions:
            raise InputError("the log holds no complete mission transfer", field="mission")
        return self.missions[-1].mission

    def between(self, first_seq: int, last_seq: int) -> tuple[int, int] | None:
        """Track indices ``(i, j)``: from reaching item ``first_seq`` to reaching ``last_seq``
        after it (the stretch docs/autopilots.md compares), or None if the log lacks either."""
        start = next((t for t, s in self.reached if s == first_seq), None)
        end = None if start is None else next(
            (t for t, s in self.reached if s == last_seq and t >= start), None)
        if start is None or end is None:
            return None
        times = np.asarray(self.track_t_s)
        return int(np.searchsorted(times, start)), int(np.searchsorted(times, end, "right")) - 1

    def local(self, item: MissionItem) -> Vec3:
        """Exact ENU metres about home of a global-frame item."""
        return Home(*self.home).to_local(item)


@dataclass
class _Transfer:
    kind: str
    count: int | None = None
    items: dict[int, MissionItem] = field(default_factory=dict)

    def complete(self) -> bool:
        return self.count is not None and all(s in self.items for s in range(self.count))

    def mission(self) -> Mission:
        assert self.count is not None
        return Mission(tuple(self.items[s] for s in range(self.count)))


def read_tlog(path: str | os.PathLike[str]) -> RecordedFlight:
    """Everything :class:`RecordedFlight` holds, from the tlog at ``path``."""
    from pymavlink import mavutil

    src = str(path)
    if not os.path.isfile(src):
        raise InputError("no such file", source=src)
    log = mavutil.mavlink_connection(src, notimestamps=False, robust_parsing=True)
    vehicle: tuple[int, int] | None = None
    transfers: dict[tuple[int, int], _Transfer] = {}
    missions: list[RecordedMission] = []
    home: tuple[float, float, float] | None = None
    raw_track: list[tuple[float, float, float, float]] = []
    reached: list[tuple[float, int]] = []
    status: list[str] = []
    t0: float | None = None
    try:
        while True:
            m = log.recv_msg()
            if m is None:
                break
            t = m.get_type()
            if t == "BAD_DATA":
                continue
            ts = float(getattr(m, "_timestamp", 0.0))
            t0 = ts if t0 is None else t0
            ts -= t0
            sender = (m.get_srcSystem(), m.get_srcComponent())
            if vehicle is None:
                if t == "HEARTBEAT" and m.autopilot != MAV_AUTOPILOT_INVALID and m.type != 6:
                    vehicle = sender
                continue
            from_vehicle = sender == vehicle
            if from_vehicle:
                peer = (m.target_system, m.target_component) if hasattr(m, "target_system") \
                    else None
            else:
                peer = sender
            if getattr(m, "mission_type", 0) != 0:
                continue
            if t == "MISSION_COUNT" and peer is not None:
                transfers[peer] = _Transfer("download" if from_vehicle else "upload", m.count)
            elif t in ("MISSION_ITEM_INT", "MISSION_ITEM") and peer is not None:
                tr = transfers.get(peer)
                if tr is None or (tr.kind == "download") != from_vehicle:
                    continue
                item = MissionItem.from_int_message(m) if t == "MISSION_ITEM_INT" else \
                    MissionItem.from_float_message(m)
                tr.items[item.seq] = item
                if tr.kind == "download" and tr.complete():
                    missions.append(RecordedMission(ts, "download", tr.mission()))
                    del transfers[peer]
            elif t == "MISSION_ACK" and from_vehicle and peer is not None:
                tr = transfers.get(peer)
                if tr is not None and tr.kind == "upload" and m.type == 0:
                    if tr.complete():
                        missions.append(RecordedMission(ts, "upload", tr.mission()))
                    del transfers[peer]
            elif not from_vehicle:
                continue
            elif t == "HOME_POSITION":
                home = (m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)
            elif t == "GLOBAL_POSITION_INT":
                if abs(m.lat) < NO_ORIGIN_E7 and abs(m.lon) < NO_ORIGIN_E7:
                    continue  # no position yet (see NO_ORIGIN_E7)
                raw_track.append((ts, m.lat * 1e-7, m.lon * 1e-7, m.relative_alt * 1e-3))
                if home is None and m.relative_alt == 0:
                    home = (m.lat * 1e-7, m.lon * 1e-7, (m.alt - m.relative_alt) * 1e-3)
            elif t == "MISSION_ITEM_REACHED":
                reached.append((ts, int(m.seq)))
            elif t == "STATUSTEXT":
                status.append(m.text)
    finally:
        log.close()
    if vehicle is None:
        raise InputError("no autopilot HEARTBEAT: not a tlog of a vehicle link", source=src)
    downloads = [rm for rm in missions if rm.source == "download"]
    if home is None and downloads:
        h = downloads[0].mission[0]
        home = (h.x * 1e-7, h.y * 1e-7, h.z)
    if home is None:
        raise InputError("no home position and no position report in the log", source=src)
    pts: tuple[Vec3, ...] = ()
    if raw_track:
        a = np.asarray(raw_track)
        pts = tuple(Home(*home).frame.to_local_many(a[:, 1], a[:, 2], home[2] + a[:, 3]))
    return RecordedFlight(vehicle, home, tuple(missions), tuple(r[0] for r in raw_track), pts,
                          tuple(reached), tuple(status))


def nav_points(flight: RecordedFlight, mission: Mission) -> list[tuple[int, Vec3]]:
    """(seq, ENU position) of the mission's global-frame NAV_WAYPOINTs after home."""
    return [(it.seq, flight.local(it)) for it in list(mission)[1:]
            if it.command == Cmd.NAV_WAYPOINT and it.frame in GLOBAL_FRAMES]


def nearest_item_seq(flight: RecordedFlight, mission: Mission, point: Vec3) -> int | None:
    """The seq of the mission's NAV_WAYPOINT nearest ``point`` (3D): in a smoothed mission,
    the densified point standing for a corner, or the kept first/last waypoint of a run."""
    pts = nav_points(flight, mission)
    return min(pts, key=lambda sp: math.dist(sp[1], point))[0] if pts else None


def polyline(points: Sequence[Vec3]) -> list[Piece]:
    """Straight legs joining ``points`` (what the autopilot is asked to fly, leg by leg)."""
    return [Line(a, b) for a, b in zip(points, points[1:]) if math.dist(a, b) > 0.0]


def flown_window(track: Sequence[Vec3], start: Vec3, end: Vec3) -> list[Vec3]:
    """The stretch of ``track`` from its closest pass of ``start`` to its closest pass of
    ``end`` after that (the comparison runs from the first to the last waypoint)."""
    a = np.asarray(track, dtype=float)
    i = int(np.argmin(np.linalg.norm(a - np.asarray(start), axis=1)))
    j = i + int(np.argmin(np.linalg.norm(a[i:] - np.asarray(end), axis=1)))
    return [tuple(p) for p in a[i:j + 1]]


@dataclass(frozen=True, slots=True)
class WaypointResult:
    index: int  #: the waypoint's seq in the mission it came from
    position: Vec3
    planned_closest_m: float
    flown_closest_m: float


def compare_flight(flight: RecordedFlight, pieces: Sequence[Piece],
                   waypoints: Sequence[tuple[int, Vec3]],
                   window_seqs: tuple[int, int] | None = None
                   ) -> tuple[list[WaypointResult], TrackComparison]:
    """Per waypoint the planned and flown closest approach (3D), and cross-track max/RMS
    (horizontal) of the flown stretch between reaching the items ``window_seqs`` (default, or
    if the log lacks them: from the track's closest pass of the plan's start to that of its
    end). Closest approaches are taken over the track up to the end of that stretch."""
    track = list(flight.track)
    if len(track) < 2:
        raise InputError("the log has fewer than 2 position reports", field="track")
    path = Path(list(pieces))
    span = None if window_seqs is None else flight.between(*window_seqs)
    if span is not None and span[1] > span[0]:
        window, upto = track[span[0]:span[1] + 1], track[:span[1] + 1]
    else:
        window = flown_window(track, pieces[0].start, pieces[-1].end)
        upto = track
    if len(window) < 2:
        window = upto = track
    rows = [WaypointResult(i, w, path.closest(w).distance, closest_approach_m(upto, w))
            for i, w in waypoints]
    xt = crosstrack_m(window, pieces)
    comparison = TrackComparison(
        tuple(CornerComparison(r.index, r.planned_closest_m, r.flown_closest_m) for r in rows),
        float(xt.max()), float(np.sqrt(np.mean(xt * xt))))
    return rows, comparison
