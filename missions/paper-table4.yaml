# Hota & Ghose 2017, Table 4, Case B: six waypoints, sensor range 80 m (simple, γ1, simple, γ2).
name: paper-table-4
frame: local
origin: {lat: -35.3632622, lon: 149.1652374, alt: 584.0}
vehicle:
  airspeed: 18.0
  max_load_factor: 1.2002
sensor_range: 80.0
waypoints:
  - [0, 0, 0]
  - [200, 200, 100]
  - [500, -500, 150]
  - [800, 500, 150]
  - [300, 470, 200]
  - [400, 430, 215]
