# A hard case for touch, not solved yet: a 20 cm pole of 50 g (a cylinder of
# 1.5 cm radius) with a small box hidden behind it, and a low wide box. The pole
# tips over from a sideways force of about 0.05 N at 15 cm (m g r / h), far
# below what the joint torques can tell from their noise; no pad felt the two
# touches before it fell (both were joint-torque contacts). On the controller of 2026-12-21,
# `scenex simulate diagrams/tabletop_tall_pole.yaml --budget 40 --no-record`
# knocked it over at the 7th measurement (120 mm), after two weak joint-torque
# contacts, and the grid ended at 0.956 against vision's 0.982.
name: tabletop_tall_pole
description: a tall thin cylinder that topples easily, a small box hidden behind it, a low wide box
objects:
  - name: pole
    shape: cylinder
    size: [0.015, 0.20]
    position: [0.62, 0.02]
    mass: 0.05
  - name: hidden_box
    shape: box
    size: [0.05, 0.06, 0.06]
    position: [0.53, 0.03]
    mass: 0.1
    visible: false
  - name: low_box
    shape: box
    size: [0.10, 0.07, 0.035]
    position: [0.60, -0.16]
    yaw: 0.3
    mass: 0.15
head:
  relook_every: 10
  relook_after_contact: true
grid:
  origin: [-0.10, -0.27]
  extent: [0.30, 0.54]
