#!/usr/bin/env python
"""Run the visual observation (Sec. III, Fig. 2) on a scenario and write its results.

The head visits each fixation of the scenario; each view is stereo-matched
(SGBM on the colour images), segmented (figure / background / table), the
labelled clouds are merged in the world frame and cleaned, and the object
voxels and the seen table are projected onto the fine grid (grey = occupancy,
blue = unknown) and the coarse planning grid.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from scenex_drake.errors import ScenexError


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", help="scenario YAML file (e.g. diagrams/tabletop_paper_demo.yaml)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default: out/vision/<scenario name>)")
    parser.add_argument("--fovea-radius", type=float, default=None,
                        help="override vision.fovea_radius (m): only points this close to a fixation are used")
    parser.add_argument("--fixate-objects", action="store_true",
                        help="replace head.fixations by one fixation at the centre of each visible object")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        from scenex_drake.sim.scenario import load_scenario
        from scenex_drake.sim.vision import fixations_on_objects, run_vision, save_run, summarize

        scenario = load_scenario(Path(args.scenario))
        if args.fovea_radius is not None:
            if not args.fovea_radius > 0:
                raise ScenexError(f"--fovea-radius must be > 0 m, got {args.fovea_radius}")
            scenario.vision = dataclasses.replace(scenario.vision, fovea_radius=args.fovea_radius)
        if args.fixate_objects:
            scenario.head.fixations = fixations_on_objects(scenario)
            if not scenario.head.fixations:
                raise ScenexError("--fixate-objects: the scenario has no visible object to fixate")
        out = args.out or Path("out") / "vision" / scenario.name
        run = run_vision(scenario, progress=not args.no_progress)
        files = save_run(run, out)
        s = summarize(run, scenario)
    except ScenexError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for k, v in enumerate(run.views):
        print(f"view {k}: pan/tilt {v.pan_tilt.round(3).tolist()} rad, {v.n_points} labelled points, "
              f"depth median error {1000 * s['depth_median_error'][k]:.2f} mm, figure IoU {s['iou'][k]:.3f}")
    print(f"merged cloud: {len(run.cloud)} points after cleaning")
    for name, o in s["objects"].items():
        print(f"  {name}: {o['cells']} footprint cells, {o['known_cells']} known, {o['occupied_cells']} occupied")
    print(f"fine grid {run.fine.spec.shape}: known {s['known_fraction']:.3f}, AUC vs true footprints {s['auc']:.3f}")
    print("seconds per stage (per view): " + ", ".join(f"{k} {sum(v) / len(v):.2f}" for k, v in run.seconds.items()))
    (Path(out) / "summary.json").write_text(json.dumps(s, indent=2))
    print(f"wrote {len(files) + 1} files to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
