#!/usr/bin/env python
"""Simulation cost of the tactile pads: station with vs without the touch systems.

The station of the default scenario (``scenex_drake.sim.station``) with the
exploring finger (f3) held 2 cm over the table, swept +x at ``--speed`` from
x = 0.47 m towards x = 0.51 m (y = 0.25 m, inside the sweepable band). Two cases:

* ``free``: no object, the pads never touch anything.
* ``contact``: a 6 x 8 x 10 cm block whose near face is at x = 0.51 m; the
  distal pad touches it at about x = 0.496 m (after ~0.62 s) and pushes it for
  the rest of the run.

Each case runs with and without TactileArray + ContactDetector
(``scenex_drake.sim.touch.add_touch``, TouchConfig defaults unless set; the
detector's ``contact`` and ``likelihoods`` logged every frame) in the same
process; only ``Simulator.AdvanceTo`` is timed (station build excluded).
Printed: median wall time per simulated second over ``--repeats`` runs, the
ratio with/without, the extra wall time per tactile frame, and the median
process CPU time per simulated second (steadier than wall time when other
jobs share the machine). With
``--json`` one JSON object per case per line. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np


def _run(with_touch: bool, with_block: bool, args) -> tuple[float, float, int]:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, TrajectorySource

    from scenex_drake.sim.scenario import ObjectConfig, Scenario, TouchConfig
    from scenex_drake.sim.station import build_station
    from scenex_drake.sim.touch import add_touch, sweep_trajectory

    sc = Scenario()
    if with_block:
        sc.objects = [ObjectConfig(name="block", shape="box", size=[0.06, 0.08, 0.10], position=[0.54, 0.25],
                                   mass=0.5)]
    station = build_station(sc)
    z = sc.table.height + 0.02
    traj, q_start = sweep_trajectory(station.arm_plant, sc.robot.iiwa_q0, [0.47, 0.25, z], [0.51, 0.25, z],
                                     0.1, args.speed)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    if with_touch:
        _, det = add_touch(builder, station, TouchConfig(sample_rate=args.rate, noise_std=args.noise, seed=args.seed))
        # a consumer pulls z_t and the likelihoods every frame, as the exploration loop does
        LogVectorOutput(det.GetOutputPort("contact"), builder, publish_period=1.0 / args.rate)
        LogVectorOutput(det.GetOutputPort("likelihoods"), builder, publish_period=1.0 / args.rate)
    src = builder.AddSystem(TrajectorySource(traj))
    builder.Connect(src.get_output_port(), station.diagram.GetInputPort("iiwa_position"))
    sim = Simulator(builder.Build())
    ctx = sim.get_mutable_context()
    sctx = station.diagram.GetMyMutableContextFromRoot(ctx)
    station.diagram.GetInputPort("head_position").FixValue(sctx, sc.home_pan_tilt())
    station.plant.SetPositions(station.plant.GetMyMutableContextFromRoot(ctx), station.iiwa, q_start)
    desired = station.diagram.GetSubsystemByName("iiwa_desired_state")
    desired.set_initial_position(desired.GetMyMutableContextFromRoot(ctx), q_start)
    sim.Initialize()
    t0, c0 = time.perf_counter(), time.process_time()
    sim.AdvanceTo(args.duration)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall, cpu, int(np.floor(args.duration * args.rate)) + 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="runs per case and variant; the median is printed (3)")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per run (1.0)")
    ap.add_argument("--speed", type=float, default=0.05, help="fingertip sweep speed, m/s (0.05)")
    ap.add_argument("--rate", type=float, default=100.0, help="tactile sample rate, Hz (100)")
    ap.add_argument("--noise", type=float, default=200.0, help="taxel noise std, Pa (200)")
    ap.add_argument("--seed", type=int, default=0, help="taxel noise seed (0)")
    ap.add_argument("--cases", default="free,contact", help="comma-separated subset of free,contact")
    ap.add_argument("--json", action="store_true", help="one JSON object per case per line on stdout")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.duration <= 0 or args.speed <= 0 or args.rate <= 0:
        ap.error("--repeats, --duration, --speed and --rate must be positive")
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in ("free", "contact")]
    if bad:
        ap.error(f"unknown case(s) {bad}; expected free and/or contact")

    for case in cases:
        walls = {False: [], True: []}
        cpus = {False: [], True: []}
        frames = 0
        for rep in range(args.repeats):
            for with_touch in (False, True):
                print(f"[{case}] run {rep + 1}/{args.repeats} {'with' if with_touch else 'without'} touch",
                      file=sys.stderr, flush=True)
                wall, cpu, frames = _run(with_touch, case == "contact", args)
                walls[with_touch].append(wall)
                cpus[with_touch].append(cpu)
        base = statistics.median(walls[False])
        touch = statistics.median(walls[True])
        row = {
            "case": case,
            "sim_s": args.duration,
            "without_touch_wall_per_sim_s": base / args.duration,
            "with_touch_wall_per_sim_s": touch / args.duration,
            "ratio": touch / base,
            "extra_ms_per_frame": 1e3 * (touch - base) / frames,
            "without_touch_cpu_per_sim_s": statistics.median(cpus[False]) / args.duration,
            "with_touch_cpu_per_sim_s": statistics.median(cpus[True]) / args.duration,
            "frames": frames,
            "repeats": args.repeats,
        }
        if args.json:
            print(json.dumps(row))
        else:
            print(f"{case:8s} without touch {row['without_touch_wall_per_sim_s']:.3f} s/sim-s   "
                  f"with touch {row['with_touch_wall_per_sim_s']:.3f} s/sim-s   ratio {row['ratio']:.2f}   "
                  f"extra {row['extra_ms_per_frame']:.2f} ms/frame ({frames} frames, median of {args.repeats}); "
                  f"CPU {row['without_touch_cpu_per_sim_s']:.3f} vs {row['with_touch_cpu_per_sim_s']:.3f} s/sim-s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
