"""A deterministic fixed-wing simulator calibrated against ArduPlane SITL (issue 5).

``flight`` is the point-mass airframe, ``guidance`` the ArduPlane-like L1/waypoint/altitude
logic, ``mission_runner`` flies a list of mission items. (Planning settings from the autopilot's
parameters are :mod:`companion.geometry.guidance_plan`, and flown tracks are compared with the
plan by :mod:`companion.geometry.tracking`; the simulator's tests use both.)
Pure: no I/O, no clock.
"""
