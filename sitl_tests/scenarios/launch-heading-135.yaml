# The vehicle stands on the ground, and launches, at 135° (south-east), as a real ArduPlane SITL
# started with --home LAT,LON,ALT,135 does: not toward the demo mission's first waypoint (its
# lead-in, 848 m away at 225°). sync reads the heading (GLOBAL_POSITION_INT.hdg), plans the
# takeoff's climb-out along it (the lead-in becomes a γ) and forecasts that flight. Planned and
# forecast as if launched toward the lead-in, its reversal loop was come to from the side:
# flown 5.7 m off plan, forecast 4.5 m closer than flown, the worst cross-track 26 m.
home: {lat: -35.3632622, lon: 149.1652374, alt: 584.0, heading: 135}
