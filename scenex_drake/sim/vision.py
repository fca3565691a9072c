"""Vision on the station: the head visits the fixations, the views are captured,
segmented and each projected onto the fine grid ("vision first, then touch").

:func:`add_vision` wires StereoDepth → Segmentation → CloudAggregator and
StereoDepth + Segmentation → GridProjection to a station's cameras;
:func:`observe_scene` drives an existing context through the fixations (the
scenario's, or, when it gives none, a wide look at the table followed by the
candidates attention finds in it); :func:`run_vision` does both on a fresh
station and returns a :class:`VisionRun`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from tqdm import tqdm

from scenex_drake.core.grid import GridSpec, OccupancyGrid, TwoLevelGrid
from scenex_drake.errors import ScenexError
from scenex_drake.sim.params import camera_intrinsics, vision_params
from scenex_drake.systems.cloud_aggregator import CloudAggregator
from scenex_drake.systems.grid_projection import GridProjection
from scenex_drake.systems.segmentation import Segmentation
from scenex_drake.systems.stereo_depth import StereoDepth, force_update
from scenex_drake.vision.attention import AttentionParams, find_candidates
from scenex_drake.vision.pipeline import LabelledCloud, VisionParams
from scenex_drake.vision.sequencing import Look

log = logging.getLogger("scenex_drake.vision")


@dataclass
class VisionSystems:
    """The vision systems added to a diagram."""

    stereo: StereoDepth
    segmentation: Segmentation
    aggregator: CloudAggregator
    projection: GridProjection
    sequencer: object = None  # the FixationSequencer when vision runs inside the Simulator


def add_vision(builder: DiagramBuilder, station, scenario, params: VisionParams | None = None,
               period: float | None = None) -> VisionSystems:
    """Adds the vision chain to ``builder`` and connects it to ``station``'s ports.

    Args:
        builder: the builder that holds (or will hold) ``station``.
        station: the :class:`~scenex_drake.sim.station.Station` (or its
            Diagram, then no object is excluded from observation), already
            added to ``builder``.
        scenario: its Scenario (camera, grid, table pose).
        params: vision settings (default: from ``scenario.vision``).
        period: when given, stereo (at 0, period, ...) and segmentation (half
            a period later) also run periodically; otherwise only on forced
            updates (see :func:`observe_scene`). Aggregation and projection
            always run on forced updates only: one projection per view.

    The Segmentation ``fixation`` input is left unconnected: fix it per view.
    """
    params = params or vision_params(scenario)
    intr, B = camera_intrinsics(scenario), scenario.stereo.baseline
    hidden = station.hidden_labels() if hasattr(station, "hidden_labels") else []
    station = getattr(station, "diagram", station)
    stereo = builder.AddSystem(StereoDepth(intr, B, params.sgbm, period=period, max_depth=params.max_depth,
                                           excluded_labels=hidden))
    # half a period later, so each segmentation sees the stereo sample just taken
    segm = builder.AddSystem(Segmentation(intr, B, params.segmentation, period=period,
                                          offset=0.5 * period if period else 0.0, support_z=scenario.table.height))
    agg = builder.AddSystem(CloudAggregator(outlier_k=params.outlier_k, outlier_std_ratio=params.outlier_std_ratio))
    g = scenario.grid
    proj = builder.AddSystem(GridProjection(g.coarse_spec(), g.fine_factor, scenario.X_WT(), intr, params.projection))
    systems = VisionSystems(stereo, segm, agg, proj)
    connect_vision_chain(builder, station, systems, bool(hidden))
    return systems


def connect_vision_chain(builder: DiagramBuilder, station, systems: VisionSystems, label_masking: bool) -> None:
    """Station cameras -> stereo -> segmentation -> aggregator / projection, the wires
    both ways of running vision share (``label_masking``: the hidden objects' pixels)."""
    stereo, segm, agg, proj = systems.stereo, systems.segmentation, systems.aggregator, systems.projection
    for side in ("left", "right"):
        builder.Connect(station.GetOutputPort(f"{side}_color_image"), stereo.GetInputPort(f"{side}_color_image"))
    builder.Connect(station.GetOutputPort("X_WC_left"), stereo.GetInputPort("X_WC_left"))
    if label_masking:
        builder.Connect(station.GetOutputPort("left_label_image"), stereo.GetInputPort("left_label_image"))
        builder.Connect(station.GetOutputPort("left_depth_image"), stereo.GetInputPort("left_depth_image"))
    builder.Connect(stereo.GetOutputPort("stereo_view"), segm.GetInputPort("stereo_view"))
    builder.Connect(segm.GetOutputPort("labelled_points"), agg.GetInputPort("labelled_points"))
    builder.Connect(stereo.GetOutputPort("stereo_view"), proj.GetInputPort("stereo_view"))
    builder.Connect(segm.GetOutputPort("label_image"), proj.GetInputPort("label_image"))


@dataclass
class CapturedView:
    """One visited fixation: images (left camera), stereo and segmentation."""

    index: int  # object hypothesis k of the fixation; -1 for the wide look
    pan_tilt: np.ndarray
    p_WFix: np.ndarray  # NaN when the fixation was given as pan/tilt
    left: np.ndarray
    right: np.ndarray
    depth: np.ndarray
    label: np.ndarray
    X_WC: np.ndarray
    disparity: np.ndarray
    segmentation: np.ndarray  # label image (FIGURE=0, BACKGROUND=1, SURFACE=2, UNSEEN=-1)
    n_points: int
    found: bool = False  # the segmentation found an object


@dataclass
class VisionRun:
    """Result of the visual exploration of a scene."""

    views: list
    cloud: LabelledCloud
    fine: OccupancyGrid
    coarse: OccupancyGrid
    seconds: dict = field(default_factory=dict)  # stage -> list of seconds per view
    diagram: object = None
    context: object = None
    station: object = None
    systems: VisionSystems | None = None
    fixations: list = field(default_factory=list)  # fixation points used (W, m), wide look excluded
    objects_found: int = 0  # fixations whose segmentation found an object
    candidates: list = field(default_factory=list)  # attention's Candidates (empty with fixed fixations)
    sequence: object = None  # the SequencerState, when vision ran inside the Simulator
    sim_time: float = 0.0  # simulated seconds the vision phase took (0 when forced)
    head_log: tuple | None = None  # (times (N,), head states (4, N)) when logged


def attention_region(scenario, margin: float = 0.02) -> tuple:
    """(xmin, ymin, xmax, ymax) in T where attention looks for objects: the grid plus ``margin`` (m)."""
    g = scenario.grid.coarse_spec()
    return (g.origin[0] - margin, g.origin[1] - margin, g.origin[0] + g.extent[0] + margin,
            g.origin[1] + g.extent[1] + margin)


def looks_from_candidates(scenario, candidates, params: VisionParams | None = None) -> list:
    """Fixations on attention's candidates, most salient first, at most ``head.max_fixations``.

    Candidates the head cannot point at (outside its pan/tilt range) are skipped.
    """
    from scenex_drake.sim.scenario import Fixation

    params = params or vision_params(scenario)
    looks = []
    for c in candidates:
        if len(looks) >= scenario.head.max_fixations:
            break
        pt = scenario.head.pan_tilt(Fixation(point=[float(v) for v in c.p_W]))
        if abs(pt[0]) > math.pi / 2 or not -0.5236 <= pt[1] <= 1.3963:
            continue
        looks.append(Look(tuple(pt), tuple(float(v) for v in c.p_W), len(looks),
                          c.fovea_radius(params.segmentation.roi_radius)))
    return looks


def fixed_looks(scenario) -> list:
    """The scenario's own fixations as Looks (object k = the k-th fixation)."""
    return [Look(tuple(scenario.head.pan_tilt(f)), tuple(f.point) if f.point else (float("nan"),) * 3, k)
            for k, f in enumerate(scenario.head.fixations)]


def wide_look(scenario) -> Look:
    """The wide look at the grid's centre (not segmented: whole-table evidence, attention's input)."""
    wide = scenario.wide_fixation()
    return Look(tuple(scenario.head.pan_tilt(wide)), tuple(wide.point), -1)


def _look(diagram, context, station, systems: VisionSystems, look: Look, keep_images: bool, times: dict):
    """Points the head, samples stereo, segments, aggregates and projects one view."""
    plant = station.plant
    plant_ctx = plant.GetMyMutableContextFromRoot(context)
    station_ctx = station.diagram.GetMyMutableContextFromRoot(context)
    seg_ctx = systems.segmentation.GetMyMutableContextFromRoot(context)
    pan_tilt = np.asarray(look.pan_tilt, float)
    plant.SetPositions(plant_ctx, station.head, pan_tilt)
    plant.SetVelocities(plant_ctx, station.head, np.zeros(2))
    station.diagram.GetInputPort("head_position").FixValue(station_ctx, pan_tilt)
    systems.segmentation.GetInputPort("fixation").FixValue(seg_ctx, look.fixation_vector())
    t0 = time.perf_counter()
    force_update(systems.stereo, context)
    t1 = time.perf_counter()
    force_update(systems.segmentation, context)
    t2 = time.perf_counter()
    force_update(systems.aggregator, context)
    force_update(systems.projection, context)
    t3 = time.perf_counter()
    times["render+stereo"].append(t1 - t0)
    times["segmentation"].append(t2 - t1)
    times["aggregate+project"].append(t3 - t2)
    sctx = systems.segmentation.GetMyContextFromRoot(context)
    found = bool(systems.segmentation.GetOutputPort("found").Eval(sctx)[0] > 0.5)
    if not keep_images:
        return None, found
    sv = systems.stereo.view_from_context(systems.stereo.GetMyContextFromRoot(context))
    lab = systems.segmentation.GetOutputPort("label_image").Eval(sctx)
    n = len(systems.segmentation.GetOutputPort("labelled_points").Eval(sctx))
    out = station.diagram
    return CapturedView(
        look.index, np.asarray(look.pan_tilt, float), np.asarray(look.p_WFix, float),
        out.GetOutputPort("left_color_image").Eval(station_ctx).data[:, :, :3].copy(),
        out.GetOutputPort("right_color_image").Eval(station_ctx).data[:, :, :3].copy(),
        out.GetOutputPort("left_depth_image").Eval(station_ctx).data[:, :, 0].copy(),
        out.GetOutputPort("left_label_image").Eval(station_ctx).data[:, :, 0].astype(np.int32),
        sv.X_WC, sv.disparity, lab.copy(), n, found), found


def observe_scene(diagram, context, station, systems: VisionSystems, scenario, progress: bool = True,
                  keep_images: bool = True, attention: AttentionParams = AttentionParams()) -> VisionRun:
    """Visits the fixations, projecting each view onto the grid (one Bayes update per view).

    With ``scenario.head.fixations`` given, the head visits them in order.
    Without, it first takes a wide look at the grid's centre (evidence for
    the whole visible table, no segmentation); attention finds the object
    candidates in that view, and the head fixates up to
    ``head.max_fixations`` of them, largest first. A fixation that finds
    nothing logs one warning and the run goes on.

    The head joints are set to each fixation's pan/tilt (and the head command
    to the same values, so the PD keeps them there); each system runs by a
    forced update.

    Args:
        diagram, context: the root diagram holding ``station`` and ``systems``
            and its context (modified in place).
        station: the :class:`scenex_drake.sim.station.Station`.
    """
    times = {"render+stereo": [], "segmentation": [], "aggregate+project": []}
    views, candidates, found = [], [], []
    head = scenario.head
    if head.fixations:
        looks = fixed_looks(scenario)
    else:
        v, _ = _look(diagram, context, station, systems, wide_look(scenario), keep_images, times)
        if v is not None:
            views.append(v)
        sv = systems.stereo.view_from_context(systems.stereo.GetMyContextFromRoot(context))
        candidates = find_candidates(sv.p_W[sv.valid], scenario.X_WT(), attention_region(scenario), attention)
        looks = looks_from_candidates(scenario, candidates)
        if not looks:
            log.warning("vision: attention found no object on the table in the wide look; going on")
    for look in tqdm(looks, desc="vision: fixations", disable=not progress):
        v, ok = _look(diagram, context, station, systems, look, keep_images, times)
        found.append(ok)
        if v is not None:
            views.append(v)
    t0 = time.perf_counter()
    proj_ctx = systems.projection.GetMyContextFromRoot(context)
    merged = LabelledCloud.from_array(systems.aggregator.GetOutputPort("merged_points").Eval(
        systems.aggregator.GetMyContextFromRoot(context)))
    fine = systems.projection.fine_grid_from_context(proj_ctx)
    times["clean (all views)"] = [time.perf_counter() - t0]
    two = TwoLevelGrid(systems.projection.coarse_spec, scenario.grid.fine_factor)
    two.fine = fine
    two.coarse_from_fine(systems.projection.rule)
    return VisionRun(views, merged, fine, two.coarse, times, diagram, context, station, systems,
                     fixations=[list(lk.p_WFix) for lk in looks], objects_found=int(sum(found)),
                     candidates=candidates)


def run_vision(scenario, params: VisionParams | None = None, progress: bool = True) -> VisionRun:
    """Builds the station plus the vision chain and observes the scene once."""
    from scenex_drake.sim.station import build_station

    t0 = time.perf_counter()
    station = build_station(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    systems = add_vision(builder, station, scenario, params)
    diagram = builder.Build()
    diagram.set_name("vision_station")
    context = diagram.CreateDefaultContext()
    station.fix_default_inputs(station.diagram.GetMyMutableContextFromRoot(context))
    build = time.perf_counter() - t0
    if progress:
        n = len(scenario.head.fixations)
        looks = f"{n} fixations" if n else "attention picks the fixations"
        print(f"[vision] station built in {build:.1f} s; {looks}")
    run = observe_scene(diagram, context, station, systems, scenario, progress)
    run.seconds["build"] = [build]
    return run


def object_footprints(scenario, spec, objects=None) -> dict:
    """True footprint of each object on the grid ``spec`` (table frame): name -> bool mask.

    A cell is inside when its centre lies in the object's footprint (box with
    yaw, cylinder, ellipsoid's horizontal section through its centre).
    """
    xy_T = spec.cell_centers()
    xy_W = scenario.to_world(xy_T)
    out = {}
    for obj in objects if objects is not None else scenario.all_objects():
        c, s = math.cos(obj.yaw), math.sin(obj.yaw)
        d = xy_W - np.asarray(obj.position[:2], float)
        lx, ly = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
        if obj.shape == "box":
            m = (np.abs(lx) <= obj.size[0] / 2) & (np.abs(ly) <= obj.size[1] / 2)
        elif obj.shape == "cylinder":
            m = lx**2 + ly**2 <= obj.size[0] ** 2
        else:
            m = (lx / obj.size[0]) ** 2 + (ly / obj.size[1]) ** 2 <= 1.0
        out[obj.name] = m.reshape(spec.shape)
    return out


def object_cover(scenario, spec, objects=None, samples: int = 10) -> np.ndarray:
    """Cells of ``spec`` that any object reaches into, however little: bool mask.

    The touch-side truth. ``object_footprints`` asks whether a cell's centre
    is inside; a finger swept into a cell meets an object that covers any part
    of it, and a contact there is charged to that cell. Tested on
    ``samples`` x ``samples`` points per cell (3 mm on 3 cm cells).
    """
    k = int(samples)
    if k < 1:
        raise ScenexError(f"object_cover needs samples >= 1 per cell side, got {samples!r}")
    fine = GridSpec((spec.shape[0] * k, spec.shape[1] * k), spec.resolution / k, spec.origin)
    out = np.zeros(spec.shape, bool)
    for m in object_footprints(scenario, fine, objects).values():
        out |= m.reshape(spec.shape[0], k, spec.shape[1], k).any(axis=(1, 3))
    return out


def run_folder_truths(scenario_path, folder, overrides=()):
    """(scenario, centre truth, cover truth) of a finished run's folder, for scoring it again.

    A sweep's folder (``seed_SSSS_STRATEGY``) gives its seed from its name; ``overrides``
    are the ``--set`` items the run was made with. Both truths are bool masks of the
    planning grid (:func:`object_footprints` by cell centre, :func:`object_cover`)."""
    import re
    from pathlib import Path

    from scenex_drake.sim.scenario import load_scenario

    overrides = list(overrides)
    m = re.match(r"seed_(\d+)_", Path(folder).name)
    if m:
        overrides.append(f"random_objects.seed={int(m.group(1))}")
    sc = load_scenario(scenario_path, overrides=overrides)
    spec = sc.grid.coarse_spec()
    centre = np.zeros(spec.shape, bool)
    for mask in object_footprints(sc, spec).values():
        centre |= mask
    return sc, centre, object_cover(sc, spec)


def finished_runs(scenario_path, folders, overrides=(), files=("grids.npz",)):
    """(folder, saved grids, centre truth, cover truth) of each run folder holding ``files``.

    A folder without one of them (an unfinished run) is skipped with a line on
    stderr; the grids are ``grids.npz`` loaded. Raises ScenexError when the
    scenario does not load (see :func:`run_folder_truths`)."""
    import sys
    from pathlib import Path

    for folder in map(Path, folders):
        missing = [name for name in files if not (folder / name).is_file()]
        if missing:
            print(f"{folder}: no {' or '.join(missing)} (unfinished run?); skipped", file=sys.stderr)
            continue
        _, centre, cover = run_folder_truths(scenario_path, folder, overrides)
        yield folder, np.load(folder / "grids.npz"), centre, cover


def fixated_objects(run: VisionRun, scenario) -> list:
    """Per view, the visible object nearest (in x, y) to the fixation point (or None)."""
    visible = [o for o in run.station.object_configs if o.visible]
    out = []
    for v in run.views:
        if v.index < 0 or not np.all(np.isfinite(v.p_WFix)) or not visible:
            out.append(None)
            continue
        d = [math.hypot(o.position[0] - v.p_WFix[0], o.position[1] - v.p_WFix[1]) for o in visible]
        out.append(visible[int(np.argmin(d))])
    return out


def summarize(run: VisionRun, scenario) -> dict:
    """Numbers of a run against the simulator's ground truth.

    Returns a dict with ``auc`` (fine grid vs the true footprints of all
    objects), ``known_fraction``, per view ``iou`` (figure vs the fixated
    object's label image), ``depth_median_error`` (m, stereo vs rendered
    depth) and per object ``known_cells`` / ``occupied_cells`` / ``cells``.
    """
    from scenex_drake.core.metrics import auc
    from scenex_drake.vision import segmentation as seg
    from scenex_drake.vision.stereo import depth_of_disparity

    intr = camera_intrinsics(scenario)
    fp = object_footprints(scenario, run.fine.spec, run.station.object_configs)
    truth = np.zeros(run.fine.spec.shape, bool)
    for m in fp.values():
        truth |= m
    prob = run.fine.prob()
    out = {"auc": auc(prob, truth), "known_fraction": float(run.fine.observed.mean()), "iou": [],
           "depth_median_error": [], "objects": {}}
    for v, obj in zip(run.views, fixated_objects(run, scenario)):
        z = depth_of_disparity(v.disparity, intr, scenario.stereo.baseline)
        both = np.isfinite(z) & np.isfinite(v.depth)
        out["depth_median_error"].append(float(np.median(np.abs(z[both] - v.depth[both]))))
        if obj is None:
            out["iou"].append(float("nan"))
            continue
        label = int(run.station.object_body(obj.name).index())
        gt, pr = v.label == label, v.segmentation == seg.FIGURE
        out["iou"].append(float((gt & pr).sum() / max((gt | pr).sum(), 1)))
    for name, m in fp.items():
        out["objects"][name] = {"cells": int(m.sum()), "known_cells": int(run.fine.observed[m].sum()),
                                "occupied_cells": int((run.fine.observed[m] & (prob[m] > 0.5)).sum())}
    return out


def save_run(run: VisionRun, out_dir) -> dict:
    """Writes images, segmentations, the labelled cloud and the grids of a run.

    Files: ``view<k>_{left,right,disparity,segmentation}.png``, ``cloud.npz``
    (p_W, rgb, labels, view), ``cloud.ply``, ``cloud_top.png``,
    ``grid_fine.png`` / ``grid_coarse.png`` (grey = 1 - P(occ), blue =
    unknown, +y up), ``grids.npz`` (probabilities and known masks).

    Returns:
        name -> path of every file written.
    """
    from pathlib import Path

    import cv2

    from scenex_drake.vision.report import grid_image, segmentation_overlay, top_view_png, write_ply, write_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for k, v in enumerate(run.views):
        files[f"view{k}_left"] = write_png(out / f"view{k}_left.png", v.left)
        files[f"view{k}_right"] = write_png(out / f"view{k}_right.png", v.right)
        d = np.nan_to_num(v.disparity, nan=0.0)
        dmax = max(float(d.max()), 1.0)
        col = cv2.applyColorMap(np.round(255 * d / dmax).astype(np.uint8), cv2.COLORMAP_TURBO)[:, :, ::-1]
        col[~np.isfinite(v.disparity)] = 0
        files[f"view{k}_disparity"] = write_png(out / f"view{k}_disparity.png", col)
        files[f"view{k}_segmentation"] = write_png(out / f"view{k}_segmentation.png",
                                                   segmentation_overlay(v.left, v.segmentation))
    c = run.cloud
    np.savez_compressed(out / "cloud.npz", p_W=c.p_W, rgb=c.rgb, labels=c.labels, view=c.view)
    files["cloud_npz"] = out / "cloud.npz"
    files["cloud_ply"] = write_ply(out / "cloud.ply", c.p_W, c.rgb, c.labels)
    files["cloud_top"] = top_view_png(out / "cloud_top.png", c.p_W, c.labels)
    files["grid_fine"] = write_png(out / "grid_fine.png", grid_image(run.fine, 6))
    files["grid_coarse"] = write_png(out / "grid_coarse.png", grid_image(run.coarse, 18))
    np.savez_compressed(out / "grids.npz", fine_prob=run.fine.prob(), fine_known=run.fine.observed,
                        coarse_prob=run.coarse.prob(), coarse_known=run.coarse.observed)
    files["grids"] = out / "grids.npz"
    return files


def fixations_on_objects(scenario, objects=None) -> list:
    """One fixation per visible object, at its centre (the paper picks fixations by hand).

    Args:
        scenario: the Scenario (table height and objects).
        objects: ObjectConfigs to use (default: ``scenario.all_objects()``);
            invisible ones are skipped.

    Returns:
        a list of ``Fixation`` with ``point`` set, in object order.
    """
    from scenex_drake.sim.scenario import Fixation

    objs = objects if objects is not None else scenario.all_objects()
    return [Fixation(point=[float(o.position[0]), float(o.position[1]), scenario.table.height + o.height() / 2])
            for o in objs if o.visible]
