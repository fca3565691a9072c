# A hard table for touch (issue 12): a tall, light box (25 cm, 150 g) with a
# small cylinder hidden behind it from the head's view, a light ellipsoid whose
# round side rolls at the least touch (its vertical semi-axis equals a horizontal
# one: a spheroid on its side), and a 5 cm cube of 60 g. Touch has to feel these
# without pushing them around, and the re-looks have to notice what moved.
name: tabletop_hard
description: tall light box with an object behind it, a rolling spheroid, a light cube
duration: 2.0
random_seed: 11
simulator:
  integration_scheme: explicit_euler
robot:
  base_position: [0.0, 0.0, 0.75]
  iiwa_q0: [0.4467, 0.6059, 0.0315, -1.5878, -0.0219, 0.9483, 0.4853]
table:
  length: 0.8
  width: 0.9
  height: 0.75
  center: [0.55, 0.0]
objects:
  - name: tall_box
    shape: box
    size: [0.05, 0.08, 0.25]
    position: [0.68, 0.05]
    color: [0.9, 0.6, 0.1, 1.0]
    mass: 0.15
  - name: behind_cylinder
    shape: cylinder
    size: [0.025, 0.07]
    position: [0.55, 0.06]
    color: [0.2, 0.3, 0.85, 1.0]
    mass: 0.2
    visible: false
  - name: rolling_spheroid
    shape: ellipsoid
    size: [0.045, 0.03, 0.03]
    position: [0.58, -0.16]
    color: [0.7, 0.2, 0.7, 1.0]
    mass: 0.08
  - name: light_cube
    shape: box
    size: [0.05, 0.05, 0.05]
    position: [0.70, -0.05]
    yaw: 0.5
    color: [0.1, 0.7, 0.7, 1.0]
    mass: 0.06
head:
  base_position: [1.3, 0.0, 1.3]
  base_yaw: 3.141592653589793
  max_fixations: 4
  relook_every: 10
  relook_after_contact: true
grid:
  origin: [-0.10, -0.27]
  extent: [0.30, 0.54]
  coarse_cell: 0.03
  fine_factor: 3
exploration:
  strategy: stc
  # the links keep 1 cm from the segmented objects (planning.clearance)
  link_clearance: 0.01
