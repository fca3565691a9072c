# Sweep test scene: the 5 x 5 cell patch of small_closed_loop.yaml, its hidden box
# replaced by one seeded random object the cameras cannot see (the sweep's seed
# moves and resizes it); the cameras look at the visible cylinder outside the patch.
name: small_random_sweep
description: a 5 x 5 cell patch next to the arm's start cell with one seeded random hidden object (sweep test)
duration: 2.0
plant:
  time_step: 0.001
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: lagged
robot:
  base_position: [0.0, 0.0, 0.75]
  # fingertip 10 cm over the top-left cell centre (0.465, 0.255), finger down, pads facing +x
  iiwa_q0: [0.4467, 0.6059, 0.0315, -1.5878, -0.0219, 0.9483, 0.4853]
  hand_posture: [0.0, -1.4, -1.4, -1.4, -1.4, 0.0, 0.0]
table:
  length: 0.8
  width: 0.9
  thickness: 0.04
  height: 0.75
  center: [0.55, 0.0]
objects:
  - name: visible_cylinder
    shape: cylinder
    size: [0.04, 0.12]
    position: [0.66, -0.13]
    color: [0.15, 0.65, 0.2, 1.0]
    mass: 0.3
random_objects:
  seed: 0
  count: 1
  shapes: [box, cylinder]
  footprint: [0.04, 0.06]
  height: [0.06, 0.10]
  gap: 0.03
  density: 400.0
  hidden: 1
head:
  base_position: [1.3, 0.0, 1.3]
  base_yaw: 3.141592653589793
  fixations:
    - point: [0.66, -0.13, 0.81]
stereo:
  width: 640
  height: 480
  fx: 540.0
  near: 0.1
  far: 3.0
  baseline: 0.093
grid:
  origin: [-0.10, 0.12]
  extent: [0.15, 0.15]
  coarse_cell: 0.03
  fine_factor: 3
exploration:
  strategy: stc
  budget: 3
  fingertip_height: 0.02
  reach_radius: 0.78
  reach_inner_radius: 0.45
meshcat:
  port: 0
  record: false
