seed: 3
model: six-dof
