"""Real missions as users bring them (issue 10): the corpus in tests/data/real-missions/.

For each file, through ``companion plan FILE -o OUT --json`` (the user's path), with every
check computed here from the files' own text (JSON or tab-separated lines, parsed in this
module) and closed-form WGS-84, not from the package's conversions:

- every kept item is bit-identical and in order (DO_JUMP targets: the same item);
- every NAV item that is not smoothed is kept sharp for a reason docs/smoothing-rules.md gives,
  and that reason holds in the file; every smoothed corner turns in several smaller steps;
- DO items fire within 5 m of where they fired before: an item fires where the vehicle reaches
  the NAV item before it (AP_Mission starts the DO items after a NAV item once it completes);
  the output's firing point must be within 5 m of where the output path passes the original
  firing point. DO_LAND_START (no action when passed in sequence) must stay right before the
  same NAV item;
- the reported closest approach of each smoothed corner equals the distance recomputed from
  the written file (to the legs between the new points) within 0.05 m, and every written
  point is where the plan put it.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.cli import main
from companion.mission.formats import read_file, write_file
from companion.pipeline import SmoothingSettings, smooth
from companion.planning.vehicle import Vehicle

CORPUS = Path(__file__).parent / "data" / "real-missions"
FILES = sorted(p for p in CORPUS.iterdir() if p.suffix in (".plan", ".waypoints"))
ROOT = Path(__file__).parent.parent
RULES = ROOT / "docs" / "smoothing-rules.md"
BUNDLED = [ROOT / "missions" / name for name in ("survey.plan", "survey.waypoints", "demo.plan")]

A_M, F = 6378137.0, 1 / 298.257223563
E2 = F * (2 - F)
REL, AMSL, TERRAIN = {3, 6}, {0, 5}, {10, 11}
TAKEOFF, LAND, JUMP, LAND_START, COND_DIST = 22, 21, 177, 189, 114


@dataclass(frozen=True)
class Row:
    """One mission item as the file has it (x, y in degrees for global frames)."""

    frame: int
    command: int
    params: tuple
    x: float
    y: float
    z: float

    def same(self, other: Row) -> bool:
        def eq(a, b):
            return a == b or (a is None and b is None) or (
                isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))
        return (self.frame, self.command) == (other.frame, other.command) and all(
            eq(a, b) for a, b in zip(self.params + (self.x, self.y, self.z),
                                     other.params + (other.x, other.y, other.z)))


def read_rows(path: Path) -> list[Row]:
    """Item 0 (home) and the items, straight from the file's text."""
    if path.suffix == ".plan":
        m = json.loads(path.read_text())["mission"]
        home = m["plannedHomePosition"]
        rows = [Row(0, 16, (0.0, 0.0, 0.0, 0.0), home[0], home[1], home[2])]
        for it in m["items"]:
            p = it["params"]
            rows.append(Row(it["frame"], it["command"], tuple(p[:4]), p[4] or 0.0, p[5] or 0.0,
                            p[6] or 0.0))
        return rows
    rows = []
    for line in path.read_text().splitlines()[1:]:
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        c = line.split("\t")
        rows.append(Row(int(c[2]), int(c[3]), tuple(float(v) for v in c[4:8]), float(c[8]),
                        float(c[9]), float(c[10])))
    return rows


def ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = A_M / math.sqrt(1 - E2 * math.sin(lat) ** 2)
    r = (n + alt_m) * math.cos(lat)
    return (r * math.cos(lon), r * math.sin(lon), (n * (1 - E2) + alt_m) * math.sin(lat))


def where(row: Row, home: Row) -> tuple | None:
    """Earth-centred position of a NAV row (a takeoff without a place: home), or None."""
    if row.frame not in REL | AMSL:
        return None
    lat, lon = (row.x, row.y)
    if (lat, lon) == (0.0, 0.0):
        if row.command != TAKEOFF:
            return None
        lat, lon = home.x, home.y
    return ecef(lat, lon, row.z + home.z if row.frame in REL else row.z)


def is_nav(row: Row) -> bool:
    return row.command < 95


def kept_subsequence(before: list[Row], after: list[Row]) -> dict[int, int]:
    """Original index → output index of every item found unchanged, matched in order."""
    out, j = {}, 0
    for i, row in enumerate(before):
        for k in range(j, len(after)):
            a = after[k]
            if row.same(a) or (row.command == JUMP == a.command and row.params[1:] ==
                               a.params[1:]):
                out[i], j = k, k + 1
                break
    return out


def segment_closest(p, a, b):
    ab = [b[i] - a[i] for i in range(3)]
    t = sum((p[i] - a[i]) * ab[i] for i in range(3)) / (sum(v * v for v in ab) or 1.0)
    t = min(1.0, max(0.0, t))
    return tuple(a[i] + t * ab[i] for i in range(3))


def turn_deg(a, b, c) -> float:
    u = [b[i] - a[i] for i in range(3)]
    v = [c[i] - b[i] for i in range(3)]
    cos = sum(x * y for x, y in zip(u, v)) / (math.hypot(*u) * math.hypot(*v))
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def bracket(i: int, navs: list[int], kept: dict[int, int]) -> tuple[int, int]:
    """Output indices of the kept NAV items before and after the smoothed waypoint ``i``."""
    return (max(kept[n] for n in navs if n < i and n in kept),
            min(kept[n] for n in navs if n > i and n in kept))


def plan(path: Path, out: Path) -> dict:
    """``companion plan PATH -o OUT --json``: its JSON document."""
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        status = main(["plan", str(path), "-o", str(out), "--json"])
    assert status == 0, f"{path.name}: exit {status}"
    return json.loads(text.getvalue())


@dataclass(frozen=True)
class Measured:
    smoothed: int
    sharp: int
    moved_do: int
    worst_do_m: float
    worst_closest_m: float
    worst_point_m: float


def reasons_documented() -> set[str]:
    text = RULES.read_text()
    return {line.split("`")[1] for line in text.splitlines() if line.startswith("- `")}


def check(path: Path, out: Path) -> Measured:
    """Every check of the module docstring on one corpus file, and what it measured."""
    doc = plan(path, out)
    before, after = read_rows(path), read_rows(out)
    home = before[0]
    kept = kept_subsequence(before, after)
    # every non-NAV item, and every NAV item not reported smoothed, is kept, in order
    smoothed = {w["index"] for w in doc["waypoints"]}
    sharp = {w["index"]: w["reason"] for w in doc["sharp"]}
    assert set(kept) >= {i for i in range(len(before)) if i not in smoothed}
    overflown = {w["index"] for w in doc["waypoints"] if w["planned_closest_m"] < 0.01}
    assert set(kept) & smoothed <= overflown  # a loop's point at its waypoint is the same item
    for i, row in enumerate(before):
        if row.command == JUMP:  # the same item at its target
            assert before[int(row.params[0])].same(after[int(after[kept[i]].params[0])])
    navs = [i for i in range(1, len(before)) if is_nav(before[i])]
    documented = reasons_documented()
    for k, i in enumerate(navs):
        row = before[i]
        if i in smoothed:
            assert row.command == 16 and row.params[0] == 0.0 and i not in sharp
            continue
        why = sharp[i]
        assert why in documented
        prev_nav, next_nav = (navs[k - 1] if k else None), (navs[k + 1] if k + 1 < len(navs)
                                                              else None)
        gap_after = before[i + 1:next_nav] if next_nav else before[i + 1:]
        gap_before = before[prev_nav + 1:i] if prev_nav else []
        holds = {
            "takeoff": row.command == TAKEOFF, "landing": row.command == LAND,
            "loiter": row.command in (17, 18, 19, 31), "hold": row.params[0] != 0.0,
            "jump target": any(r.command == JUMP and int(r.params[0]) == i for r in before),
            "landing sequence": any(r.command == LAND_START for r in gap_before),
            "terrain": row.frame in TERRAIN, "start": prev_nav is None,
            "end": next_nav is None, "jump": any(r.command == JUMP for r in gap_after),
            "condition distance": any(r.command == COND_DIST for r in gap_after + gap_before),
            "no position": where(row, home) is None,
            "no leg": any(n is not None and where(before[n], home) is None
                          for n in (prev_nav, next_nav)),
            "unlimited loiter": prev_nav is not None and before[prev_nav].command == 17,
        }
        assert holds.get(why, True), f"{path.name} item {i}: {why!r} does not hold"
    # smoothed corners turn in several smaller steps than the original corner: the turns at
    # the new points between the kept items on either side, near the waypoint
    out_nav = [k for k in range(1, len(after)) if is_nav(after[k])]
    out_pos = {k: where(after[k], after[0]) for k in out_nav}
    for k, i in enumerate(navs):
        if i not in smoothed:
            continue
        a, b, c = (where(before[n], home) for n in (navs[k - 1], i, navs[k + 1]))
        original = turn_deg(a, b, c)
        lo, hi = bracket(i, navs, kept)
        steps = [turn_deg(out_pos[p], out_pos[q], out_pos[r]) for p, q, r in
                 zip(out_nav, out_nav[1:], out_nav[2:])
                 if lo < q < hi and math.dist(out_pos[q], b) < 300.0]
        if original > 5.0:
            assert steps and max(steps) < original, f"{path.name} item {i}"
    # DO items fire where the path passes the place they fired before
    worst_do, moved = 0.0, 0
    polyline = [out_pos[n] for n in out_nav if out_pos[n]]
    for i, row in enumerate(before):
        if is_nav(row) or row.command == JUMP or i == 0:
            continue
        nav_before = max((n for n in navs if n < i), default=None)
        out_nav_before = max((n for n in out_nav if n < kept[i]), default=None)
        if row.command == LAND_START:  # stays right before the landing sequence
            nxt = min(n for n in navs if n > i)
            assert kept[nxt] == min(n for n in out_nav if n > kept[i])
            continue
        if nav_before is None:
            assert out_nav_before is None
            continue
        fired, now = where(before[nav_before], home), where(after[out_nav_before], after[0])
        if before[nav_before].same(after[out_nav_before]):
            continue  # the same kept item: the same place
        passes = min((segment_closest(fired, a, b) for a, b in zip(polyline, polyline[1:])),
                     key=lambda q: math.dist(q, fired))
        worst_do, moved = max(worst_do, math.dist(now, passes)), moved + 1
    assert worst_do <= 5.0, f"{path.name}: a DO item fires {worst_do:.1f} m from its place"
    # reported closest approaches, recomputed from the written file
    worst_closest = 0.0
    for w in doc["waypoints"]:
        i = w["index"]
        lo, hi = bracket(i, navs, kept)
        wp = where(before[i], home)
        run = [out_pos[n] for n in out_nav if lo < n < hi]  # the new points between them
        d = min([math.dist(wp, q) for q in run] + [
            math.dist(wp, segment_closest(wp, a, b)) for a, b in zip(run, run[1:])])
        worst_closest = max(worst_closest, abs(d - w["planned_closest_m"]))
    assert worst_closest < 0.05, f"{path.name}: closest approach off by {worst_closest:.3f} m"
    return Measured(len(smoothed), len(sharp), moved, worst_do, worst_closest,
                    written_point_error(doc, before, after))


def written_point_error(doc: dict, before: list[Row], after: list[Row]) -> float:
    """Largest distance from a written new point to the planned path (``plan --json``: pieces
    in local ENU metres about home). The file's points are taken to ENU with the closed-form
    basis at home; a point's distance to an arc is its distance to the arc's circle."""
    home = after[0]
    lat, lon = math.radians(home.x), math.radians(home.y)
    basis = ((-math.sin(lon), math.cos(lon), 0.0),
             (-math.sin(lat) * math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat)),
             (math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)))
    origin = ecef(home.x, home.y, home.z)

    def local(q):
        return tuple(sum((q[i] - origin[i]) * axis[i] for i in range(3)) for axis in basis)

    def distance(p, piece):
        if piece["type"] == "line":
            return math.dist(p, segment_closest(p, piece["start"], piece["end"]))
        c, nrm, r = piece["center"], piece["normal"], piece["radius"]
        d = [p[i] - c[i] for i in range(3)]
        off = sum(d[i] * nrm[i] for i in range(3))
        in_plane = math.sqrt(max(0.0, sum(v * v for v in d) - off * off))
        return math.hypot(in_plane - r, off)

    new = [r for r in after[1:] if is_nav(r) and not any(r.same(b) for b in before)]
    return max((min(distance(local(where(r, home)), piece) for piece in doc["path"])
                for r in new), default=0.0)


@pytest.mark.parametrize("path", FILES + BUNDLED, ids=[p.name for p in FILES + BUNDLED])
def test_real_mission(path, tmp_path):
    m = check(path, tmp_path / f"out{path.suffix}")
    assert m.smoothed > 0
    assert m.worst_point_m < 0.05


def test_the_corpus_has_the_shapes_users_bring():
    rows = {p.name: read_rows(p) for p in FILES}
    commands = {r.command for rs in rows.values() for r in rs}
    frames = {r.frame for rs in rows.values() for r in rs}
    assert {TAKEOFF, LAND, LAND_START, JUMP, 178, COND_DIST, 17, 18, 31, 20} <= commands
    assert {0, 3, 10} <= frames
    assert any(json.loads(p.read_text())["geoFence"]["polygons"] for p in FILES
               if p.suffix == ".plan")
    assert any(b"\r\n" in p.read_bytes() for p in FILES)
    assert any("\n#" in p.read_text() for p in FILES)
    assert {p.suffix for p in FILES} == {".plan", ".waypoints"}
    homes = [rs[0] for rs in rows.values()]
    assert any(abs(h.y) > 179.9 for h in homes)  # across the antimeridian


@settings(max_examples=12)
@given(st.floats(-89.9, 89.9), st.floats(-180.0, 180.0), st.floats(0.0, 9.0),
       st.floats(0.0, 2 * math.pi))
def test_closest_approaches_hold_anywhere(tmp_path_factory, lat0, lon0, offset_deg, bearing):
    """A mission up to ~1,000 km from its home, anywhere on Earth: the written file's points
    are where the reported closest approaches say."""
    home = (lat0, lon0, 100.0)
    dlat = offset_deg * math.cos(bearing)
    lat_c = max(-88.0, min(88.0, lat0 + dlat))
    scale = 1.0 / max(0.05, math.cos(math.radians(lat_c)))
    lon_c = lon0 + offset_deg * math.sin(bearing) * min(scale, 3.0)
    pts = [(0.001, 0.001), (0.007, 0.005), (0.001, 0.01), (0.008, 0.015), (0.002, 0.021)]
    items = [{"autoContinue": True, "command": 16, "doJumpId": k + 1, "frame": 3,
              "params": [0, 0, 0, None, round(lat_c + a, 7),
                         round((lon_c + b * scale + 180) % 360 - 180, 7), 120.0 + 10 * k],
              "type": "SimpleItem"} for k, (a, b) in enumerate(pts)]
    doc = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
           "mission": {"version": 2, "firmwareType": 3, "vehicleType": 1, "items": items,
                       "plannedHomePosition": list(home)},
           "geoFence": {"version": 2, "circles": [], "polygons": []},
           "rallyPoints": {"version": 2, "points": []}}
    d = tmp_path_factory.mktemp("anywhere")
    src, out = d / "m.plan", d / "out.plan"
    src.write_text(json.dumps(doc))
    vehicle = Vehicle.from_bank(22.0, math.radians(35.0))
    smoothed, result = smooth(read_file(src), SmoothingSettings(
        40.0, vehicle.airspeed_mps, vehicle.max_load_factor))
    write_file(smoothed, out)
    before, after = read_rows(src), read_rows(out)
    written = [where(r, before[0]) for r in after[1:]]
    assert result.waypoints
    for w in result.waypoints:
        wp = where(before[w["index"]], before[0])
        d = min([math.dist(wp, q) for q in written] + [
            math.dist(wp, segment_closest(wp, a, b)) for a, b in zip(written, written[1:])])
        assert abs(d - w["planned_closest_m"]) < 0.05
