"""The ``companion plan --json`` document (companion/commands/report.py) is the plan written the
plain way: every transition's numbers ``round(x, 6)``, every piece's ``to_dict``; the cheaper
ways the module builds it (whole-number coordinates divided instead of rounded, the path's own
dicts for a transition's pieces) change no byte of it."""

from __future__ import annotations

import math
import struct

import orjson
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.commands.report import _rounder, plan_document
from companion.errors import CompanionError
from companion.planning.combined import plan
from companion.planning.vehicle import Vehicle

from .strategies import waypoint_sets


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


#: coordinates as files write them (a few decimals), ties of the sixth decimal (k/128 and
#: (k + ½)·10⁻⁶ and their neighbours), and any double at all
coordinates = st.one_of(
    st.integers(-10**9, 10**9).map(lambda k: k / 1000),
    st.integers(-10**12, 10**12).map(lambda k: k / 10**6),
    st.integers(-10**9, 10**9).map(lambda k: (2 * k + 1) / 128),
    st.integers(-10**12, 10**12).map(lambda k: (k + 0.5) / 1e6).flatmap(
        lambda t: st.sampled_from([t, math.nextafter(t, math.inf), math.nextafter(t, -math.inf)])),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-7, -1e-7, 5e-7, 1e15, -1e15, 2.0**51 / 1e6, 1e300, 5e-324]),
)


@settings(max_examples=3000, deadline=None)
@given(st.tuples(coordinates, coordinates, coordinates))
def test_vectors_are_rounded_as_round_rounds_them_bit_for_bit(v):
    got = _rounder()(v)
    assert [_bits(c) for c in got] == [_bits(round(c, 6)) for c in v]


def _plain_document(p) -> dict:
    """The document written the plain way (the reference the module's cheaper ways must equal)."""
    transitions = []
    for i, tr in enumerate(p.transitions, start=1):
        c = tr.corner
        transitions.append({
            "waypoint": i, "kind": tr.kind.value,
            "w1": [round(x, 6) for x in c.w1], "w2": [round(x, 6) for x in c.w2],
            "w3": [round(x, 6) for x in c.w3],
            "radius_m": round(tr.radius_m, 6), "closest_m": round(tr.closest_m, 6),
            "d_gamma_m": None if tr.d_gamma_m is None else round(tr.d_gamma_m, 6),
            "planar": tr.planar, "pieces": [piece.to_dict() for piece in tr.pieces]})
    return {"length_m": round(p.length_m, 6), "flight_time_s": round(p.flight_time_s, 6),
            "kinds": [k.value for k in p.kinds], "rh_m": round(p.vehicle.rh_m, 6),
            "rv_m": round(p.vehicle.rv_m, 6), "sensor_range_m": p.sensor_range_m,
            "transitions": transitions, "path": [piece.to_dict() for piece in p.path.pieces]}


@settings(max_examples=80, deadline=None)
@given(waypoint_sets(min_size=3, max_size=9), st.sampled_from([0, 3, 6]),
       st.floats(10.0, 150.0))
def test_the_document_is_the_plan_written_the_plain_way(points, decimals, sensor_range):
    """Byte for byte, for waypoints with few decimals (rounded as files write them) and
    with any."""
    if decimals:
        points = [tuple(round(c, decimals) for c in w) for w in points]
    try:
        p = plan(points, Vehicle(18.0, 1.2002), sensor_range)
    except CompanionError:  # e.g. a zero-length leg after rounding, no feasible transition
        return
    assert orjson.dumps(plan_document(p)) == orjson.dumps(_plain_document(p))


def test_a_transitions_pieces_are_the_paths_own():
    p = plan([(0, 0, 0), (200, 200, 100), (500, -500, 150), (800, 500, 150)],
             Vehicle(18.0, 1.2002), 80.0)
    doc = plan_document(p)
    for tr, k, d in zip(p.transitions, p.first_pieces, doc["transitions"]):
        assert d["pieces"] == [piece.to_dict() for piece in tr.pieces]
        assert all(a is b for a, b in zip(d["pieces"], doc["path"][k:]))


def test_a_tie_of_the_sixth_decimal_is_rounded_to_even_as_round_rounds_it():
    assert _rounder()((0.0078125, -0.0078125, 1.0))[:2] == [0.007812, -0.007812]
