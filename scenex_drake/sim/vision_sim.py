"""The vision phase inside the Simulator: a FixationSequencer drives the head, the chain follows.

:func:`add_vision_in_simulator` wires, around a station whose ``head_position``
input it takes over:

* ``fixation_sequencer`` -> station ``head_position`` (the plant's joint PD
  follows the ramped command) and, once settled, a capture request;
* ``stereo_depth`` samples on the request, ``segmentation`` segments the new
  sample, ``grid_projection`` projects it (each on its own tick of the same
  period, in that order), and its ``vision_grid`` is ready once the
  sequencer's ``vision_done`` is 1, so touch starts after vision (Algorithm 1).

With ``head.fixations`` the sequencer visits them; without, it first takes the
wide look, and attention plans the fixations from that view.
:func:`simulate_vision` runs just that phase and returns a VisionRun.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus

from scenex_drake.core.grid import TwoLevelGrid
from scenex_drake.sim.params import camera_intrinsics, vision_params
from scenex_drake.sim.vision import (
    VisionRun,
    VisionSystems,
    attention_region,
    connect_vision_chain,
    fixed_looks,
    looks_from_candidates,
    wide_look,
)
from scenex_drake.systems.cloud_aggregator import CloudAggregator
from scenex_drake.systems.fixation_sequencer import FixationSequencer
from scenex_drake.systems.grid_projection import GridProjection
from scenex_drake.systems.segmentation import Segmentation
from scenex_drake.systems.stereo_depth import StereoDepth
from scenex_drake.vision.attention import AttentionParams, find_candidates
from scenex_drake.vision.pipeline import LabelledCloud
from scenex_drake.vision.sequencing import SequencerParams

#: tick of the sequencer and the triggered vision systems (s)
VISION_PERIOD = 0.01


def add_vision_in_simulator(builder: DiagramBuilder, station, scenario, params=None,
                            sequencer_params: SequencerParams = SequencerParams(),
                            attention: AttentionParams = AttentionParams(), period: float = VISION_PERIOD,
                            self_filter: bool = True):
    """Adds the sequencer and the triggered vision chain; connects the station's head.

    Args:
        builder: holds ``station.diagram``.
        station: the :class:`~scenex_drake.sim.station.Station`.
        scenario: its Scenario.
        params: VisionParams (default: from the scenario).
        sequencer_params: head speed and settling.
        attention: candidate search settings (attention mode only).
        period: tick of the sequencer and the vision systems (s).
        self_filter: mask the robot's own pixels (see below).

    Returns:
        VisionSystems with ``sequencer`` set (the aggregator is not updated
        in this mode; the grid comes from ``projection``).
    """
    params = params or vision_params(scenario)
    intr, B = camera_intrinsics(scenario), scenario.stereo.baseline
    sd = station.diagram
    # model-based self-filtering: the arm is in view during touch (and the re-looks look
    # where it is); its pixels are masked like a hidden object's, so the finger is never
    # segmented as an object and its shadow gives no evidence. Real robots do this from
    # their kinematic model; here the renderer's labels of the robot's bodies stand in for it.
    hidden = station.hidden_labels() + (station.robot_labels() if self_filter else [])
    stereo = builder.AddSystem(StereoDepth(intr, B, params.sgbm, max_depth=params.max_depth, excluded_labels=hidden,
                                           triggered=(period, 0.25 * period), occluding_labels=station.hidden_labels()))
    segm = builder.AddSystem(Segmentation(intr, B, params.segmentation, triggered=(period, 0.5 * period),
                                          support_z=scenario.table.height))
    agg = builder.AddSystem(CloudAggregator(outlier_k=params.outlier_k, outlier_std_ratio=params.outlier_std_ratio))
    g = scenario.grid
    proj = builder.AddSystem(GridProjection(g.coarse_spec(), g.fine_factor, scenario.X_WT(), intr, params.projection,
                                            triggered=(period, 0.75 * period)))
    if scenario.head.fixations:
        looks, plan = fixed_looks(scenario), None
    else:
        region, X_WT = attention_region(scenario), scenario.X_WT()

        def plan(view):
            return looks_from_candidates(scenario, find_candidates(view.p_W[view.valid], X_WT, region, attention),
                                         params)
        looks = [wide_look(scenario)]
    seq = builder.AddSystem(FixationSequencer(looks, scenario.home_pan_tilt(), plan, sequencer_params, period,
                                              aim=scenario.head.aim))
    systems = VisionSystems(stereo, segm, agg, proj)
    connect_vision_chain(builder, sd, systems, bool(hidden))
    builder.Connect(seq.GetOutputPort("capture_request"), stereo.GetInputPort("capture_request"))
    builder.Connect(stereo.GetOutputPort("sample_count"), segm.GetInputPort("stereo_count"))
    builder.Connect(seq.GetOutputPort("fixation"), segm.GetInputPort("fixation"))
    builder.Connect(segm.GetOutputPort("segment_count"), proj.GetInputPort("segment_count"))
    builder.Connect(seq.GetOutputPort("vision_done"), proj.GetInputPort("vision_done"))
    builder.Connect(sd.GetOutputPort("head_state"), seq.GetInputPort("head_state"))
    builder.Connect(proj.GetOutputPort("view_count"), seq.GetInputPort("view_count"))
    builder.Connect(stereo.GetOutputPort("stereo_view"), seq.GetInputPort("stereo_view"))
    builder.Connect(seq.GetOutputPort("head_position"), sd.GetInputPort("head_position"))
    systems.sequencer = seq
    return systems


def vision_run_from_context(systems: VisionSystems, scenario, context, diagram=None, station=None) -> VisionRun:
    """The grids, fixations and objects found held in ``context`` (the root context) as a VisionRun."""
    seq = systems.sequencer.state_of(systems.sequencer.GetMyContextFromRoot(context))
    fine = systems.projection.fine_grid_from_context(systems.projection.GetMyContextFromRoot(context))
    two = TwoLevelGrid(systems.projection.coarse_spec, scenario.grid.fine_factor)
    two.fine = fine
    two.coarse_from_fine(systems.projection.rule)
    fixations = [list(lk.p_WFix) for lk in seq.looks if lk.index >= 0]
    empty = LabelledCloud.from_array(np.zeros((0, 8)))
    found = int(systems.segmentation.GetOutputPort("objects_found").Eval(
        systems.segmentation.GetMyContextFromRoot(context))[0])
    run = VisionRun([], empty, fine, two.coarse, {}, diagram, context, station, systems, fixations=fixations,
                    objects_found=found, sequence=seq, sim_time=context.get_time())
    return run


def simulate_vision(scenario, params=None, max_time: float = 30.0, progress: bool = True, log_head: bool = False):
    """Builds the station and the in-simulator vision chain, simulates until vision is done.

    Args:
        scenario: a validated Scenario.
        params: VisionParams (default: from the scenario).
        max_time: simulated seconds allowed (s).
        log_head: record the head state at every plant step (``run.head_log``:
            times (N,), states (4, N)).

    Returns:
        a VisionRun (``sequence`` = the SequencerState, ``sim_time`` in s).
    """
    from pydrake.systems.primitives import LogVectorOutput

    from scenex_drake.sim.station import build_station

    t0 = time.perf_counter()
    station = build_station(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    systems = add_vision_in_simulator(builder, station, scenario, params)
    logger = LogVectorOutput(station.diagram.GetOutputPort("head_state"), builder) if log_head else None
    diagram = builder.Build()
    diagram.set_name("vision_station")
    context = diagram.CreateDefaultContext()
    station.diagram.GetInputPort("iiwa_position").FixValue(
        station.diagram.GetMyMutableContextFromRoot(context), np.asarray(scenario.robot.iiwa_q0, float))
    run = run_vision_phase(diagram, context, station, systems, scenario, progress=False, max_time=max_time)
    run.seconds["wall"] = [time.perf_counter() - t0]
    if logger is not None:
        log = logger.FindLog(context)
        run.head_log = (log.sample_times().copy(), log.data().copy())
    if progress:
        print(f"[vision] {len(run.fixations)} fixations in {run.sim_time:.2f} s simulated, "
              f"{run.seconds['wall'][0]:.1f} s wall")
    return run


def run_vision_phase(diagram, context, station, systems: VisionSystems, scenario, progress: bool = True,
                     max_time: float = 30.0) -> VisionRun:
    """Simulates ``diagram`` from ``context`` until its sequencer says vision is done.

    For a diagram built with :func:`add_vision_in_simulator` (e.g. the closed
    loop): touch waits for the grid, so it has not begun when this returns;
    continue simulating the same ``context`` for it.

    Raises:
        ScenexError: when vision is not done within ``max_time`` simulated s.
    """
    from scenex_drake.errors import ScenexError

    seq_ctx = systems.sequencer.GetMyContextFromRoot(context)
    done_port = systems.sequencer.GetOutputPort("vision_done")
    simulator = Simulator(diagram, context)

    def monitor(root):
        if done_port.Eval(seq_ctx)[0] > 0.5:
            return EventStatus.ReachedTermination(systems.sequencer, "vision done")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    t0 = time.perf_counter()
    try:
        simulator.AdvanceTo(context.get_time() + max_time)
    except RuntimeError as exc:
        raise ScenexError(f"the vision phase failed at t = {context.get_time():.3f} s: {exc}") from None
    if done_port.Eval(seq_ctx)[0] < 0.5:
        raise ScenexError(f"vision was not done after {max_time:.0f} s simulated")
    run = vision_run_from_context(systems, scenario, context, diagram, station)
    run.seconds["wall"] = [time.perf_counter() - t0]
    if progress:
        print(f"[vision] {len(run.fixations)} fixations, {run.objects_found} objects found, "
              f"{run.sim_time:.2f} s simulated in {run.seconds['wall'][0]:.1f} s wall", flush=True)
    return run
