"""Station cost: wall time per simulated second, holding still and sweeping into a box.

Builds the paper-demo station, then (in this one process, same machine state)
times ``Simulator.AdvanceTo`` for (a) the arm holding its posture and (b) the
exploring finger f3 sweeping at 5 cm/s, 2 cm over the table, 2 cm into the red
box, for each tactile-pad mesh resolution hint given with compliant objects, and
for the first hint with rigid-hydroelastic objects. Prints the median over
``--repeats`` runs, the pad contact faces at the end and the ratio to the first
case. The images are not evaluated (nothing renders), as in a run that samples
them only at fixations.

Example: .venv/bin/python scripts/bench_station.py --hints 0.008 0.006 --repeats 3
"""

import argparse
import statistics
import time

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default=None, help="scenario YAML (default: diagrams/tabletop_paper_demo.yaml)")
    parser.add_argument("--hints", type=float, nargs="+", default=[0.008, 0.006],
                        help="pad mesh resolution hints to compare (m); the first is the reference")
    parser.add_argument("--repeats", type=int, default=3, help="runs per case (median reported)")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    args = parser.parse_args()

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource

    from scenex_drake import DIAGRAMS_DIR
    from scenex_drake.sim import models as M
    from scenex_drake.sim.scenario import load_scenario
    from scenex_drake.sim.station import build_station
    from scenex_drake.sim.touch import sweep_trajectory

    path = args.scenario or DIAGRAMS_DIR / "tabletop_paper_demo.yaml"

    def one_run(hint: float, compliance: str, sweep: bool):
        sc = load_scenario(path)
        sc.contact.pad_resolution_hint = hint
        sc.contact.object_compliance = compliance
        t0 = time.perf_counter()
        st = build_station(sc)
        build_s = time.perf_counter() - t0
        builder = DiagramBuilder()
        station = builder.AddSystem(st.diagram)
        head = builder.AddSystem(ConstantVectorSource(sc.home_pan_tilt()))
        builder.Connect(head.get_output_port(), station.GetInputPort("head_position"))
        if sweep:
            box = next(o for o in st.object_configs if o.shape == "box")
            z = sc.table.height + 0.02
            half = 0.5 * max(box.size[:2])
            p0 = np.array([box.position[0] - half - 0.06, box.position[1], z])
            p1 = np.array([box.position[0] - half + 0.02, box.position[1], z])
            traj, _ = sweep_trajectory(st.arm_plant, sc.robot.iiwa_q0, p0, p1, t_start=0.3, speed=0.05)
            src = builder.AddSystem(TrajectorySource(traj))
        else:
            src = builder.AddSystem(ConstantVectorSource(np.asarray(sc.robot.iiwa_q0)))
        builder.Connect(src.get_output_port(), station.GetInputPort("iiwa_position"))
        diagram = builder.Build()
        sim = Simulator(diagram)
        ctx = station.GetMyContextFromRoot(sim.get_context())
        if sweep:  # start at the sweep's first pose, not at q0
            st.plant.SetPositions(st.plant.GetMyMutableContextFromRoot(sim.get_mutable_context()), st.iiwa,
                                  traj.value(0.0).ravel())
        sim.Initialize()
        t0 = time.perf_counter()
        sim.AdvanceTo(args.duration)
        wall = time.perf_counter() - t0
        cr = station.GetOutputPort("contact_results").Eval(ctx)
        pads = {g for n in M.PAD_BODIES for g in st.plant.GetCollisionGeometriesForBody(st.plant.GetBodyByName(n))}
        faces = 0
        for i in range(cr.num_hydroelastic_contacts()):
            s = cr.hydroelastic_contact_info(i).contact_surface()
            if s.id_M() in pads or s.id_N() in pads:
                faces += s.num_faces()
        return build_s, wall / args.duration, faces

    print(f"[bench_station] {path}, {args.duration} s simulated per run, median of {args.repeats}")
    cases = [(h, "compliant") for h in args.hints] + [(args.hints[0], "rigid")]
    ref = {}
    for sweep in (False, True):
        for hint, compliance in cases:
            runs = [one_run(hint, compliance, sweep) for _ in range(args.repeats)]
            med = statistics.median(r[1] for r in runs)
            build = statistics.median(r[0] for r in runs)
            ref.setdefault(sweep, med)
            case = "sweep into box" if sweep else "hold still    "
            print(f"  {case} pad hint {hint:.3f} m, {compliance:9s} objects: {med:6.2f} s wall per s "
                  f"simulated (x{med / ref[sweep]:.2f} vs the first case), pad contact faces at end "
                  f"{runs[-1][2]}, build {build:.2f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
