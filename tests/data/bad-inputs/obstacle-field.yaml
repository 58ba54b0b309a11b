name: two blocks
obstacles:
  - {x: 100, y: 50, radius: 20, height: 60}
fences:
  - {type: exclusion_circle, center: [300, 0], radius: 30}
