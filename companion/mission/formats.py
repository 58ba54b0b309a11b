"""Mission files: QGroundControl ``.plan`` (JSON), QGC WPL 110 ``.waypoints`` (text), and the
lossless ``.json`` item dump the safe writer keeps its backups in.

Every reader checks what it reads and raises :class:`~companion.errors.InputError` naming the
file and the field (``.plan``/``.json``) or line (``.waypoints``). Writers are exact: x/y are
written as the decimal expansion of the int32 (7 places for degrees, not pymavlink's six), and
float32 params as the shortest decimal that reads back to the same float32, so file → items →
file is bit-identical. Files are written atomically (temporary file, fsync, rename).

A ``.plan`` carries more than the MAVLink items: ``firmwareType``, ``vehicleType``,
``cruiseSpeed``, ``hoverSpeed``, ``globalPlanAltitudeMode``, per item ``AltitudeMode``,
``Altitude`` and ``AMSLAltAboveTerrain``, and whatever keys a ground station adds.
:func:`read_mission_file` returns them as a :class:`PlanTemplate`; writing with ``like=`` that
template keeps every one of them, every item that is still in the mission exactly as it was
written, and the fence, rally points and home exactly as read while they are unchanged.
The format is described for users in ``docs/file-formats.md``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, replace
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

from companion.errors import InputError
from companion.mission.model import (
    FIELDS,
    Cmd,
    Frame,
    Mission,
    MissionItem,
    MissionSet,
    MissionType,
    f32,
    is_nav_command,
    xy_decimals,
)
from companion.mission.safe_load import MAX_NUMBER_CHARS, cut, load_json_text, read_text, shown

__all__ = ["fence_names", "read_file", "write_file", "read_mission_file", "MissionFile",
           "PlanTemplate", "read_plan", "write_plan", "read_waypoints", "write_waypoints",
           "read_items_json", "write_items_json", "atomic_write_text", "SUFFIXES"]

SUFFIXES = (".plan", ".waypoints", ".json")


# --- numbers -----------------------------------------------------------------------------------
FLOAT32_OVERFLOW = 2.0**128 - 2.0**103  #: the smallest magnitude float32 rounding makes ±inf


def short_f32(v: float) -> float:
    """The shortest decimal that reads back as the float32 ``v`` (``v`` already a float32):
    the correctly rounded one of the fewest significant digits (nine always suffice)."""
    if not math.isfinite(v):
        return v
    for digits in range(1, 9):
        shorter = float(f"{v:.{digits}g}")
        if abs(shorter) < FLOAT32_OVERFLOW and f32(shorter) == v:
            return shorter
    return float(f"{v:.9g}")


def _f32_text(v: float) -> str:
    return repr(short_f32(v)) if math.isfinite(v) else str(v)


def int_to_decimal_text(v: int, decimals: int) -> str:
    """The exact decimal of ``v / 10**decimals``: ``-353632622, 7 → "-35.3632622"``."""
    if decimals == 0:
        return str(v)
    sign = "-" if v < 0 else ""
    whole, frac = divmod(abs(v), 10**decimals)
    return f"{sign}{whole}.{frac:0{decimals}d}"


def decimal_text_to_int(text: str, decimals: int) -> int:
    """Inverse of :func:`int_to_decimal_text`, rounding half-even past ``decimals`` places.
    Values of 10**20 or more are refused before any expansion (``1e999999`` is quick)."""
    if len(text) > MAX_NUMBER_CHARS:
        raise ValueError(f"a number of {len(text)} characters (at most {MAX_NUMBER_CHARS})")
    d = Decimal(text)
    if not d.is_finite():
        raise ValueError(f"{shown(text)} is not a finite number")
    if d and d.adjusted() + decimals >= 20:
        raise ValueError(f"{shown(text)} is out of range")
    return int((d.scaleb(decimals)).to_integral_value())


def _json_xy(v: int, frame: int) -> float | int:
    decimals = xy_decimals(frame)
    return v if decimals == 0 else float(int_to_decimal_text(v, decimals))


def _xy_from_json(v: Any, frame: int, src: str, where: str) -> int:
    n = _number(v, src, where)
    if not math.isfinite(n):
        raise InputError(f"must be a finite number, got {shown(v)}", source=src, field=where)
    scaled = n * 10 ** xy_decimals(frame)
    if xy_decimals(frame) == 0 and scaled != round(scaled):
        raise InputError(f"must be a whole number in frame {frame}, got {shown(v)}", source=src,
                         field=where)
    return round(scaled)


def _number(v: Any, src: str, where: str, *, nullable: bool = False) -> float:
    """A number that fits a float32 (``null`` is NaN where ``nullable``)."""
    if v is None and nullable:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"must be a number, got {shown(v)}", source=src, field=where)
    try:
        x = float(v)
        if math.isfinite(x):
            f32(x)  # OverflowError past float32's range
    except OverflowError:
        raise InputError(f"does not fit a float32, got {shown(v)}", source=src,
                         field=where) from None
    return x


def _item(src: str, where: str, **kw: Any) -> MissionItem:
    try:
        return MissionItem(**kw)
    except ValueError as e:
        raise InputError(str(e), source=src, field=where) from None


# --- atomic writes -----------------------------------------------------------------------------
def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike[str], text: str, *, private: bool = False,
                      durable: bool = True) -> Path:
    """Write ``text`` to ``path`` so that readers see the old file or the whole new one.
    ``durable``: also on disk before this returns (fsync of the file and of its directory);
    without it the rename is still atomic for readers, but a power loss may keep the old file.

    The directory must exist (a mistyped ``-o`` is an input error, not a new directory tree).
    The file gets the mode the umask gives a new file (0644 under the usual 022), or 0600 when
    ``private`` (backups and state records: they hold the vehicle's mission)."""
    p = Path(path)
    if private:
        p.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    if not p.parent.is_dir():
        raise InputError(f"directory {str(p.parent)!r} does not exist", source=str(p))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    except OSError as e:
        raise InputError(f"cannot write: {e.strerror}", source=str(p)) from None
    try:
        os.chmod(tmp, 0o600 if private else 0o666 & ~_umask())
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            if durable:
                os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if not durable:
        return p
    dir_fd = os.open(p.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return p


def _read_text(path: str | os.PathLike[str]) -> str:
    return read_text(path, str(path))


# --- QGC .plan ---------------------------------------------------------------------------------
def _get(obj: Any, key: str, kind: type | tuple[type, ...], src: str, where: str) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise InputError("missing", source=src, field=f"{where}.{key}" if where else key)
    v = obj[key]
    ok = isinstance(v, bool) if kind is bool else isinstance(v, kind) and not isinstance(v, bool)
    if not ok:
        raise InputError(f"has the wrong type ({type(v).__name__})", source=src,
                         field=f"{where}.{key}" if where else key)
    return v


@dataclass(frozen=True, slots=True)
class PlanTemplate:
    """A ``.plan`` document as read (its JSON text): what the ground station wrote beyond the
    MAVLink items, to write back with :func:`write_file` ``like=``."""

    text: str

    def document(self) -> dict[str, Any]:
        return json.loads(self.text)


@dataclass(frozen=True, slots=True)
class MissionFile:
    """A mission file as read: its items and, from a ``.plan`` (or an item dump of one), the
    plan's other contents."""

    missions: MissionSet
    template: PlanTemplate | None = None


def _plan_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    src = str(path)
    doc = load_json_text(_read_text(path), src)
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise InputError("not a QGC plan (fileType must be \"Plan\")", source=src,
                         field="fileType")
    return doc


def _plan_missions(doc: dict[str, Any], src: str) -> MissionSet:
    return MissionSet(_plan_mission(doc, src), _plan_fence(doc, src), _plan_rally(doc, src))


def read_plan(path: str | os.PathLike[str]) -> MissionSet:
    """A QGroundControl ``.plan``: ``mission`` (plannedHomePosition becomes item 0, then the
    SimpleItems), ``geoFence`` (polygons → 5001/5002, circles → 5003/5004, breachReturn → 5000)
    and ``rallyPoints`` (→ 5100). Complex items (survey, corridor scan…) and the legacy item
    format (``coordinate``) are refused."""
    return _plan_missions(_plan_json(path), str(path))


def _plan_mission(doc: dict[str, Any], src: str) -> Mission:
    m = _get(doc, "mission", dict, src, "")
    home = _get(m, "plannedHomePosition", list, src, "mission")
    if len(home) != 3:
        raise InputError("must be [lat, lon, alt]", source=src,
                         field="mission.plannedHomePosition")
    items = [_item(src, "mission.plannedHomePosition", seq=0, frame=Frame.GLOBAL,
                   command=Cmd.NAV_WAYPOINT,
                   x=_xy_from_json(home[0], 0, src, "mission.plannedHomePosition[0]"),
                   y=_xy_from_json(home[1], 0, src, "mission.plannedHomePosition[1]"),
                   z=_number(home[2], src, "mission.plannedHomePosition[2]"))]
    for i, it in enumerate(_get(m, "items", list, src, "mission")):
        where = f"mission.items[{i}]"
        kind = it.get("type") if isinstance(it, dict) else None
        if isinstance(it, dict) and "coordinate" in it:
            raise InputError("legacy QGC item format (\"coordinate\"), not supported; open and "
                             "save the plan in a current QGroundControl", source=src,
                             field=f"{where}.coordinate")
        if kind != "SimpleItem":
            name = it.get("complexItemType", kind) if isinstance(it, dict) else it
            raise InputError(f"{shown(name)} items are not supported (only SimpleItem); "
                             "convert it to waypoints in the ground station first",
                             source=src, field=where)
        frame = _get(it, "frame", int, src, where)
        params = _get(it, "params", list, src, where)
        if len(params) != 7:
            raise InputError("must have 7 params", source=src, field=f"{where}.params")
        p = [_number(params[k], src, f"{where}.params[{k}]", nullable=True) for k in range(4)]
        xy = [0, 0]
        for k in (0, 1):
            v = params[4 + k]
            xy[k] = 0 if v is None else _xy_from_json(v, frame, src, f"{where}.params[{4 + k}]")
        items.append(_item(src, where, seq=len(items), frame=frame,
                           command=_get(it, "command", int, src, where),
                           autocontinue=int(_get(it, "autoContinue", bool, src, where)),
                           param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=xy[0],
                           y=xy[1], z=_number(params[6], src, f"{where}.params[6]",
                                              nullable=True)))
    return Mission(tuple(items))


def _latlon(v: Any, src: str, where: str) -> tuple[int, int]:
    if not isinstance(v, list) or len(v) < 2:
        raise InputError("must be [lat, lon]", source=src, field=where)
    return (_xy_from_json(v[0], 0, src, f"{where}[0]"), _xy_from_json(v[1], 0, src, f"{where}[1]"))


def _optional(obj: dict[str, Any], key: str, kind: type, src: str, where: str) -> Any:
    """``obj[key]`` if present (of type ``kind``), else an empty ``kind``."""
    return _get(obj, key, kind, src, where) if key in obj else kind()


def _plan_fence(doc: dict[str, Any], src: str) -> Mission:
    fence = _optional(doc, "geoFence", dict, src, "")
    out: list[MissionItem] = []

    def add(where: str, **kw: Any) -> None:
        out.append(_item(src, where, seq=len(out), frame=Frame.GLOBAL,
                         mission_type=MissionType.FENCE, **kw))

    for i, poly in enumerate(_optional(fence, "polygons", list, src, "geoFence")):
        where = f"geoFence.polygons[{i}]"
        inclusion = _get(poly, "inclusion", bool, src, where)
        vertices = _get(poly, "polygon", list, src, where)
        if len(vertices) < 3:
            raise InputError("a polygon needs at least 3 vertices", source=src, field=where)
        cmd = Cmd.FENCE_POLYGON_VERTEX_INCLUSION if inclusion else \
            Cmd.FENCE_POLYGON_VERTEX_EXCLUSION
        for k, v in enumerate(vertices):
            lat, lon = _latlon(v, src, f"{where}.polygon[{k}]")
            add(where, command=cmd, param1=len(vertices), x=lat, y=lon)
    for i, c in enumerate(_optional(fence, "circles", list, src, "geoFence")):
        where = f"geoFence.circles[{i}]"
        circle = _get(c, "circle", dict, src, where)
        lat, lon = _latlon(_get(circle, "center", list, src, f"{where}.circle"), src,
                           f"{where}.circle.center")
        radius = _number(_get(circle, "radius", (int, float), src, f"{where}.circle"), src,
                         f"{where}.circle.radius")
        cmd = Cmd.FENCE_CIRCLE_INCLUSION if _get(c, "inclusion", bool, src, where) else \
            Cmd.FENCE_CIRCLE_EXCLUSION
        add(where, command=cmd, param1=radius, x=lat, y=lon)
    if "breachReturn" in fence:
        br = fence["breachReturn"]
        lat, lon = _latlon(br, src, "geoFence.breachReturn")
        alt = _number(br[2], src, "geoFence.breachReturn[2]") if len(br) > 2 else 0.0
        add("geoFence.breachReturn", command=5000, x=lat, y=lon, z=alt)
    return Mission(tuple(out), MissionType.FENCE)


def _plan_rally(doc: dict[str, Any], src: str) -> Mission:
    out = []
    rally = _optional(doc, "rallyPoints", dict, src, "")
    for i, pt in enumerate(_optional(rally, "points", list, src, "rallyPoints")):
        where = f"rallyPoints.points[{i}]"
        if not isinstance(pt, list) or len(pt) != 3:
            raise InputError("must be [lat, lon, alt]", source=src, field=where)
        lat, lon = _latlon(pt, src, where)
        out.append(_item(src, where, seq=i, frame=Frame.GLOBAL_RELATIVE_ALT,
                         command=Cmd.RALLY_POINT, x=lat, y=lon,
                         z=_number(pt[2], src, f"{where}[2]"), mission_type=MissionType.RALLY))
    return Mission(tuple(out), MissionType.RALLY)


#: QGC's ``AltitudeMode`` (QGroundControlQmlGlobal::AltMode) of the frames that have one.
QGC_ALTITUDE_MODE = {Frame.GLOBAL_RELATIVE_ALT: 1, Frame.GLOBAL_RELATIVE_ALT_INT: 1,
                     Frame.GLOBAL: 2, Frame.GLOBAL_INT: 2, Frame.GLOBAL_TERRAIN_ALT: 4,
                     Frame.GLOBAL_TERRAIN_ALT_INT: 4}


def _plan_item(it: MissionItem) -> dict[str, Any]:
    row: dict[str, Any] = {}
    if it.frame in QGC_ALTITUDE_MODE and is_nav_command(it.command):
        row.update(AMSLAltAboveTerrain=None, Altitude=_json_f32(it.z),
                   AltitudeMode=QGC_ALTITUDE_MODE[it.frame])
    row.update({
        "autoContinue": bool(it.autocontinue), "command": it.command, "doJumpId": it.seq,
        "frame": it.frame, "type": "SimpleItem",
        "params": [_json_f32(p) for p in it.params]
        + [_json_xy(it.x, it.frame), _json_xy(it.y, it.frame), _json_f32(it.z)]})
    return row


def _same_item(a: MissionItem, b: MissionItem) -> bool:
    """``a`` is ``b`` moved: equal but for ``seq``, and for a ``DO_JUMP`` its target."""
    if a.command == b.command == Cmd.DO_JUMP:
        a = replace(a, param1=b.param1)
    return a.with_seq(b.seq) == b


def _template_items(ms: MissionSet, like: dict[str, Any], src: str) -> list[dict[str, Any]]:
    """The output items, each one still in the template (in order) written as the template
    wrote it (its own keys, its param text) but numbered afresh, the others as new items."""
    old = _plan_mission(like, src).items[1:]
    rows = like["mission"]["items"]
    out = []
    k = 0
    for it in ms.mission.items[1:]:
        j = next((j for j in range(k, len(old)) if _same_item(it, old[j])), None)
        if j is None:
            out.append(_plan_item(it))
            continue
        row = dict(rows[j])
        if it != old[j].with_seq(it.seq):
            row["params"] = _plan_item(it)["params"]
        row["doJumpId"] = it.seq
        out.append(row)
        k = j + 1
    return out


def plan_document(ms: MissionSet, *, like: PlanTemplate | None = None) -> dict:
    """The ``.plan`` JSON document of ``ms`` (item 0 of the mission is plannedHomePosition).

    ``like``: the plan ``ms`` came from. Every key it has is kept (``firmwareType``,
    ``vehicleType``, ``cruiseSpeed``, ``hoverSpeed``, ``globalPlanAltitudeMode``, anything
    unknown), items still in the mission keep their own keys and text, and the home, fence and
    rally points are written exactly as read while they are unchanged."""
    if not ms.mission.items:
        raise ValueError("a .plan needs a home item (mission item 0)")
    home = ms.mission.items[0]
    new_home = [_json_xy(home.x, 0), _json_xy(home.y, 0), _json_f32(home.z)]
    fence = {"version": 2, **_fence_shapes(ms.fence)}
    rally = {"version": 2, "points": [[_json_xy(p.x, 0), _json_xy(p.y, 0), _json_f32(p.z)]
                                      for p in ms.rally]}
    if like is None:
        return {
            "fileType": "Plan", "groundStation": "companion", "version": 1,
            "mission": {"version": 2, "firmwareType": 3, "vehicleType": 1,
                        "cruiseSpeed": 15, "hoverSpeed": 5,
                        "items": [_plan_item(it) for it in ms.mission.items[1:]],
                        "plannedHomePosition": new_home},
            "geoFence": fence, "rallyPoints": rally}
    doc = like.document()
    before = _plan_missions(doc, "template")
    mission = doc["mission"]
    mission["items"] = _template_items(ms, doc, "template")
    if not _same_item(home, before.mission[0]):
        mission["plannedHomePosition"] = new_home
    if ms.fence != before.fence:
        doc["geoFence"] = fence
    if ms.rally != before.rally:
        doc["rallyPoints"] = rally
    return doc


def _json_f32(v: float) -> float | None:
    return None if math.isnan(v) else short_f32(v)


def _fence_shapes(fence: Mission) -> dict[str, Any]:
    polygons: list[dict[str, Any]] = []
    circles: list[dict[str, Any]] = []
    out: dict[str, Any] = {"polygons": polygons, "circles": circles}
    i = 0
    items = fence.items
    while i < len(items):
        it = items[i]
        if it.command in (5001, 5002):
            n = int(it.param1)
            run = items[i:i + n]
            if n < 3 or len(run) < n or any(v.command != it.command or v.param1 != it.param1
                                            for v in run):
                raise ValueError(f"fence item {i}: polygon of {it.param1} vertices is broken")
            polygons.append({"inclusion": it.command == 5001, "version": 1,
                             "polygon": [[_json_xy(v.x, 0), _json_xy(v.y, 0)] for v in run]})
            i += n
            continue
        if it.command in (5003, 5004):
            circles.append({"inclusion": it.command == 5003, "version": 1,
                            "circle": {"center": [_json_xy(it.x, 0), _json_xy(it.y, 0)],
                                       "radius": short_f32(it.param1)}})
        elif it.command == 5000:
            out["breachReturn"] = [_json_xy(it.x, 0), _json_xy(it.y, 0), _json_f32(it.z)]
        else:
            raise ValueError(f"fence item {i}: command {it.command} is not a fence item")
        i += 1
    return out


def fence_names(fence: Mission) -> list[str]:
    """What a user calls each boundary of a fence list, in list order (breach return points
    are no boundary): ``"the inclusion polygon of fence items 0–3 (geoFence.polygons[0])"``,
    its items and its place in a ``.plan``."""
    names = []
    counts = {"polygons": 0, "circles": 0}
    i = 0
    while i < len(fence):
        it = fence[i]
        kind = "inclusion" if it.command in (5001, 5003) else "exclusion"
        if it.command in (5001, 5002):
            n = max(1, int(it.param1)) if math.isfinite(it.param1) else 1
            shape, items = "polygons", f"fence items {i}–{i + n - 1}"
        elif it.command in (5003, 5004):
            n, shape, items = 1, "circles", f"fence item {i}"
        else:
            i += 1
            continue
        names.append(f"the {kind} {shape[:-1]} of {items} (geoFence.{shape}[{counts[shape]}])")
        counts[shape] += 1
        i += n
    return names


def write_plan(ms: MissionSet, path: str | os.PathLike[str], *,
               like: PlanTemplate | None = None) -> Path:
    return atomic_write_text(path, json.dumps(plan_document(ms, like=like), indent=4) + "\n")


# --- QGC WPL 110 .waypoints --------------------------------------------------------------------
WPL_HEADER = "QGC WPL 110"


def read_waypoints(path: str | os.PathLike[str]) -> Mission:
    """QGC WPL 110: a header line, then per item ``seq current frame command p1 p2 p3 p4 x y z
    autocontinue`` separated by tabs (or spaces). x/y are read as exact decimals. Blank lines
    and ``#`` comment lines are skipped (as pymavlink and MAVProxy do); CRLF line ends are
    read like LF."""
    src = str(path)
    lines = _read_text(path).splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        raise InputError(f"first line must be {WPL_HEADER!r}", source=src, field="line 1")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        where = f"line {n}"
        cols = line.split()
        if len(cols) != 12:
            raise InputError(f"expected 12 columns, got {len(cols)}", source=src, field=where)
        if max(len(c) for c in cols) > MAX_NUMBER_CHARS:
            raise InputError(f"a column longer than {MAX_NUMBER_CHARS} characters", source=src,
                             field=where)
        try:
            seq, current, frame, command = (int(c) for c in cols[:4])
            params = [float(c) for c in cols[4:8]]
            x, y = (decimal_text_to_int(c, xy_decimals(frame)) for c in cols[8:10])
            z = float(cols[10])
            autocontinue = int(cols[11])
        except (ValueError, InvalidOperation) as e:
            raise InputError(f"bad number: {cut(str(e))}", source=src, field=where) from None
        if seq != len(items):
            raise InputError(f"seq {seq} out of order (expected {len(items)})", source=src,
                             field=where)
        items.append(_item(src, where, seq=seq, frame=frame, command=command, current=current,
                           autocontinue=autocontinue, param1=params[0], param2=params[1],
                           param3=params[2], param4=params[3], x=x, y=y, z=z))
    return Mission(tuple(items))


def waypoints_text(mission: Mission) -> str:
    rows = [WPL_HEADER]
    for it in mission:
        d = xy_decimals(it.frame)
        rows.append("\t".join([str(it.seq), str(it.current), str(it.frame), str(it.command),
                               *(_f32_text(p) for p in it.params),
                               int_to_decimal_text(it.x, d), int_to_decimal_text(it.y, d),
                               _f32_text(it.z), str(it.autocontinue)]))
    return "\n".join(rows) + "\n"


def write_waypoints(mission: Mission, path: str | os.PathLike[str]) -> Path:
    if mission.mission_type != MissionType.MISSION:
        raise ValueError(".waypoints files hold only the mission, not fence or rally items")
    return atomic_write_text(path, waypoints_text(mission))


# --- lossless JSON item dump (backups) ---------------------------------------------------------
ITEMS_FORMAT = "companion-mission-items"


def items_document(ms: MissionSet, *, like: PlanTemplate | None = None,
                   **meta: Any) -> dict[str, Any]:
    """Every field of every item, floats as float32 hex so NaN and -0.0 survive; ``like``
    (the ``.plan`` the items came from) is kept whole under ``plan``."""
    def row(it: MissionItem) -> list[Any]:
        return [float.hex(v) if isinstance(v, float) else v
                for v in (getattr(it, f) for f in FIELDS)]
    plan = {} if like is None else {"plan": like.document()}
    return {"format": ITEMS_FORMAT, "version": 1, **meta, **plan, "fields": list(FIELDS),
            **{t.name.lower(): [row(it) for it in ms.by_type(t)] for t in MissionType}}


def read_items_json(path: str | os.PathLike[str]) -> MissionSet:
    return _read_items_file(path).missions


def _read_items_file(path: str | os.PathLike[str]) -> MissionFile:
    src = str(path)
    doc = load_json_text(_read_text(path), src)
    if not isinstance(doc, dict) or doc.get("format") != ITEMS_FORMAT:
        raise InputError(f"not a {ITEMS_FORMAT} file", source=src, field="format")
    template = None
    if "plan" in doc:
        if not isinstance(doc["plan"], dict) or doc["plan"].get("fileType") != "Plan":
            raise InputError("must be a QGC plan document", source=src, field="plan")
        _plan_missions(doc["plan"], f"{src}: plan")
        template = PlanTemplate(json.dumps(doc["plan"]))
    if doc.get("fields") != list(FIELDS):
        raise InputError(f"must be {list(FIELDS)}", source=src, field="fields")
    lists = []
    for t in MissionType:
        key = t.name.lower()
        rows = _optional(doc, key, list, src, "")
        items = []
        for i, r in enumerate(rows):
            where = f"{key}[{i}]"
            if not isinstance(r, list) or len(r) != len(FIELDS):
                raise InputError(f"must be a list of {len(FIELDS)} values", source=src,
                                 field=where)
            try:
                kw = {f: float.fromhex(v) if isinstance(v, str) else v
                      for f, v in zip(FIELDS, r, strict=True)}
            except (ValueError, OverflowError) as e:
                raise InputError(cut(str(e)), source=src, field=where) from None
            items.append(_item(src, where, **kw))
        try:
            lists.append(Mission(tuple(items), t))
        except ValueError as e:
            raise InputError(str(e), source=src, field=key) from None
    return MissionFile(MissionSet(*lists), template)


def write_items_json(ms: MissionSet, path: str | os.PathLike[str], *, private: bool = False,
                     **meta: Any) -> Path:
    """The item dump; ``private`` for backups and state records (mode 0600, directories made
    as needed: they are companion's own)."""
    return atomic_write_text(path, json.dumps(items_document(ms, **meta), indent=1) + "\n",
                             private=private)


# --- by suffix ---------------------------------------------------------------------------------
def _unknown_suffix(path: str | os.PathLike[str]) -> InputError:
    return InputError(f"unknown mission file type {Path(path).suffix.lower()!r} (want one of "
                      f"{', '.join(SUFFIXES)})", source=str(path))


def read_mission_file(path: str | os.PathLike[str]) -> MissionFile:
    """Read a ``.plan``, ``.waypoints`` (mission only) or ``.json`` item dump, with the
    plan's other contents for writing it back (:func:`write_file` ``like=``)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".plan":
        doc = _plan_json(path)
        return MissionFile(_plan_missions(doc, str(path)), PlanTemplate(json.dumps(doc)))
    if suffix == ".waypoints":
        return MissionFile(MissionSet(read_waypoints(path)))
    if suffix == ".json":
        return _read_items_file(path)
    raise _unknown_suffix(path)


def read_file(path: str | os.PathLike[str]) -> MissionSet:
    """Read a ``.plan``, ``.waypoints`` (mission only) or ``.json`` item dump."""
    return read_mission_file(path).missions


def write_file(ms: MissionSet, path: str | os.PathLike[str], *,
               like: PlanTemplate | None = None) -> Path:
    """Write by suffix; ``.waypoints`` refuses a non-empty fence or rally list (it cannot hold
    them) rather than dropping them silently. ``like``: the plan ``ms`` was read from, whose
    other contents a ``.plan`` or ``.json`` keeps."""
    suffix = Path(path).suffix.lower()
    if suffix == ".plan":
        return write_plan(ms, path, like=like)
    if suffix == ".waypoints":
        if ms.fence.items or ms.rally.items:
            raise InputError("a .waypoints file cannot hold fence or rally items; use .plan",
                             source=str(path))
        return write_waypoints(ms.mission, path)
    if suffix == ".json":
        return atomic_write_text(
            path, json.dumps(items_document(ms, like=like), indent=1) + "\n")
    raise _unknown_suffix(path)
