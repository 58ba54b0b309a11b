"""A deterministic fixed-wing simulator calibrated against ArduPlane SITL (issue 5).

``flight`` is the point-mass airframe, ``guidance`` the ArduPlane-like L1/waypoint/altitude
logic, ``mission_runner`` flies a list of mission items, ``metrics`` compares a flown track with
planned pieces, ``guidance_plan`` derives planning settings from the autopilot's parameters.
Pure: no I/O, no clock.
"""
