"""The paper's synthetic benchmark (Sec. VIII-A): per-scene jobs, resumable storage, aggregation.

One job is one scene: the camera views, the camera-only AUC of the OG and of
the GP map for every kernel (Fig. 6 and the 0.7697 / 0.9058 table), then one
exploration run per strategy (Fig. 5). Each finished scene is written to
``out/scenes/scene_NNNN.json`` at once, so an interrupted run keeps it, and
:func:`aggregate` builds ``results.json`` from whatever scene files exist.
"""

from __future__ import annotations

import copy
import hashlib
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from scenex_drake import jsonio
from scenex_drake.core.exploration import ExplorationConfig, GpTracker, explore, gp_map_probability
from scenex_drake.core.metrics import auc, crossings, roc_on_grid
from scenex_drake.core.planners import STRATEGIES, strategy_label
from scenex_drake.core.scenes import SceneConfig, make_scene
from scenex_drake.errors import ScenexError

#: AUC levels at which the measurements a strategy needed are reported
AUC_THRESHOLDS = (0.90, 0.95, 0.97)
KERNELS = ("se", "nn")
#: FPR points at which per-scene ROC curves are sampled and averaged (Fig. 6)
FPR_GRID = np.linspace(0.0, 1.0, 101)
PAPER_OG_AUC = 0.7697
PAPER_GP_AUC = 0.9058


@dataclass
class BenchmarkConfig:
    """Everything that determines a benchmark's numbers (not how it is run).

    Attributes:
        n_scenes: synthetic scenes (ignored with user maps: one per map).
        seed: master seed; scene i and its runs draw from
            ``SeedSequence([seed, i, ...])``, so a scene's numbers do not
            depend on which other scenes, strategies or workers there are.
        strategies: exploration strategies run on every scene.
        kernels: GP kernels compared after the camera (Fig. 6).
        exploration_kernel: kernel of the GP the strategies use and whose
            map is scored during exploration (the paper's choice, SE).
        maps_dir: folder of user ground-truth maps, or None for synthetic.
        scene: scene generator and camera parameters.
        exploration: loop parameters (budget, cadence, touch model, ...).
        camera_gp: GpConfig fields other than the kernel (dict; GpConfig
            defaults for anything absent) of the camera-only GP maps (Fig. 6
            and the AUC table). ``n_train=5000``: every cell the camera saw on
            a 70 x 70 map (4900 cells), a seeded sample of 5000 on larger user
            maps, whose memory would otherwise grow with the square of the
            known cells (8.5 GB at 150 x 150).
        gp: GpConfig fields of the exploration GP. ``n_train=1000``: at most
            1000 training cells, drawn from the camera's known set and kept at
            that size while measurements arrive (the GP drops camera cells
            first), so a rank-one GP update costs the same at the end of a
            run as at its start (~1.5 ms). Together with
            ``ExplorationConfig.gp_min_var`` (only informative cells join)
            a run makes a few hundred GP updates instead of thousands. Its
            AUC at t = 0 is a little below the camera-only GP's (a sample of
            the camera cells rather than all of them).
        planner: PlannerConfig fields other than the strategy (dict).
    """

    n_scenes: int = 50
    seed: int = 0
    strategies: tuple = STRATEGIES
    kernels: tuple = KERNELS
    exploration_kernel: str = "se"
    maps_dir: str | None = None
    scene: SceneConfig = field(default_factory=SceneConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    camera_gp: dict = field(default_factory=lambda: {"n_train": 5000})
    gp: dict = field(default_factory=lambda: {"n_train": 1000})
    planner: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["strategies"] = list(self.strategies)
        d["kernels"] = list(self.kernels)
        d["camera_gp_configs"] = {kern: {k: _jsonable(v) for k, v in asdict(_gp_config(self, kern, True)).items()}
                                  for kern in self.kernels}
        d["exploration_gp_config"] = {k: _jsonable(v) for k, v in
                                      asdict(_gp_config(self, self.exploration_kernel)).items()}
        d["planner_configs"] = {s: {k: _jsonable(v) for k, v in asdict(_planner_config(self, s)).items()}
                                for s in self.strategies}
        return _jsonable(d)

    def digest(self) -> str:
        """Hash of the configuration; scene files of another config are not resumed."""
        return hashlib.sha1(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()[:16]


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _gp_config(config: BenchmarkConfig, kernel: str, camera: bool = False):
    from scenex_drake.core.gp import GpConfig

    return GpConfig(**{**(config.camera_gp if camera else config.gp), "kernel": kernel})


def _planner_config(config: BenchmarkConfig, strategy: str):
    from scenex_drake.core.planners import PlannerConfig

    return PlannerConfig(**{**config.planner, "strategy": strategy})


def _make_gp(shape, config: BenchmarkConfig, kernel: str, grid, rng, camera: bool = False):
    from scenex_drake.core.gp import GridGP, targets_from_probabilities

    gp_config = _gp_config(config, kernel, camera)
    gp = GridGP(shape, gp_config)
    return GpTracker(gp, grid, rng, lambda p: targets_from_probabilities(p, gp_config),
                     0.0 if camera else config.exploration.gp_min_var)


def _rng(config: BenchmarkConfig, index: int, *keys: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(config.seed), int(index), *keys]))


def run_scene(config: BenchmarkConfig, index: int, truth=None, name: str = "") -> dict:
    """All measurements of one scene, as a JSON-ready dict."""
    from scenex_drake.core.planners import make_planner

    t_start = time.perf_counter()
    scene = make_scene(np.random.SeedSequence([int(config.seed), int(index), 0]), config.scene, truth, name)
    truth = scene.truth
    grid = scene.camera_grid
    unknown = grid.unknown_mask()
    out = {
        "index": index,
        "name": name or f"synthetic_{index:04d}",
        "shape": list(truth.shape),
        "occupied_fraction": float(truth.mean()),
        "camera_known_fraction": float(grid.known_mask().mean()),
        "camera": {"og_auc": auc(grid.prob(), truth),
                   "og_roc_tpr": roc_on_grid(grid.prob(), truth, FPR_GRID).tolist(),
                   "gp_auc": {}, "gp_auc_unknown": {}, "gp_roc_tpr": {}},
        "strategies": {},
    }
    cam = out["camera"]
    for kernel in config.kernels:
        tracker = _make_gp(truth.shape, config, kernel, grid, _rng(config, index, 1, KERNELS.index(kernel)), True)
        prob = gp_map_probability(tracker.predict()[2].reshape(truth.shape), grid, config.exploration.gp_map)
        cam["gp_auc"][kernel] = auc(prob, truth)
        cam["gp_auc_unknown"][kernel] = auc(prob, truth, unknown)
        cam["gp_roc_tpr"][kernel] = roc_on_grid(prob, truth, FPR_GRID).tolist()
    # the exploration GP is fitted once; every strategy starts from a copy of it
    base = _make_gp(truth.shape, config, config.exploration_kernel, grid,
                    _rng(config, index, 3, KERNELS.index(config.exploration_kernel)))
    for strategy in config.strategies:
        planner = make_planner(_planner_config(config, strategy))
        tracker = copy.deepcopy(base)
        res = explore(truth, grid, planner, tracker, config.exploration,
                      _rng(config, index, 2, STRATEGIES.index(strategy)))
        out["strategies"][strategy] = {
            "measurements": res.measurements.tolist(),
            "og_auc": res.og_auc.tolist(),
            "gp_auc": res.gp_auc.tolist(),
            "n_measurements": res.n_measurements,
            "n_plans": res.n_plans,
            "n_contacts": res.n_contacts,
            "stop_reason": res.stop_reason,
            "unknown_left": res.unknown_left,
            "plan_s": res.plan_s.tolist(),
            "gp_s": res.gp_s.tolist(),
        }
    out["seconds"] = time.perf_counter() - t_start
    return out


def scene_path(out_dir: Path, index: int) -> Path:
    return Path(out_dir) / "scenes" / f"scene_{index:04d}.json"


def write_scene(out_dir: Path, config_digest: str, result: dict) -> None:
    """Write one scene's results atomically (a half-written file never looks done)."""
    path = scene_path(out_dir, result["index"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(jsonio.dumps({"config_digest": config_digest, **result}))
    tmp.replace(path)


def done_scenes(out_dir: Path, config_digest: str) -> dict[int, dict]:
    """Scenes already finished in ``out_dir`` by a run of the same configuration.

    Raises:
        ScenexError: a scene file that is unreadable or from another config.
    """
    done = {}
    folder = Path(out_dir) / "scenes"
    if not folder.is_dir():
        return done
    for path in sorted(folder.glob("scene_*.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            raise ScenexError(f"scene result {str(path)!r} is unreadable; delete it to recompute that scene") from None
        if data.get("config_digest") != config_digest:
            raise ScenexError(f"scene result {str(path)!r} was made with different settings; "
                              "use a new --out folder or run without --resume")
        done[int(data["index"])] = data
    return done


def _stats(curves: list) -> tuple[list, list]:
    a = np.asarray(curves, dtype=float)
    return np.nanmean(a, axis=0).tolist(), np.nanvar(a, axis=0).tolist()


def aggregate(config: BenchmarkConfig, scenes: list[dict], wall_s: float | None = None) -> dict:
    """``results.json``: camera-only AUCs, kernel ROC, mean/var AUC curves per strategy."""
    scenes = sorted(scenes, key=lambda s: s["index"])
    og = np.array([s["camera"]["og_auc"] for s in scenes], dtype=float)  # null (NaN) -> nan
    res = {
        "n_scenes": len(scenes),
        "camera_only": {
            "og_auc": {"mean": float(np.nanmean(og)), "std": float(np.nanstd(og))},
            "gp_auc": {},
            "paper": {"og_auc": PAPER_OG_AUC, "gp_auc": PAPER_GP_AUC},
            "og_roc": {"fpr": FPR_GRID.tolist(),
                       "tpr": np.nanmean(np.array([s["camera"]["og_roc_tpr"] for s in scenes], dtype=float),
                                          axis=0).tolist()},
        },
        "kernels": {},
        "strategies": {},
        "config": config.as_dict(),
    }
    for kernel in config.kernels:
        a = np.array([s["camera"]["gp_auc"][kernel] for s in scenes], dtype=float)
        au = np.array([s["camera"]["gp_auc_unknown"][kernel] for s in scenes], dtype=float)
        res["kernels"][kernel] = {
            "auc": float(np.nanmean(a)), "auc_std": float(np.nanstd(a)),
            # NaN (null in results.json) when no scene had both classes among its unknown cells
            "auc_unknown_cells": float(np.nanmean(au)) if np.isfinite(au).any() else float("nan"),
            "roc": {"fpr": FPR_GRID.tolist(),
                    "tpr": np.nanmean(np.array([s["camera"]["gp_roc_tpr"][kernel] for s in scenes], dtype=float),
                                       axis=0).tolist()},
        }
    ek = config.exploration_kernel
    if ek in res["kernels"]:
        k = res["kernels"][ek]
        res["camera_only"]["gp_auc"] = {"mean": k["auc"], "std": k["auc_std"], "kernel": ek}
    for strategy in config.strategies:
        runs = [s["strategies"][strategy] for s in scenes]
        og_mean, og_var = _stats([r["og_auc"] for r in runs])
        gp_mean, gp_var = _stats([r["gp_auc"] for r in runs])
        plan = np.sum([r["plan_s"] for r in runs], axis=0)
        gps = np.sum([r["gp_s"] for r in runs], axis=0)
        marks = np.asarray(runs[0]["measurements"])
        # measurements actually made in each interval, summed over scenes
        made = np.sum([np.diff(np.minimum(marks, r["n_measurements"])) for r in runs], axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            per = np.where(made > 0, (plan + gps) / np.maximum(made, 1), np.nan)
        res["strategies"][strategy] = {
            "label": strategy_label(strategy),
            "measurements": runs[0]["measurements"],
            "og_auc_mean": og_mean, "og_auc_var": og_var,
            "gp_auc_mean": gp_mean, "gp_auc_var": gp_var,
            "n_measurements_mean": float(np.mean([r["n_measurements"] for r in runs])),
            "n_plans_mean": float(np.mean([r["n_plans"] for r in runs])),
            "stop_reasons": {k: sum(r["stop_reason"] == k for r in runs)
                             for k in ("explored", "unreachable", "budget")},
            "unknown_left_mean": float(np.mean([r["unknown_left"] for r in runs])),
            "predict_plan_s_per_measurement": [None if not np.isfinite(x) else float(x) for x in per],
            # first checkpoint at which each scene's curve (and the mean curve) reaches 0.90 / 0.95 / 0.97
            "measurements_to_gp_auc": crossings(marks, [r["gp_auc"] for r in runs], AUC_THRESHOLDS),
            "measurements_to_og_auc": crossings(marks, [r["og_auc"] for r in runs], AUC_THRESHOLDS),
        }
    res["timing"] = {"scene_seconds_mean": float(np.mean([s["seconds"] for s in scenes])) if scenes else None,
                     "wall_seconds": wall_s}
    return res


def with_budget(config: BenchmarkConfig, budget: int, record_every: int | None = None) -> BenchmarkConfig:
    ex = replace(config.exploration, budget=int(budget),
                 record_every=int(record_every or config.exploration.record_every))
    return replace(config, exploration=ex)
