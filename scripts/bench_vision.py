#!/usr/bin/env python
"""Time per view of each vision stage (median over repeats) on a scenario.

Stages: render (both colour images), SGBM disparity, reprojection to world,
segmentation (RANSAC + EM with loopy BP), and once per scene: merge + outlier
removal, projection onto the fine grid. Alternatives timed in the same
process and reported as ratios against the default:
SGBM modes ("3way", "hh" vs the default "sgbm", with their depth errors) and
segmentation at full resolution (downsample 1 vs the default 2, with IoU).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np


def _median_time(fn, repeats):
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", nargs="?", default="diagrams/tabletop_paper_demo.yaml",
                        help="scenario YAML (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=3, help="repetitions per stage (default: %(default)s)")
    parser.add_argument("--no-alternatives", action="store_true", help="skip the alternative settings")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        print("error: --repeats must be >= 1", file=sys.stderr)
        return 2

    from scenex_drake.errors import ScenexError
    from scenex_drake.sim.params import camera_intrinsics, vision_params
    from scenex_drake.sim.scenario import load_scenario
    from scenex_drake.sim.vision import fixated_objects, run_vision
    from scenex_drake.vision import segmentation as seg
    from scenex_drake.vision.pipeline import labelled_cloud, merge_views, vision_grid
    from scenex_drake.vision.stereo import (
        StereoView,
        compute_disparity,
        depth_of_disparity,
        disparity_to_camera_points,
        transform_points,
    )

    try:
        scenario = load_scenario(Path(args.scenario))
    except ScenexError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"[bench] scenario {scenario.name}: {len(scenario.head.fixations)} views, "
          f"{scenario.stereo.width}x{scenario.stereo.height} px, repeats {args.repeats}")
    run = run_vision(scenario, progress=False)
    params = vision_params(scenario)
    intr, B = camera_intrinsics(scenario), scenario.stereo.baseline
    station, ctx = run.station, run.context
    plant_ctx = station.plant.GetMyMutableContextFromRoot(ctx)
    st_ctx = station.diagram.GetMyMutableContextFromRoot(ctx)
    targets = fixated_objects(run, scenario)

    stages = {k: [] for k in ("render", "sgbm", "reproject", "segmentation")}
    alt = {"sgbm mode 3way": [], "sgbm mode hh": [], "segmentation downsample 1": []}
    quality = {"sgbm": [], "sgbm mode 3way": [], "sgbm mode hh": [], "segmentation": [],
               "segmentation downsample 1": []}
    clouds = []

    def depth_err(disp, v):
        z = depth_of_disparity(disp, intr, B)
        m = np.isfinite(z) & np.isfinite(v.depth)
        return float(np.median(np.abs(z[m] - v.depth[m])))

    def iou(labels, v, obj):
        if obj is None:
            return float("nan")
        gt = v.label == int(station.object_body(obj.name).index())
        pr = labels == seg.FIGURE
        return float((gt & pr).sum() / max((gt | pr).sum(), 1))

    for k, v in enumerate(run.views):
        def render():
            # a changed head position invalidates the cached images
            station.plant.SetPositions(plant_ctx, station.head, v.pan_tilt + 1e-9 * np.random.rand(2))
            return (station.diagram.GetOutputPort("left_color_image").Eval(st_ctx),
                    station.diagram.GetOutputPort("right_color_image").Eval(st_ctx))
        t, _ = _median_time(render, args.repeats)
        stages["render"].append(t)
        t, disp = _median_time(lambda: compute_disparity(v.left, v.right, params.sgbm), args.repeats)
        stages["sgbm"].append(t)
        quality["sgbm"].append(depth_err(disp, v))
        t, p_W = _median_time(lambda: transform_points(v.X_WC, disparity_to_camera_points(disp, intr, B)),
                              args.repeats)
        stages["reproject"].append(t)
        fix = (seg.fixation_pixel(v.p_WFix, v.X_WC, intr) if np.all(np.isfinite(v.p_WFix))
               else np.array([intr.cx, intr.cy]))
        t, s = _median_time(lambda: seg.segment(v.left, disp, intr, B, fix, params.segmentation), args.repeats)
        stages["segmentation"].append(t)
        quality["segmentation"].append(iou(s.labels, v, targets[k]))
        p_W[~np.isfinite(disp)] = np.nan
        clouds.append(labelled_cloud(StereoView(v.left, disp, p_W, v.X_WC), s.labels, k, k))
        if not args.no_alternatives:
            for mode in ("3way", "hh"):
                sg = dataclasses.replace(params.sgbm, mode=mode)
                t, d2 = _median_time(lambda: compute_disparity(v.left, v.right, sg), args.repeats)
                alt[f"sgbm mode {mode}"].append(t)
                quality[f"sgbm mode {mode}"].append(depth_err(d2, v))
            sp = dataclasses.replace(params.segmentation, downsample=1)
            t, s1 = _median_time(lambda: seg.segment(v.left, disp, intr, B, fix, sp), args.repeats)
            alt["segmentation downsample 1"].append(t)
            quality["segmentation downsample 1"].append(iou(s1.labels, v, targets[k]))

    t_merge, merged = _median_time(lambda: merge_views(clouds, params), args.repeats)
    t_proj, _ = _median_time(lambda: vision_grid(merged, scenario.X_WT(), scenario.grid.fine_spec(), params),
                             args.repeats)

    print("\nmedian seconds per view (median over views of the per-view medians):")
    for k, ts in stages.items():
        extra = ""
        if k == "sgbm":
            extra = f"  (median depth error {1000 * np.median(quality['sgbm']):.2f} mm)"
        if k == "segmentation":
            extra = f"  (figure IoU {np.round(quality['segmentation'], 3).tolist()})"
        print(f"  {k:<14s} {np.median(ts):8.3f} s{extra}")
    total = sum(np.median(ts) for ts in stages.values())
    print(f"  {'total':<14s} {total:8.3f} s per view")
    print(f"once per scene: merge + outlier removal {t_merge:.3f} s ({len(merged)} points), "
          f"projection {t_proj:.3f} s")
    if not args.no_alternatives:
        print("\nalternatives (ratio = alternative time / default time, same process):")
        for name, ts in alt.items():
            base = stages["sgbm"] if name.startswith("sgbm") else stages["segmentation"]
            ratio = np.median(ts) / np.median(base)
            q = quality[name]
            qs = (f"median depth error {1000 * np.median(q):.2f} mm" if name.startswith("sgbm")
                  else f"figure IoU {np.round(q, 3).tolist()}")
            print(f"  {name:<26s} {np.median(ts):8.3f} s  ratio {ratio:5.2f}  {qs}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
