#!/usr/bin/env python
"""Benchmark of the fingertip IK controller and the Meshcat overlay.

Prints medians and ratios, all measured in this process:

* IK: a straight-line cell move (``FingertipIk.plan_move``: Cartesian
  waypoint chains) against a single global IK solve to the same target (the
  named alternative: a joint-space move whose tip leaves the line);
* simulation: the station driven by the FingertipIkController through a
  sequence of cell moves, against the same station holding a constant
  command (the controller's share of the wall time);
* overlay: StaticHtml size and publish time of a recording with the overlay
  (all layers, the demo grid) against the same recording without it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
from tqdm import tqdm


def _ik_bench(n_moves: int, seed: int):
    from scenex_drake.sim.params import fingertip_ik
    from scenex_drake.sim.scenario import Scenario
    from scenex_drake.sim.station import make_arm_plant

    sc = Scenario()
    ik = fingertip_ik(make_arm_plant(sc), sc)
    rng = np.random.default_rng(seed)
    z = sc.table.height + sc.exploration.fingertip_height
    q = ik.solve([0.55, 0.0, z], 0.0, ik.q_nominal).q
    p = np.array([0.55, 0.0, z])
    t_plan, t_global, n_phases = [], [], []
    steps = [(0.03, 0.0, 0.0), (-0.03, 0.0, math.pi), (0.0, 0.03, math.pi / 2), (0.0, -0.03, -math.pi / 2)]
    for _ in tqdm(range(n_moves), desc="ik moves"):
        dx, dy, new_yaw = steps[rng.integers(len(steps))]
        target = p + [dx, dy, 0.0]
        if not (0.45 < np.hypot(*target[:2]) < 0.75 and abs(target[1]) < 0.3):
            dx, dy, new_yaw = -dx, -dy, wrap(new_yaw + math.pi)
            target = p + [dx, dy, 0.0]
        t0 = time.perf_counter()
        ok, phases, _ = ik.plan_move(q, target, new_yaw)
        t_plan.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ik.solve(target, new_yaw, q)
        t_global.append(time.perf_counter() - t0)
        if ok:
            q, p = phases[-1][0][-1], target
            n_phases.append(len(phases))
    mp, mg = np.median(t_plan), np.median(t_global)
    print(f"IK: {n_moves} cell moves (3 cm, yaw following the move); "
          f"plan_move (waypoint chains) median {mp * 1e3:.1f} ms, max {np.max(t_plan) * 1e3:.1f} ms; "
          f"single global IK median {mg * 1e3:.1f} ms; ratio {mp / mg:.1f}x; "
          f"phases per move: {np.bincount(n_phases).tolist()} (index = phases)")


def wrap(a):
    return math.pi - ((math.pi - a) % (2 * math.pi))


def _sim_bench(n_moves: int):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from scenex_drake.sim.params import fingertip_ik
    from scenex_drake.sim.scenario import Scenario
    from scenex_drake.sim.station import build_station, make_arm_plant
    from scenex_drake.systems.fingertip_controller import FingertipController
    from scenex_drake.systems.messages import FingertipTarget, MotionStatus

    sc = Scenario()
    z = sc.table.height + sc.exploration.fingertip_height
    cells = [np.array([0.55 + 0.03 * k, 0.0, z]) for k in range(n_moves)]

    def build(with_ik: bool):
        builder = DiagramBuilder()
        station = build_station(sc, arm_command="state_and_acceleration" if with_ik else "position")
        builder.AddSystem(station.diagram)
        head = builder.AddSystem(ConstantVectorSource(sc.home_pan_tilt()))
        builder.Connect(head.get_output_port(), station.diagram.GetInputPort("head_position"))
        ctrl = None
        if with_ik:
            ik = fingertip_ik(station.arm_plant, sc)
            cruise = sc.exploration.transit_timing == "cruise"  # the scenario's timing, as in the closed loop
            ctrl = builder.AddSystem(FingertipController(ik, tip_speed=sc.exploration.speed,
                                                         transit_a_max=ik.a_limits if cruise else None))
            for name in ("iiwa_state_desired", "iiwa_acceleration_desired"):
                builder.Connect(ctrl.GetOutputPort(name), station.diagram.GetInputPort(name))
            builder.Connect(station.diagram.GetOutputPort("iiwa_state"), ctrl.GetInputPort("iiwa_state"))
            builder.ExportInput(ctrl.GetInputPort("fingertip_target"), "fingertip_target")
        else:  # hold the arm where the sweep starts: the same contact queries near the table
            ik = fingertip_ik(station.arm_plant, sc)
            q_start = ik.solve(cells[0], 0.0, ik.q_nominal).q
            q0 = builder.AddSystem(ConstantVectorSource(q_start))
            builder.Connect(q0.get_output_port(), station.diagram.GetInputPort("iiwa_position"))
        return builder.Build(), ctrl

    diagram, ctrl = build(True)
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    ctx = ctrl.GetMyContextFromRoot(root)
    diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget(tuple(cells[0]), 0.0))
    t0 = time.perf_counter()
    sim.AdvanceTo(0.02)
    sim.AdvanceTo(ctrl.reference(ctx).end_time + 0.1)
    for p in tqdm(cells[1:], desc="sim moves"):
        diagram.GetInputPort("fingertip_target").FixValue(root, FingertipTarget(tuple(p), 0.0))
        sim.AdvanceTo(root.get_time() + 0.02)
        t_give_up = ctrl.reference(ctx).end_time + 2.0
        while ctrl.GetOutputPort("status").Eval(ctx).status != MotionStatus.AT_TARGET and root.get_time() < t_give_up:
            report = ctrl.GetOutputPort("status").Eval(ctx)
            if report.status in (MotionStatus.IK_FAILED, MotionStatus.BLOCKED):
                print(f"bench_ik_overlay: move to {np.round(p, 3).tolist()} not made: {report.reason}", file=sys.stderr)
                break
            sim.AdvanceTo(root.get_time() + 0.05)
    wall_ik, sim_t = time.perf_counter() - t0, root.get_time()

    diagram2, _ = build(False)
    sim2 = Simulator(diagram2)
    station2 = diagram2.GetSubsystemByName("station")
    plant2 = station2.GetSubsystemByName("plant")
    ik2 = fingertip_ik(make_arm_plant(sc), sc)
    plant2.SetPositions(plant2.GetMyMutableContextFromRoot(sim2.get_mutable_context()),
                        plant2.GetModelInstanceByName("iiwa14"), ik2.solve(cells[0], 0.0, ik2.q_nominal).q)
    t0 = time.perf_counter()
    sim2.AdvanceTo(sim_t)
    wall_hold = time.perf_counter() - t0
    print(f"simulation: {n_moves} cell moves at {sc.exploration.speed} m/s peak, {sim_t:.2f} s simulated; "
          f"with FingertipController {wall_ik:.2f} s wall (real-time factor {sim_t / wall_ik:.2f}); "
          f"holding the first cell's pose (constant command) {wall_hold:.2f} s "
          f"(real-time factor {sim_t / wall_hold:.2f}); "
          f"ratio {wall_ik / wall_hold:.2f}x")


def _overlay_bench(n_publishes: int, seed: int):
    from pydrake.geometry import Meshcat, MeshcatParams
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from scenex_drake.core.grid import GridSpec
    from scenex_drake.sim.scenario import Scenario
    from scenex_drake.systems.meshcat_overlay import MeshcatOverlay
    from scenex_drake.systems.messages import GpPrediction, GridBelief, HapticMeasurement, PlannedPath

    sc = Scenario()
    s = sc.grid.coarse_spec()
    spec = GridSpec(s.shape, s.resolution, (s.origin[0] + sc.table.center[0], s.origin[1] + sc.table.center[1]))
    n = spec.size
    rng = np.random.default_rng(seed)
    sizes, times = {}, []
    for with_overlay in (False, True):
        meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
        base = len(meshcat.StaticHtml())
        if not with_overlay:
            sizes["none"] = base
            continue
        t0 = time.perf_counter()
        overlay = MeshcatOverlay(meshcat, spec, sc.table.height)
        t_create = time.perf_counter() - t0
        builder = DiagramBuilder()
        builder.AddSystem(overlay)
        sim = Simulator(builder.Build())
        ctx = overlay.GetMyContextFromRoot(sim.get_mutable_context())
        p, known = np.full(n, 0.5), np.zeros(n)
        meshcat.StartRecording(set_visualizations_while_recording=False)
        for k in tqdm(range(n_publishes), desc="overlay publishes"):
            cell = rng.integers(n)  # one measurement per publish, as in the closed loop
            known[cell], p[cell] = 1.0, rng.choice([0.05, 0.95])
            overlay.GetInputPort("coarse_grid").FixValue(
                ctx, GridBelief(p.reshape(spec.shape), known.reshape(spec.shape) > 0.5, k))
            overlay.GetInputPort("gp_prediction").FixValue(ctx, GpPrediction(
                rng.random(spec.shape), rng.random(spec.shape), rng.random(spec.shape), k))
            rc = np.column_stack([rng.integers(spec.rows, size=40), rng.integers(spec.cols, size=40)])
            overlay.GetInputPort("path").FixValue(ctx, PlannedPath(rc))
            overlay.GetInputPort("measurement").FixValue(
                ctx, HapticMeasurement(k + 1, tuple(rc[0]), k % 5 == 0, math.log(0.9), math.log(0.1)))
            sim.get_mutable_context().SetTime(0.25 * k)
            t0 = time.perf_counter()
            overlay.ForcedPublish(ctx)
            times.append(time.perf_counter() - t0)
        meshcat.StopRecording()
        meshcat.PublishRecording()
        sizes["overlay"] = len(meshcat.StaticHtml())
    print(f"overlay: grid {spec.rows}x{spec.cols}, all layers: created in {t_create:.2f} s; "
          f"publish median {np.median(times) * 1e3:.1f} ms ({n_publishes} publishes, every input changing); "
          f"StaticHtml {sizes['overlay'] / 1e6:.1f} MB vs {sizes['none'] / 1e6:.1f} MB for an empty scene "
          f"(ratio {sizes['overlay'] / sizes['none']:.1f}x)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ik-moves", type=int, default=60, help="cell moves timed for the IK comparison")
    parser.add_argument("--sim-moves", type=int, default=6, help="cell moves simulated on the station")
    parser.add_argument("--publishes", type=int, default=100, help="overlay publishes timed")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random moves and grid changes")
    parser.add_argument("--only", choices=("ik", "sim", "overlay"), help="run one part only")
    args = parser.parse_args(argv)
    if args.only in (None, "ik"):
        _ik_bench(args.ik_moves, args.seed)
    if args.only in (None, "sim"):
        _sim_bench(args.sim_moves)
    if args.only in (None, "overlay"):
        _overlay_bench(args.publishes, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
