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
    from scenex_drake.sim.scenario import Scenario
    from scenex_drake.sim.station import make_arm_plant
    from scenex_drake.systems.ik_controller import FingertipIk

    sc = Scenario()
    ik = FingertipIk.for_arm_plant(make_arm_plant(sc), q_nominal=sc.robot.iiwa_q0)
    rng = np.random.default_rng(seed)
    z = sc.table.height + sc.exploration.fingertip_height
    q = ik.solve([0.55, 0.0, z], 0.0, ik.q_nominal).q
    p, yaw = np.array([0.55, 0.0, z]), 0.0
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
            q, p, yaw = phases[-1][0][-1], target, new_yaw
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

    from scenex_drake.sim.scenario import Scenario
    from scenex_drake.sim.station import build_station, make_arm_plant
    from scenex_drake.systems.ik_controller import FingertipIk, FingertipIkController

    sc = Scenario()
    z = sc.table.height + sc.exploration.fingertip_height
    cells = [np.array([0.55 + 0.03 * k, 0.0, z]) for k in range(n_moves)]

    def build(with_ik: bool):
        builder = DiagramBuilder()
        station = build_station(sc)
        builder.AddSystem(station.diagram)
        head = builder.AddSystem(ConstantVectorSource(sc.home_pan_tilt()))
        builder.Connect(head.get_output_port(), station.diagram.GetInputPort("head_position"))
        ctrl = None
        if with_ik:
            ik = FingertipIk.for_arm_plant(station.arm_plant, q_nominal=sc.robot.iiwa_q0)
            ctrl = builder.AddSystem(FingertipIkController(ik, tip_speed=sc.exploration.speed))
            builder.Connect(ctrl.GetOutputPort("iiwa_position"), station.diagram.GetInputPort("iiwa_position"))
            builder.Connect(station.diagram.GetOutputPort("iiwa_state"), ctrl.GetInputPort("iiwa_state"))
            builder.ExportInput(ctrl.GetInputPort("p_WF_desired"), "p_WF_desired")
            builder.ExportInput(ctrl.GetInputPort("motion_yaw"), "motion_yaw")
        else:  # hold the arm where the sweep starts: the same contact queries near the table
            ik = FingertipIk.for_arm_plant(station.arm_plant, q_nominal=sc.robot.iiwa_q0)
            q_start = ik.solve(cells[0], 0.0, ik.q_nominal).q
            q0 = builder.AddSystem(ConstantVectorSource(q_start))
            builder.Connect(q0.get_output_port(), station.diagram.GetInputPort("iiwa_position"))
        return builder.Build(), ctrl

    diagram, ctrl = build(True)
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    ctx = ctrl.GetMyContextFromRoot(root)
    diagram.GetInputPort("motion_yaw").FixValue(root, [0.0])
    diagram.GetInputPort("p_WF_desired").FixValue(root, cells[0])
    t0 = time.perf_counter()
    sim.AdvanceTo(0.02)
    sim.AdvanceTo(ctrl.trajectory(ctx).end_time + 0.1)
    for p in tqdm(cells[1:], desc="sim moves"):
        diagram.GetInputPort("p_WF_desired").FixValue(root, p)
        sim.AdvanceTo(root.get_time() + 0.02)
        t_give_up = ctrl.trajectory(ctx).end_time + 2.0
        while ctrl.GetOutputPort("at_target").Eval(ctx)[0] < 0.5 and root.get_time() < t_give_up:
            if ctrl.GetOutputPort("ik_failed").Eval(ctx)[0] > 0.5 or ctrl.GetOutputPort("blocked").Eval(ctx)[0] > 0.5:
                print(f"bench_ik_overlay: move to {np.round(p, 3).tolist()} not made: {ctrl.last_reason}", file=sys.stderr)
                break
            sim.AdvanceTo(root.get_time() + 0.05)
    wall_ik, sim_t = time.perf_counter() - t0, root.get_time()

    diagram2, _ = build(False)
    sim2 = Simulator(diagram2)
    station2 = diagram2.GetSubsystemByName("station")
    plant2 = station2.GetSubsystemByName("plant")
    ik2 = FingertipIk.for_arm_plant(make_arm_plant(sc), q_nominal=sc.robot.iiwa_q0)
    plant2.SetPositions(plant2.GetMyMutableContextFromRoot(sim2.get_mutable_context()),
                        plant2.GetModelInstanceByName("iiwa14"), ik2.solve(cells[0], 0.0, ik2.q_nominal).q)
    t0 = time.perf_counter()
    sim2.AdvanceTo(sim_t)
    wall_hold = time.perf_counter() - t0
    print(f"simulation: {n_moves} cell moves at {sc.exploration.speed} m/s peak, {sim_t:.2f} s simulated; "
          f"with FingertipIkController {wall_ik:.2f} s wall (real-time factor {sim_t / wall_ik:.2f}); "
          f"holding the first cell's pose (constant command) {wall_hold:.2f} s (real-time factor {sim_t / wall_hold:.2f}); "
          f"ratio {wall_ik / wall_hold:.2f}x")


def _overlay_bench(n_publishes: int, seed: int):
    from pydrake.geometry import Meshcat, MeshcatParams
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from scenex_drake.core.grid import GridSpec
    from scenex_drake.sim.scenario import Scenario
    from scenex_drake.systems.meshcat_overlay import MeshcatOverlay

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
        overlay = MeshcatOverlay(meshcat, spec, sc.table.height, max_path_output=64)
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
            overlay.GetInputPort("coarse_grid").FixValue(ctx, np.concatenate([p, known]))
            overlay.GetInputPort("gp_probability").FixValue(ctx, rng.random(n))
            overlay.GetInputPort("gp_variance").FixValue(ctx, rng.random(n))
            rc = np.column_stack([rng.integers(spec.rows, size=40), rng.integers(spec.cols, size=40)])
            overlay.GetInputPort("path").FixValue(ctx, np.concatenate([[40], rc.ravel(), -np.ones(48)]))
            overlay.GetInputPort("measurement").FixValue(ctx, [k + 1, *rc[0], k % 5 == 0, 0.9, 0.1])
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
