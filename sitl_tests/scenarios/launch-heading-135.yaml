# The vehicle stands on the ground, and launches, at 135° (south-east), as a real ArduPlane SITL
# started with --home LAT,LON,ALT,135 does: not toward the demo mission's first waypoint (its
# lead-in, 848 m away at 225°). After the climb-out it turns back to the lead-in, so the first
# corner (the lead-in loop) is come to from the side. sync reads the heading
# (GLOBAL_POSITION_INT.hdg) and forecasts that flight; assuming the launch faces the first
# waypoint, it forecast the loop 4.5 m closer than flown and the worst cross-track 12 m smaller.
home: {lat: -35.3632622, lon: 149.1652374, alt: 584.0, heading: 135}
