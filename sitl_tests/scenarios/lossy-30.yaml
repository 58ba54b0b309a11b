# 30 % of the messages in each direction are lost, 5 % arrive twice (seeded).
seed: 30
link: {drop: 0.3, duplicate: 0.05}
