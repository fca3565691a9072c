# Closed-loop test scene: a 5 x 5 patch of 3 cm cells at the arm's start cell,
# holding a box the cameras cannot see (so touch must find it).
name: small_closed_loop
description: a 5 x 5 cell patch next to the arm's start cell with one box hidden from vision (closed-loop test)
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
  - name: hidden_box
    shape: box
    size: [0.06, 0.06, 0.08]
    position: [0.535, 0.185]
    color: [0.55, 0.35, 0.2, 1.0]  # not blue: blue is the grid's unknown colour
    mass: 0.3
    visible: false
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
  budget: 14
  fingertip_height: 0.02
  reach_radius: 0.78
  reach_inner_radius: 0.45
meshcat:
  port: 0
  record: false
