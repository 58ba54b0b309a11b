"""``tools/record_real_flight.py``'s parts that need no SITL: the calibration flight's mission
written to fly again, and the ``--fast`` digest's holding and interpolation of the messages
onto ATTITUDE's rows."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.mission.convert import Home
from companion.mission.formats import read_file
from companion.mission.model import Cmd
from tests.test_sim_calibration import FIT, HELD_OUT
from tools import record_real_flight as rec

FLIGHTS = Path(__file__).resolve().parent / "data" / "arduplane_sitl_flights.json"


@pytest.mark.parametrize("flight", ["B40_c2_wpr50_L1p7", "loiter_all_arcs_d40"])
def test_a_fit_flights_mission_is_its_stored_items_after_home_and_a_takeoff(
        flight: str, tmp_path: Path) -> None:
    assert flight in FIT
    doc = json.loads(FLIGHTS.read_text())
    f = doc["flights"][flight]
    items = list(read_file(rec.calibration_mission(flight, tmp_path / "m.waypoints")).mission)
    assert [it.command for it in items[:2]] == [Cmd.NAV_WAYPOINT, Cmd.NAV_TAKEOFF]
    assert items[1].z == 100.0 and items[-1].command == Cmd.NAV_RETURN_TO_LAUNCH
    stored = items[f["first_seq"]:-1]
    assert len(stored) == len(f["items"])
    home = Home(*doc["home"])
    for it, row in zip(stored, f["items"], strict=True):
        assert it.seq >= f["first_seq"] and it.command == row[0]
        assert [it.param1, it.param2, it.param3, it.param4] == pytest.approx(row[1:5], abs=1e-4)
        # the place is the stored ENU point's, to the 1e-7° the item holds; seen at home's
        # altitude it lies up to 8 cm off (the frame's up leans from the plumb line 2 km out)
        assert home.to_global(tuple(row[5:8]), it.frame)[:2] == (it.x, it.y)
        e, n = home.east_north(it)
        assert math.hypot(e - row[5], n - row[6]) < 0.1
        assert it.z == pytest.approx(row[7], abs=1e-3)


def test_a_held_out_flights_mission_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="held out"):
        rec.calibration_mission(HELD_OUT[3], tmp_path / "m.waypoints")
    assert not (tmp_path / "m.waypoints").exists()


def test_held_is_the_last_value_at_or_before_each_time() -> None:
    table = [(10.0, 1.0, 2.0), (30.0, 3.0, 4.0), (20.0, 5.0, 6.0)]  # out of order
    out = rec._held(table, np.array([5.0, 10.0, 25.0, 30.0, 99.0]), 2)
    assert np.isnan(out[0]).all()
    assert out[1:].tolist() == [[1.0, 2.0], [5.0, 6.0], [3.0, 4.0], [3.0, 4.0]]
    assert np.isnan(rec._held([], np.array([1.0]), 3)).all()


def test_the_fast_rows_hold_each_message_and_interpolate_the_accelerometer() -> None:
    att = [(t, 10.0, 2.0, 0.0, 0.0, 1.0, 0.0) for t in range(1000, 1101, 20)]
    nav = [(1000, 30.0, 0.5, 4.0), (1050, 35.0, 0.4, 5.0)]
    hud = [(1000, 22.0, 23.0, 50, 1.0), (1080, 21.0, 22.0, 60, -1.0)]
    pos = [(t, 0, 0, 100.0 + (t - 1000) / 10.0, 0, 0, 0, 3) for t in range(1000, 1101, 50)]
    fast = {k: [] for k in ("servo", "RAW_IMU", "SCALED_IMU", "HIGHRES_IMU", "aoa", "pid1",
                            "pid2", "sim")}
    fast["servo"] = [(1000.0, 1500, 1400, 1300, 1600), (1060.0, 1510, 1410, 1310, 1610)]
    fast["RAW_IMU"] = [(1000.0, 0.0, 0.0, -9.80665), (1100.0, 0.0, 0.0, -2 * 9.80665)]
    fast["pid2"] = [(1000, 7.0, 1.0, 2.0, 3.0, 4.0)]
    rows = rec._fast_rows(att, nav, hud, pos, fast, 1000, 1100)
    assert [r[0] for r in rows] == list(range(1000, 1101, 20))
    assert all(len(r) == len(rec.FAST_COLUMNS) for r in rows)
    col = {k: [r[i] for r in rows] for i, k in enumerate(rec.FAST_COLUMNS)}
    assert col["nav_pitch"] == ["4.00", "4.00", "4.00", "5.00", "5.00", "5.00"]
    assert col["ele"] == ["1400", "1400", "1400", "1410", "1410", "1410"]
    assert col["nz"] == ["1.000", "1.200", "1.400", "1.600", "1.800", "2.000"]
    assert col["thr"] == ["50", "50", "50", "50", "60", "60"]
    assert col["u"][-1] == "110.00" and col["seq"] == ["3"] * 6
    assert col["pq_des"] == ["7.00"] * 6 and col["aoa"] == [""] * 6  # never came: empty
