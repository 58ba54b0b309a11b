# The demo mission is stored on the vehicle at boot; 30 % of the messages in each direction
# are lost, 5 % arrive twice (seeded).
seed: 31
mission: ../../missions/demo.plan
link: {drop: 0.3, duplicate: 0.05}
