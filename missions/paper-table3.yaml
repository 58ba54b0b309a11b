# Hota & Ghose 2017, Table 3: five waypoints, the Table 2 vehicle, γ at 40 m.
# Run with --transition simple|gamma1|gamma2|loop to reproduce each row.
name: paper-table-3
frame: local
vehicle:
  airspeed: 18.0
  max_load_factor: 1.2002
sensor_range: 40.0
waypoints:
  - [0, 0, 0]
  - [200, 200, 100]
  - [500, -500, 50]
  - [800, 500, 150]
  - [-200, 350, 100]
