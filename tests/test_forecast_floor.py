"""The models' own error against the real plane that ``sync``'s forecast adds in quadrature
(``flight_model.ENCODER_AIRFRAME_REAL_GAP_M``, ``Prediction.expected_rms_m``), measured again
on the flights it was derived from: the instrumented real ArduPlane SITL flights of ``sync``'s
Tracking uploads at the defaults (``tests/data/real-instrumented/``: ``after_defaults``,
``closedloop_defaults``, ``l1radius_defaults``, ``sync_defaults``), each stored mission flown
by the encoder's airframe from the logged state at its first item, the real track's RMS
sideways distance from that flight over the stretch the forecast compares. The forecast is held
to every real flight of sync's uploads in ``tests/test_real_sync_forecast.py`` (none of these
tracks are used there: it compares cross-track against the plan).
"""

from __future__ import annotations

import numpy as np

from companion.autopilot.flight_model import (
    ENCODER_AIRFRAME,
    ENCODER_AIRFRAME_REAL_GAP_M,
    ENCODER_AIRFRAME_STEEP,
    real_plane_gap_m,
)
from tests import instrumented_flights as fl

FIT = ("after_defaults", "closedloop_defaults", "l1radius_defaults", "sync_defaults")


def _gap_m(name: str) -> np.ndarray:
    f = fl.flight(name)
    return fl.track_gap_m(f, fl.closed_loop(f, ENCODER_AIRFRAME), fl.forecast_window(f))


def test_the_gap_is_the_pooled_gap_of_the_defaults_flights() -> None:
    per = [float(np.mean(_gap_m(n) ** 2)) for n in FIT]
    pooled = float(np.sqrt(np.mean(per)))
    assert abs(ENCODER_AIRFRAME_REAL_GAP_M - pooled) <= 0.01, (per, pooled)
    # and no one flight far from it (the gap is the airframe's, not one upload's)
    assert all(0.5 <= np.sqrt(p) <= 1.2 for p in per), per


def test_only_the_defaults_airframe_carries_a_gap() -> None:
    assert real_plane_gap_m(ENCODER_AIRFRAME) == ENCODER_AIRFRAME_REAL_GAP_M
    assert real_plane_gap_m(ENCODER_AIRFRAME_STEEP) == 0.0
