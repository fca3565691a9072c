# A crowded table for touch: seven small seeded objects (footprints 4-7 cm, two of
# them hidden from the cameras) packed 3 cm apart, so that the hand works beside
# one object while turning near another. Built as a hard case for issue 12: on
# the controller before the leave-before-turning rule, a half turn made at a
# contact swung the finger through the tall cylinder random_2 (13.5 mm pushed in
# `--budget 40`; 2.3 mm with the rule).
name: tabletop_crowded
description: seven small seeded random objects, two hidden from vision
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
  seed: 101
  count: 7
  shapes: [box, cylinder, ellipsoid]
  footprint: [0.04, 0.07]
  height: [0.05, 0.14]
  gap: 0.03
  density: 400.0
  hidden: 2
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
  strategy: stc
  delta: 0.9
