# The real-world demo of Sec. VIII-B in simulation: three objects on a table, the
# third hidden from the cameras (perception role off) so that only touch finds it.
# The head fixates the two visible objects (the paper selects those fixations by
# hand). Grid: 10 x 18 coarse planning cells of 3 cm (180 cells) over the part of
# the table the finger can sweep: every cell centre lies 0.46-0.78 m from the iiwa
# base, where IK finds the finger-down pose for all four pad directions (nearer
# than ~0.45 m the elbow limit forbids it). Fine stereo grid 1 cm (factor 3).
name: tabletop_paper_demo
description: three objects, one hidden from vision (Bohg et al. 2010, Sec. VIII-B)
duration: 2.0
random_seed: 0
plant:
  time_step: 0.002
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: lagged
# the only continuous state is the arm controller's integral term; explicit Euler
# steps it once per 2 ms plant step instead of RK3's three stages, each of which
# re-evaluated the joint reference (same measurements; ~17 % less CPU in the loop)
simulator:
  integration_scheme: explicit_euler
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
  - name: red_box
    shape: box
    size: [0.07, 0.09, 0.10]
    position: [0.56, 0.13]
    yaw: 0.3
    color: [0.85, 0.15, 0.12, 1.0]
    mass: 0.8
  - name: green_cylinder
    shape: cylinder
    size: [0.04, 0.12]
    position: [0.66, -0.13]
    color: [0.15, 0.65, 0.2, 1.0]
    mass: 0.6
  - name: hidden_cylinder
    shape: cylinder
    size: [0.035, 0.08]
    position: [0.53, -0.06]
    color: [0.2, 0.3, 0.85, 1.0]
    mass: 0.6
    visible: false
head:
  base_position: [1.3, 0.0, 1.3]
  base_yaw: 3.141592653589793
  fixations:
    - point: [0.56, 0.13, 0.80]
    - point: [0.66, -0.13, 0.81]
touch:
  seed: 0  # pinned, see exploration.seed
stereo:
  width: 640
  height: 480
  fx: 540.0
  near: 0.1
  far: 3.0
  baseline: 0.093
grid:
  origin: [-0.10, -0.27]
  extent: [0.30, 0.54]
  coarse_cell: 0.03
  fine_factor: 3
exploration:
  strategy: stc
  # pinned, with touch.seed, to the seeds the README's demo figures were measured
  # with; delete both to derive them from random_seed (sim/seeds.py)
  seed: 0
  budget: 300
  fingertip_height: 0.02
  reach_radius: 0.78
  reach_inner_radius: 0.45
meshcat:
  port: 0
  record: false
