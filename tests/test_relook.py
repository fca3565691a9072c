"""Re-observation in the closed loop: a displaced object's cells move in the grid after the re-look."""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from scenex_drake.sim.closed_loop import build_closed_loop
from scenex_drake.sim.scenario import Fixation, load_scenario
from scenex_drake.sim.vision import object_footprints
from scenex_drake.sim.vision_sim import run_vision_phase
from scenex_drake.vision.sequencing import Look

# a 5 x 5 patch of 3 cm cells with one visible box on it, looked at once
SCENE = """
name: relook_test
description: one visible box on a small grid (re-look test)
plant:
  time_step: 0.001
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: lagged
robot:
  base_position: [0.0, 0.0, 0.75]
  iiwa_q0: [0.4467, 0.6059, 0.0315, -1.5878, -0.0219, 0.9483, 0.4853]
table: {length: 0.8, width: 0.9, thickness: 0.04, height: 0.75, center: [0.55, 0.0]}
objects:
  - {name: box, shape: box, size: [0.04, 0.04, 0.06], position: [0.50, 0.18], mass: 0.3,
     color: [0.8, 0.3, 0.2, 1.0]}
head:
  base_position: [1.3, 0.0, 1.3]
  base_yaw: 3.141592653589793
  fixations:
    - point: [0.50, 0.18, 0.78]
grid: {origin: [-0.10, 0.12], extent: [0.15, 0.15], coarse_cell: 0.03, fine_factor: 3}
exploration: {strategy: stc, budget: 0, fingertip_height: 0.02, reach_radius: 0.78, reach_inner_radius: 0.45}
meshcat: {port: 0, record: false}
"""


def test_a_displaced_objects_cells_move_in_the_grid_after_the_relook():
    scenario = load_scenario(data=SCENE)
    loop = build_closed_loop(scenario, None, budget=0)
    diagram, station = loop.diagram, loop.station
    context = diagram.CreateDefaultContext()
    run_vision_phase(diagram, context, station, loop.vision, scenario, progress=False)
    est = loop.grid_estimator
    e_ctx = est.GetMyContextFromRoot(context)
    sim = Simulator(diagram, context)
    sim.AdvanceTo(context.get_time() + 0.1)            # the estimator takes the vision grid
    spec = scenario.grid.fine_spec()
    obj = station.object_configs[0]
    old = object_footprints(scenario, spec, [obj])["box"]
    before = est.grids_from_context(e_ctx).fine
    assert before.observed[old].mean() > 0.8 and (before.prob()[old] > 0.5).mean() > 0.8

    # the hand pushed it 5 cm along +y (across the line of sight: along it, towards the
    # head at +x, the box would shadow the cells it left, and they would rightly stay unknown)
    moved = dataclasses.replace(obj, position=[obj.position[0], obj.position[1] + 0.05])
    new = object_footprints(scenario, spec, [moved])["box"]
    plant = station.plant
    p_ctx = plant.GetMyMutableContextFromRoot(context)
    body = station.object_body("box")
    X = body.EvalPoseInWorld(p_ctx)
    plant.SetFreeBodyPose(p_ctx, body, RigidTransform(X.rotation(), X.translation() + [0.0, 0.05, 0.0]))
    seq = loop.vision.sequencer
    point = [0.50, 0.205, 0.78]
    look = Look(tuple(scenario.head.pan_tilt(Fixation(point=point))), tuple(point), 0)
    seq.request_looks(seq.GetMyMutableContextFromRoot(context), [look])
    t0 = context.get_time()
    run_vision_phase(diagram, context, station, loop.vision, scenario, progress=False)
    assert context.get_time() - t0 < 1.5                # a re-look costs little simulated time
    sim = Simulator(diagram, context)
    sim.AdvanceTo(context.get_time() + 0.1)
    after = est.grids_from_context(e_ctx).fine
    stats = est.GetOutputPort("relook_stats").Eval(e_ctx)
    assert stats[0] == 1 and stats[1] == 1              # one re-look, one object found moved
    left, entered = old & ~new, new & ~old
    p = after.prob()
    assert np.mean(p[left] < 0.5) > 0.8, p[left]
    assert np.mean(p[entered] > 0.5) > 0.8, p[entered]
    print(f"left: {np.mean(p[left] < 0.5):.2f} free, entered: {np.mean(p[entered] > 0.5):.2f} occupied")
    # the coarse planning grid follows
    coarse = est.grids_from_context(e_ctx).coarse
    grid_belief = est.GetOutputPort("coarse_grid").Eval(e_ctx)
    assert grid_belief.relooks == 1
    np.testing.assert_allclose(grid_belief.prob, coarse.prob())
