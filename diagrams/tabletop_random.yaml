# Seeded random tabletop: five objects (boxes, cylinders, ellipsoids) of random
# size, pose and colour, placed without overlap on the reachable part of the
# table; the last one is hidden from the cameras. Same seed, same scene.
name: tabletop_random
description: five seeded random objects, one hidden from vision
duration: 2.0
robot:
  base_position: [0.0, 0.0, 0.75]
  iiwa_q0: [0.4467, 0.6059, 0.0315, -1.5878, -0.0219, 0.9483, 0.4853]
table:
  length: 0.8
  width: 0.9
  height: 0.75
  center: [0.55, 0.0]
random_objects:
  seed: 7
  count: 5
  shapes: [box, cylinder, ellipsoid]
  footprint: [0.05, 0.10]
  height: [0.05, 0.14]
  gap: 0.03
  density: 400.0
  hidden: 1
head:
  base_position: [1.3, 0.0, 1.3]
  base_yaw: 3.141592653589793
  max_fixations: 4
  # re-observation during touch (issue 12 item 6): look again after each contact or
  # block and every 10 measurements; displaced objects' cells move in the grid
  relook_every: 10
  relook_after_contact: true
grid:
  origin: [-0.10, -0.27]
  extent: [0.30, 0.54]
  coarse_cell: 0.03
  fine_factor: 3
exploration:
  strategy: u3
  delta: 0.9
