# Bad inputs and what companion must say: exit status, and words the one line of stderr holds.
# {data} is this directory, {missions} the repo's missions/.
- argv: [plan, "{missions}/survey.plan", --airspeed, "0"]
  exit: 2
  says: ["argument", "--airspeed"]
- argv: [plan, "{missions}/survey.plan", --airspeed, "nan"]
  exit: 2
  says: ["--airspeed"]
- argv: [plan, "{missions}/survey.plan", --chord, "0"]
  exit: 2
  says: ["--chord"]
- argv: [plan, "{missions}/paper-table4.yaml", --chord, "-1"]
  exit: 2
  says: ["--chord"]
- argv: [plan, "{missions}/survey.plan", --capacity, "1"]
  exit: 2
  says: ["--capacity"]
- argv: [plan, "{missions}/survey.plan", --acceptance-radius, "300"]
  exit: 2
  says: ["--acceptance-radius"]
- argv: [sim, --scenario, "{data}/scenario-longitude.yaml", --connect, "udpin:127.0.0.1:0", --max-sim-s, "0.1"]
  exit: 2
  says: ["scenario-longitude.yaml", "home.lon", "-210.8"]
- argv: [sim, --scenario, "{data}/scenario-latitude.yaml", --connect, "udpin:127.0.0.1:0", --max-sim-s, "0.1"]
  exit: 2
  says: ["scenario-latitude.yaml", "home.lat"]
- argv: [sim, --scenario, "{data}/scenario-model.yaml", --connect, "udpin:127.0.0.1:0", --max-sim-s, "0.1"]
  exit: 2
  says: ["scenario-model.yaml", "model", "six-dof", "rigid-body", "point-mass"]
- argv: [plan, "{data}/fence-on-leg.plan"]
  exit: 2
  says: ["fence-on-leg.plan", "mission item 5", "item 6", "geoFence.circles[0]"]
- argv: [plan, "{data}/obstacle-field.yaml"]
  exit: 2
  says: ["obstacle-field.yaml", "obstacle-field file", "--obstacles"]
- argv: [plan, "{data}/legacy-item.plan"]
  exit: 2
  says: ["legacy-item.plan", "mission.items[2].coordinate", "legacy QGC item format"]
- argv: [plan, "{missions}/survey.plan", -o, "/nonexistent/dir/x.plan"]
  exit: 2
  says: ["/nonexistent/dir/x.plan", "does not exist"]
