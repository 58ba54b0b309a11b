"""A deterministic fixed-wing simulator calibrated against ArduPlane SITL (issue 5).

``flight`` is the point-mass airframe, ``guidance`` the ArduPlane-like L1/waypoint/altitude
logic, ``mission_runner`` flies a list of mission items, ``metrics`` compares a flown track with
planned pieces. (Planning settings from the autopilot's parameters are
:mod:`companion.geometry.guidance_plan`, which the simulator's tests fly.)
Pure: no I/O, no clock.
"""
