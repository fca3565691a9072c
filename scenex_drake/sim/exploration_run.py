"""One closed-loop exploration run: vision, then touch until done; results on disk as they come.

Files written to the output folder:

* ``measurements.jsonl``: one JSON object per haptic measurement, appended
  as soon as the GP reflects it (an interrupted run keeps them);
* ``metrics.json``: the summary (see :func:`run_exploration`);
* ``grids.npz``: the planning and fine grids (log-odds, known masks) after
  vision (``vision_*``) and at the end (``final_*``);
* ``grid_vision.png``, ``grid_final.png``, ``grid_gp_mean.png``,
  ``grid_gp_variance.png`` (and ``grid_fine_*.png``);
* ``recording.html``: a self-contained Meshcat replay (when recording).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus
from tqdm import tqdm

from scenex_drake import jsonio
from scenex_drake.core.exploration import ExplorationConfig, gp_map_from, gp_map_probability
from scenex_drake.core.gp import GridGP
from scenex_drake.core.metrics import auc
from scenex_drake.errors import ScenexError
from scenex_drake.outdir import make_out_dir
from scenex_drake.plots import save_grid_png
from scenex_drake.sim.closed_loop import build_closed_loop
from scenex_drake.sim.params import gp_config
from scenex_drake.sim.run_controls import MeshcatControls, cells_left, expected_total
from scenex_drake.sim.station import start_recording
from scenex_drake.sim.vision import object_footprints
from scenex_drake.sim.vision_sim import run_vision_phase
from scenex_drake.systems.messages import PlannerStatus

#: files of a run (removed from the output folder when a new run starts there)
RESULT_FILES = ("metrics.json", "measurements.jsonl", "recording.html", "grids.npz")

#: the GP map scored as ``gp_auc``: the same definition as the synthetic benchmark's
#: (``core.exploration.gp_map_probability``: the OG on known cells, the GP's P(occ) on the unknown ones)
GP_MAP = ExplorationConfig().gp_map

#: simulated seconds allowed per measurement of the budget, and for start-up
SECONDS_PER_MEASUREMENT = 6.0
STARTUP_SECONDS = 10.0


def _grid_auc(prob, truth) -> float:
    truth = np.asarray(truth, bool)
    if truth.all() or not truth.any():
        return float("nan")
    return float(auc(np.asarray(prob).ravel(), truth.ravel()))


def run_exploration(scenario, out_dir, strategy=None, budget=None, meshcat=None, record=True,
                    progress=True, max_sim_time=None, controls=False) -> dict:
    """Runs Algorithm 1 in the Drake diagram and writes the results.

    Args:
        scenario: a validated Scenario.
        out_dir: output folder (created).
        strategy, budget: override the scenario's exploration settings; budget
            0 stops after vision.
        meshcat: a Meshcat on localhost (needed for ``recording.html``), or None.
        record: record the run for the HTML replay (needs ``meshcat``).
        max_sim_time: stop after this many simulated seconds (default: from the budget).
        controls: show Meshcat buttons to pause / stop the touch phase and a
            real-time-rate slider (needs ``meshcat``; for live viewing).

    Returns:
        The metrics dict also written to ``metrics.json``: ``vision_og_auc``,
        ``vision_known_fraction`` (known planning cells / all after vision),
        ``vision_fixations`` (fixation points used, W, m), ``vision_objects_found``,
        ``measurements`` [{index, sim_time, cell, contact, log_p_occ,
        log_p_emp (the sensor model of Eq. 2), og_auc, gp_auc, max_object_shift_m}],
        ``final`` {og_auc, gp_auc (against the footprints the scenario put the
        objects at: a cell is occupied when its centre is inside), og_auc_now,
        gp_auc_now (against where they are at the end: touch can move them),
        og_auc_cover, gp_auc_cover (a cell is occupied when any object reaches
        into it, as a finger swept into it would find; ``vision_og_auc_cover``
        the same after vision), measurements, contacts, replans, ...},
        ``relooks`` (re-looks of the head during touch), ``objects_moved_detected``
        (objects they found moved), ``wall_time_s``, ``sim_time_s``,
        ``real_time_factor`` and the settings.
    """
    out = prepare_out_dir(out_dir)
    wall0 = time.perf_counter()
    say = (lambda msg: print(msg, flush=True)) if progress else (lambda msg: None)
    say(f"[simulate] building the closed-loop diagram for {scenario.name!r}")
    loop = build_closed_loop(scenario, meshcat, strategy=strategy, budget=budget)
    strategy = strategy or scenario.exploration.strategy
    budget = scenario.exploration.budget if budget is None else int(budget)
    diagram = loop.diagram
    context = diagram.CreateDefaultContext()
    n_fix = len(scenario.head.fixations)
    say(f"[simulate] vision: {n_fix} fixations" if n_fix else "[simulate] vision: attention picks the fixations")
    vis = run_vision_phase(diagram, context, loop.station, loop.vision, scenario, progress=progress)
    vision_og_auc = _grid_auc(vis.coarse.prob(), loop.truth)
    vision_og_cover = _grid_auc(vis.coarse.prob(), loop.truth_cover)
    vision_fine_auc = _grid_auc(vis.fine.prob(), loop.truth_fine)
    extent_T = _extent(scenario)
    save_grid_png(out / "grid_vision.png", vis.coarse.prob(), vis.coarse.observed, truth=loop.truth,
                  title=f"planning grid after vision (AUC {vision_og_auc:.3f})", extent=extent_T)
    save_grid_png(out / "grid_fine_vision.png", vis.fine.prob(), vis.fine.observed, truth=loop.truth_fine,
                  title=f"fine stereo grid after vision (AUC {vision_fine_auc:.3f})", extent=extent_T)
    say(f"[simulate] vision done: planning-grid AUC {vision_og_auc:.3f}, fine-grid AUC {vision_fine_auc:.3f}, "
        f"{int(vis.coarse.observed.sum())}/{vis.coarse.observed.size} planning cells known")
    if not np.asarray(loop.truth, bool).any():
        say("[simulate] no object stands on the planning grid, so every AUC is undefined (null in metrics.json); "
            "move the objects or the grid (grid.origin, grid.extent)")

    rows: list[dict] = []
    status = PlannerStatus()
    sim_time = vis.sim_time
    if budget > 0:
        rows, status, sim_time = _touch(loop, diagram, context, out, budget, meshcat if record else None,
                                        progress, max_sim_time, meshcat if controls else None)
    elif meshcat is not None and record:
        diagram.ForcedPublish(context)  # the scene and the vision grid, for the replay
        if loop.overlay is not None:
            loop.overlay.frame_camera()
        (out / "recording.html").write_text(meshcat.StaticHtml())
    gctx = loop.gp_predictor.GetMyContextFromRoot(context)
    grids = loop.grid_estimator.grids_from_context(loop.grid_estimator.GetMyContextFromRoot(context))
    if budget == 0 or grids.coarse.observed.sum() == 0:
        grids.fine = vis.fine
        grids.coarse = vis.coarse
    n = loop.world_spec.size
    shape = loop.world_spec.shape
    pred = loop.gp_predictor.GetOutputPort("prediction").Eval(gctx)
    gp_p, gp_var = pred.probability, pred.variance
    if pred.version < 0 and grids.coarse.observed.any():
        # vision only: the GP predictor never ran in the simulation; predict the vision grid directly
        gp = GridGP(shape, gp_config(scenario))
        gp.fit_grid(grids.coarse.prob(), grids.coarse.observed, rng=np.random.default_rng(scenario.exploration.seed))
        gp_var = np.reshape(gp.predict()[1], shape)
        gp_p = np.reshape(gp.prob(), shape)
    np.savez_compressed(out / "grids.npz", **_grid_arrays("vision", vis), **_grid_arrays("final", grids))
    final_og = _grid_auc(grids.coarse.prob(), loop.truth)
    final_gp = _grid_auc(gp_map_probability(gp_p, grids.coarse, GP_MAP), loop.truth)
    truth_now = _truth_now(loop, context)
    final_og_now = _grid_auc(grids.coarse.prob(), truth_now)
    final_og_cover = _grid_auc(grids.coarse.prob(), loop.truth_cover)
    final_gp_cover = _grid_auc(gp_map_probability(gp_p, grids.coarse, GP_MAP), loop.truth_cover)
    final_gp_now = _grid_auc(gp_map_probability(gp_p, grids.coarse, GP_MAP), truth_now)
    save_grid_png(out / "grid_final.png", grids.coarse.prob(), grids.coarse.observed, truth=loop.truth,
                  title=f"planning grid, final ({status.n_measurements} measurements, AUC {final_og:.3f})",
                  extent=extent_T)
    save_grid_png(out / "grid_fine_final.png", grids.fine.prob(), grids.fine.observed, truth=loop.truth_fine,
                  title="fine stereo grid, final", extent=extent_T)
    save_grid_png(out / "grid_gp_mean.png", gp_p, None, truth=loop.truth,
                  title=f"GP prediction P(occ) = Phi(mean) (AUC {final_gp:.3f})", extent=extent_T)
    save_grid_png(out / "grid_gp_variance.png", gp_var, kind="field", title="GP predictive variance",
                  extent=extent_T)
    moved = _object_displacements(loop, context)
    relooks, moved_detected = (int(v) for v in loop.grid_estimator.GetOutputPort("relook_stats").Eval(
        loop.grid_estimator.GetMyContextFromRoot(context)))
    if relooks and progress:
        say(f"[simulate] re-looks: {relooks}, objects found moved by them: {moved_detected}")
    if moved and progress:
        worst = max(moved, key=moved.get)
        say(f"[simulate] objects pushed by touch: largest displacement {moved[worst] * 1e3:.1f} mm ({worst})")
    wall = time.perf_counter() - wall0
    metrics = {
        "scenario": scenario.name,
        "strategy": strategy,
        "budget": budget,
        "vision_og_auc": vision_og_auc,
        "vision_fine_og_auc": vision_fine_auc,
        "vision_og_auc_cover": vision_og_cover,
        "vision_known_fraction": float(vis.coarse.observed.mean()),
        "vision_fixations": vis.fixations,
        "vision_objects_found": vis.objects_found,
        "measurements": rows,
        "final": {"og_auc": final_og, "gp_auc": final_gp, "og_auc_now": final_og_now, "gp_auc_now": final_gp_now,
                  "og_auc_cover": final_og_cover, "gp_auc_cover": final_gp_cover,
                  "measurements": status.n_measurements,
                  "contacts": status.n_contacts, "replans": status.n_replans,
                  "unreachable": status.n_unreachable, "blocked": status.n_blocked,
                  "done": status.done,
                  "known_cells": int(grids.coarse.observed.sum()), "cells": n},
        "wall_time_s": wall,
        "sim_time_s": sim_time,
        "real_time_factor": sim_time / wall if wall > 0 else float("nan"),
        "object_displacement_m": moved,
        "relooks": relooks,
        "objects_moved_detected": moved_detected,
        "object_cells_known_occupied": _cells_known_occupied(loop, grids.coarse),
        "grid": {"shape": list(shape), "cell": scenario.grid.coarse_cell, "fine_factor": scenario.grid.fine_factor},
    }
    (out / "metrics.json").write_text(jsonio.dumps(metrics, indent=1))
    return metrics


def _grid_arrays(prefix: str, grids) -> dict:
    return {f"{prefix}_coarse_logodds": grids.coarse.logodds, f"{prefix}_coarse_known": grids.coarse.observed,
            f"{prefix}_fine_logodds": grids.fine.logodds, f"{prefix}_fine_known": grids.fine.observed}


def prepare_out_dir(out_dir) -> Path:
    """Creates the output folder (or checks it is one) and removes the files of an earlier run."""
    out = make_out_dir(out_dir)
    for name in RESULT_FILES:
        (out / name).unlink(missing_ok=True)
    for old in out.glob("grid_*.png"):
        old.unlink()
    (out / "measurements.jsonl").touch()
    return out


def _object_displacements(loop, context) -> dict:
    """Horizontal distance (m) each object moved from where the scenario put it.

    Objects can be pushed by the hand (the paper saw it on its robot too); the
    map is scored against the initial footprints, so this says how far the
    scene drifted from them.
    """
    station = loop.station
    plant_ctx = station.plant.GetMyContextFromRoot(context)
    out = {}
    for obj in station.object_configs:
        p = station.object_body(obj.name).EvalPoseInWorld(plant_ctx).translation()
        out[obj.name] = float(np.hypot(p[0] - obj.position[0], p[1] - obj.position[1]))
    return out


def _cells_known_occupied(loop, grid) -> dict:
    """Per object: the share of its planning cells (at its start footprint)
    that the final grid knows and holds occupied (P > 0.5)."""
    scenario = loop.station.scenario
    spec = scenario.grid.coarse_spec()
    occupied = grid.observed & (grid.prob() > 0.5)
    out = {}
    for name, mask in object_footprints(scenario, spec, loop.station.object_configs).items():
        out[name] = float(occupied[mask].mean()) if mask.any() else None
    return out


def _truth_now(loop, context) -> np.ndarray:
    """The objects' footprints on the planning grid where they are now (for a
    scene the hand has moved): each object at its current x, y and yaw."""
    station = loop.station
    plant_ctx = station.plant.GetMyContextFromRoot(context)
    moved = []
    for obj in station.object_configs:
        X = station.object_body(obj.name).EvalPoseInWorld(plant_ctx)
        yaw = float(RollPitchYaw(X.rotation()).yaw_angle())
        moved.append(dataclasses.replace(obj, position=[float(X.translation()[0]), float(X.translation()[1])],
                                         yaw=yaw))
    spec = loop.station.scenario.grid.coarse_spec()
    out = np.zeros(spec.shape, dtype=bool)
    for mask in object_footprints(loop.station.scenario, spec, moved).values():
        out |= mask
    return out


def _extent(scenario):
    spec = scenario.grid.coarse_spec()
    x0, y0 = spec.origin
    w, d = spec.extent
    return (x0, x0 + w, y0, y0 + d)


def _touch(loop, diagram, context, out, budget, meshcat, progress, max_sim_time, live_meshcat=None):
    """Simulates the haptic exploration; returns (rows, status, sim seconds)."""
    planner, est, gp = loop.planner, loop.grid_estimator, loop.gp_predictor
    p_ctx = planner.GetMyContextFromRoot(context)
    g_ctx = gp.GetMyContextFromRoot(context)
    e_ctx = est.GetMyContextFromRoot(context)
    log = (out / "measurements.jsonl").open("w")
    rows: list[dict] = []
    pending: dict[int, dict] = {}
    state = {"last_seq": 0, "t_done": None}
    # the monitor runs at every step boundary (~900 a simulated second): ports looked up once
    measurement_port, status_port = planner.GetOutputPort("measurement"), planner.GetOutputPort("status")
    prediction_port, coarse_port = gp.GetOutputPort("prediction"), est.GetOutputPort("coarse_grid")

    def expected():
        # the ETA follows the reachable unknown cells, not the budget (STC and U3 usually stop early)
        known = coarse_port.Eval(e_ctx).known
        return expected_total(len(rows), cells_left(known, planner.session(p_ctx).unreachable), budget)

    bar = tqdm(total=expected() if progress else budget, desc="[simulate] haptic measurements", unit="meas",
               disable=not progress)

    def follow_cells_left():
        bar.total = expected()
        bar.refresh()

    def monitor(root_context):
        t = root_context.get_time()
        m = measurement_port.Eval(p_ctx)
        if m.seq > state["last_seq"]:
            pending[m.seq] = {"index": m.seq, "sim_time": m.time, "cell": [int(m.cell[0]), int(m.cell[1])],
                              "contact": bool(m.contact), "log_p_occ": m.log_p_occ, "log_p_emp": m.log_p_emp}
            state["last_seq"] = m.seq
        if pending:
            pred = prediction_port.Eval(g_ctx)
            ready = [s for s in pending if s <= pred.version]
            if ready:
                grid = coarse_port.Eval(e_ctx)
                og = _grid_auc(grid.prob, loop.truth)
                gpa = _grid_auc(gp_map_from(pred.probability, grid.prob, grid.known, GP_MAP), loop.truth)
                shift = max(_object_displacements(loop, root_context).values(), default=0.0)
                og_now = _grid_auc(grid.prob, _truth_now(loop, root_context))
                for s in sorted(ready):
                    row = {**pending.pop(s), "og_auc": og, "gp_auc": gpa, "og_auc_now": og_now,
                           "max_object_shift_m": shift}
                    rows.append(row)
                    log.write(jsonio.dumps(row) + "\n")
                    log.flush()
                    bar.update(1)
                    bar.set_postfix(og_auc=f"{og:.3f}", gp_auc=f"{gpa:.3f}", contacts=sum(r["contact"] for r in rows))
                if progress:
                    follow_cells_left()
        if ctl is not None and ctl.poll():
            return EventStatus.ReachedTermination(planner, "stopped from Meshcat")
        if status_port.Eval(p_ctx).done and not pending:
            if state["t_done"] is None:
                state["t_done"] = t
            elif t - state["t_done"] > 0.1:   # let the last update reach the grid and the GP
                return EventStatus.ReachedTermination(planner, "exploration finished")
        return EventStatus.Succeeded()

    simulator = Simulator(diagram, context)
    ApplySimulatorConfig(loop.station.scenario.simulator, simulator)
    simulator.set_monitor(monitor)
    ctl = MeshcatControls(live_meshcat, simulator) if live_meshcat is not None else None
    visualizer = _visualizer(loop)
    if meshcat is not None and visualizer is not None:
        start_recording(meshcat, live=live_meshcat is not None)  # at a lower frame rate than the live view
    simulator.Initialize()
    if progress:
        follow_cells_left()
    t_max = max_sim_time or (STARTUP_SECONDS + SECONDS_PER_MEASUREMENT * budget)
    try:
        simulator.AdvanceTo(t_max)
    except RuntimeError as exc:
        raise ScenexError(f"the simulation failed at t = {context.get_time():.3f} s: {exc}") from None
    finally:
        bar.close()
        log.close()
        if ctl is not None:
            ctl.close()
    if meshcat is not None and visualizer is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        if loop.overlay is not None:
            loop.overlay.frame_camera()  # open the replay looking at the table, not from afar
        (out / "recording.html").write_text(meshcat.StaticHtml())
    return rows, planner.GetOutputPort("status").Eval(p_ctx), context.get_time()


def _visualizer(loop):
    try:
        return loop.station.diagram.GetSubsystemByName("meshcat_visualizer")
    except RuntimeError:
        return None
