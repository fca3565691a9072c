"""The closed loop of Algorithm 1 as one Drake Diagram: vision first, then touch.

:func:`build_closed_loop` wires, around the station of ``sim.station``:

* the vision chain of ``sim.vision_sim`` (FixationSequencer driving the head,
  StereoDepth -> Segmentation -> GridProjection), run in simulated time before
  the arm moves (:func:`scenex_drake.sim.vision_sim.run_vision_phase`);
* ``grid_estimator`` (coarse planning grid + fine stereo grid, Eq. 2),
* ``gp_predictor`` (Eqs. 4-7 on the planning grid),
* ``exploration_planner`` (STC / U1-U3, re-plans on contact),
* re-looks (``head.relook_every``, ``head.relook_after_contact``): the
  planner's ``relook_request`` appends a look to the sequencer; the view
  reaches ``grid_estimator`` as GridProjection's ``view_evidence``,
* ``fingertip_controller`` (global IK, a joint trajectory with its velocity
  and acceleration for the iiwa's inverse-dynamics controller),
* ``tactile_array`` -> ``contact_detector`` (Eq. 1, 3) -> ``haptic`` reading,
* with a Meshcat: ``meshcat_overlay`` (grid, GP layers, path, contacts).

The planning grid is expressed in the world's xy plane (the table must be
axis-aligned: ``table.yaw == 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from scenex_drake.core.grid import GridSpec
from scenex_drake.core.planners import make_planner
from scenex_drake.errors import ScenexError
from scenex_drake.planning.clearance import Clearance, link_spheres
from scenex_drake.sim import models as M
from scenex_drake.sim.params import fingertip_ik, gp_config, planner_config, vision_params, world_grid_spec
from scenex_drake.sim.station import Station, build_station
from scenex_drake.sim.touch import add_collision_sensing, add_touch
from scenex_drake.sim.vision import VisionSystems, object_cover, object_footprints
from scenex_drake.sim.vision_sim import add_vision_in_simulator
from scenex_drake.systems.contact_detector import ContactDetector
from scenex_drake.systems.fingertip_controller import FingertipController
from scenex_drake.systems.gp_predictor import GpPredictor
from scenex_drake.systems.grid_estimator import GridEstimator
from scenex_drake.systems.planner import ExplorationPlanner, reachable_cells
from scenex_drake.systems.tactile_array import TactileArray

#: period of the planner, grid estimator and GP predictor (s)
LOOP_PERIOD = 0.02
#: a re-look fixates the touched cell this high above the table top (m): about mid-height
#: of a tabletop object, so the segmentation's seed region holds some of it
RELOOK_HEIGHT = 0.04


@dataclass
class ClosedLoop:
    """The built closed-loop diagram and handles into it."""

    diagram: object
    station: Station
    vision: VisionSystems
    grid_estimator: GridEstimator
    gp_predictor: GpPredictor
    planner: ExplorationPlanner
    controller: FingertipController
    tactile: TactileArray
    detector: ContactDetector
    overlay: object
    world_spec: GridSpec       # planning grid, origin in world xy
    truth: np.ndarray          # true footprints on the planning grid (bool)
    truth_fine: np.ndarray     # true footprints on the fine grid (bool)
    start_cell: tuple
    truth_cover: np.ndarray = None  # planning cells any object reaches into (bool; vision.object_cover)


def build_closed_loop(scenario, meshcat=None, strategy: str | None = None, budget: int | None = None) -> ClosedLoop:
    """Builds the whole exploration diagram for ``scenario``.

    Args:
        scenario: a validated Scenario.
        meshcat: a Meshcat (localhost) to draw the robot and the overlay in, or None.
        strategy: overrides ``scenario.exploration.strategy``.
        budget: overrides ``scenario.exploration.budget``.
    """
    e, t = scenario.exploration, scenario.touch
    budget = e.budget if budget is None else int(budget)
    if budget < 0:
        raise ScenexError(f"budget must be >= 0 measurements, got {budget}")
    spec_W = world_grid_spec(scenario)
    builder = DiagramBuilder()
    station = build_station(scenario, meshcat, arm_command="state_and_acceleration")
    builder.AddSystem(station.diagram)
    vision = add_vision_in_simulator(builder, station, scenario)

    est = builder.AddSystem(GridEstimator(spec_W, scenario.grid.fine_factor, update_period=LOOP_PERIOD,
                                          projection=vision_params(scenario).projection,
                                          p_misplaced=scenario.touch.p_misplaced))
    builder.Connect(vision.projection.GetOutputPort("vision_grid"), est.GetInputPort("vision_grid"))
    builder.Connect(vision.projection.GetOutputPort("view_evidence"), est.GetInputPort("view_evidence"))
    gp = builder.AddSystem(GpPredictor(spec_W.shape, gp_config(scenario), update_period=LOOP_PERIOD))
    builder.Connect(est.GetOutputPort("coarse_grid"), gp.GetInputPort("coarse_grid"))

    # the arm's cell: where the fingertip is at q0
    arm = station.arm_plant
    ik_ctx = arm.CreateDefaultContext()
    arm.SetPositions(ik_ctx, np.asarray(scenario.robot.iiwa_q0, float))
    frame_F = arm.GetFrameByName(M.FINGERTIP_FRAME)
    p_WF0 = frame_F.CalcPoseInWorld(ik_ctx).translation()
    r, c, _ = spec_W.cell_of(p_WF0[None, :2])
    start = (int(r[0]), int(c[0]))
    p_WB = np.asarray(scenario.robot.base_position, float)
    reachable = reachable_cells(spec_W, p_WB[:2], e.reach_radius, e.reach_inner_radius)
    planner = builder.AddSystem(ExplorationPlanner(
        spec_W, make_planner(planner_config(scenario, strategy)), start, reachable,
        fingertip_z=scenario.table.height + e.fingertip_height, budget=budget, period=LOOP_PERIOD, seed=e.seed,
        relook_every=scenario.head.relook_every, relook_after_contact=scenario.head.relook_after_contact,
        relook_z=scenario.table.height + RELOOK_HEIGHT, speed_near_objects=e.speed_near_objects))
    builder.Connect(est.GetOutputPort("coarse_grid"), planner.GetInputPort("coarse_grid"))
    builder.Connect(gp.GetOutputPort("prediction"), planner.GetInputPort("gp_prediction"))
    builder.Connect(planner.GetOutputPort("measurement"), est.GetInputPort("measurement"))
    builder.Connect(planner.GetOutputPort("relook_request"), vision.sequencer.GetInputPort("relook_request"))

    ik = fingertip_ik(arm, scenario, ik_ctx)
    height_grid = None
    if e.link_clearance > 0:
        # the links keep clear of what the head saw; the exploring fingertip may touch
        spheres = link_spheres(station.plant, station.scene_graph.model_inspector(), [station.iiwa, station.hand],
                               exclude=M.SENSING_BODIES)
        fine_T = scenario.grid.fine_spec()
        ik.set_clearance(Clearance(spheres, e.link_clearance, slack=fine_T.resolution / math.sqrt(2.0)))
        height_grid = (fine_T, scenario.X_WT())
    # a reflex stop holds while the pad detector can confirm the contact (its frames in a row,
    # plus one for the sampling) and waits a little longer than that for it before it is "blocked"
    retreat_delay = (t.consecutive_frames + 1) / t.sample_rate
    ctrl = builder.AddSystem(FingertipController(ik, speed_fraction=e.joint_speed_fraction, tip_speed=e.speed,
                                                 block_distance=e.block_distance,
                                                 approach_z=scenario.table.height + e.approach_height,
                                                 retreat_delay=retreat_delay, grace=max(0.05, retreat_delay + 0.02),
                                                 height_grid=height_grid,
                                                 transit_a_max=ik.a_limits if e.transit_timing == "cruise" else None))
    if height_grid is not None:
        builder.Connect(vision.projection.GetOutputPort("object_heights"), ctrl.GetInputPort("object_heights"))
    builder.Connect(planner.GetOutputPort("fingertip_target"), ctrl.GetInputPort("fingertip_target"))
    builder.Connect(station.diagram.GetOutputPort("iiwa_state"), ctrl.GetInputPort("iiwa_state"))
    builder.Connect(ctrl.GetOutputPort("iiwa_state_desired"), station.diagram.GetInputPort("iiwa_state_desired"))
    builder.Connect(ctrl.GetOutputPort("iiwa_acceleration_desired"),
                    station.diagram.GetInputPort("iiwa_acceleration_desired"))
    builder.Connect(ctrl.GetOutputPort("status"), planner.GetInputPort("controller_status"))

    tactile, detector = add_touch(builder, station, t)
    builder.Connect(detector.GetOutputPort("haptic"), planner.GetInputPort("haptic"))
    builder.Connect(detector.GetOutputPort("haptic"), ctrl.GetInputPort("haptic"))
    torque, collision = add_collision_sensing(builder, station, t)
    builder.Connect(collision.GetOutputPort("haptic"), ctrl.GetInputPort("collision"))
    builder.Connect(collision.GetOutputPort("haptic"), planner.GetInputPort("collision"))
    builder.Connect(torque.GetOutputPort("torque_external"), ctrl.GetInputPort("torque_external"))

    overlay = None
    if meshcat is not None:
        from scenex_drake.systems.meshcat_overlay import MeshcatOverlay
        overlay = builder.AddSystem(MeshcatOverlay(meshcat, spec_W, scenario.table.height,
                                                   variance_max=gp_config(scenario).signal_var))
        builder.Connect(est.GetOutputPort("coarse_grid"), overlay.GetInputPort("coarse_grid"))
        builder.Connect(gp.GetOutputPort("prediction"), overlay.GetInputPort("gp_prediction"))
        builder.Connect(planner.GetOutputPort("path"), overlay.GetInputPort("path"))
        builder.Connect(planner.GetOutputPort("measurement"), overlay.GetInputPort("measurement"))

    diagram = builder.Build()
    diagram.set_name("closed_loop")
    spec_T = scenario.grid.coarse_spec()
    truth = _union(object_footprints(scenario, spec_T, station.object_configs), spec_T.shape)
    fine_T = scenario.grid.fine_spec()
    truth_fine = _union(object_footprints(scenario, fine_T, station.object_configs), fine_T.shape)
    cover = object_cover(scenario, spec_T, station.object_configs)
    return ClosedLoop(diagram, station, vision, est, gp, planner, ctrl, tactile, detector, overlay,
                      spec_W, truth, truth_fine, start, cover)


def _union(masks: dict, shape) -> np.ndarray:
    out = np.zeros(shape, dtype=bool)
    for m in masks.values():
        out |= m
    return out

