"""Pooling several benchmark runs (e.g. one ``scenex benchmark --seed S`` per seed) into one comparison.

A single 20-scene seed swings a strategy's touches to an AUC level by tens
of per cent, so a claim such as "``ig`` reaches GP AUC 0.95 with 15 % fewer
touches than U3" needs many seeds. This module reads the per-scene files a
benchmark writes (``OUT/scenes/scene_NNNN.json``) from several output
folders and computes, for each strategy against a reference:

* the pooled mean curve (every scene weighs the same) and its interpolated
  crossing of each threshold (``core.metrics.interpolated_crossing``), as
  the benchmark reports for one folder;
* the same per folder, and the spread of the per-folder "fewer touches"
  figures (mean, standard deviation, standard error over folders);
* per scene, the AUC averaged over the checkpoints (the area under the
  curve up to the budget): paired differences to the reference, their mean
  and standard error, and how many scenes the strategy is ahead on;
* the largest lag behind the reference at any checkpoint, in standard
  errors of the paired difference there.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenex_drake.core.metrics import interpolated_crossing
from scenex_drake.errors import ScenexError


@dataclass(frozen=True)
class PooledCurves:
    """Per-scene AUC curves of every strategy, over folders.

    Attributes:
        measurements: the checkpoints, shared by every scene.
        curves: strategy -> float (scenes, checkpoints), NaN-free.
        folder: int (scenes,), index of the folder each scene came from.
        folders: the folders, in the order given.
    """

    measurements: np.ndarray
    curves: dict
    folder: np.ndarray
    folders: tuple


def load_scene_curves(folders, strategies, key: str = "gp_auc") -> PooledCurves:
    """Reads ``key`` curves ("gp_auc" or "og_auc") of ``strategies`` from every ``FOLDER/scenes/*.json``.

    A scene enters only when it has all the strategies; every scene must share
    the checkpoints of the first (same ``--budget`` and ``--record-every``).
    """
    if key not in ("gp_auc", "og_auc"):
        raise ScenexError(f"key must be gp_auc or og_auc, got {key!r}")
    strategies = tuple(strategies)
    measurements, per, idx = None, {s: [] for s in strategies}, []
    for i, folder in enumerate(map(Path, folders)):
        files = sorted((folder / "scenes").glob("scene_*.json"))
        if not files:
            raise ScenexError(f"{folder}: no scenes/scene_*.json (not a `scenex benchmark` output folder?)")
        for f in files:
            try:
                scene = json.loads(f.read_text())
                runs = scene["strategies"]
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise ScenexError(f"{f}: not a benchmark scene file ({e})") from None
            if not all(s in runs for s in strategies):
                continue
            m = np.asarray(runs[strategies[0]]["measurements"], float)
            if measurements is None:
                measurements = m
            for s in strategies:
                ms = np.asarray(runs[s]["measurements"], float)
                if ms.shape != measurements.shape or not np.array_equal(ms, measurements):
                    raise ScenexError(f"{f}: strategy {s} has other checkpoints than {files[0]} "
                                      "(pool runs made with the same --budget and --record-every)")
                per[s].append(np.asarray(runs[s][key], float))
            idx.append(i)
    if not idx:
        raise ScenexError(f"no scene in {', '.join(map(str, folders))} has all of {', '.join(strategies)}")
    curves = {s: np.vstack(v) for s, v in per.items()}
    for s, c in curves.items():
        if not np.all(np.isfinite(c)):
            raise ScenexError(f"strategy {s}: a scene's {key} curve has a non-finite value")
    return PooledCurves(measurements, curves, np.asarray(idx), tuple(map(str, folders)))


def fewer_touches(strategy: float | None, reference: float | None) -> float | None:
    """Per cent fewer touches than the reference (negative: more); None if either never got there."""
    if strategy is None or reference is None or reference <= 0:
        return None
    return 100.0 * (1.0 - strategy / reference)


def compare(pc: PooledCurves, strategy: str, reference: str, thresholds=(0.90, 0.95, 0.97)) -> dict:
    """``strategy`` against ``reference`` over the pooled scenes (module docstring).

    Returns:
        ``{"n_scenes", "n_folders", "crossing": {thr: {"strategy", "reference",
        "fewer_pct", "per_folder_fewer_pct": [...], "folder_mean", "folder_std",
        "folder_se"}}, "mean_auc_diff", "mean_auc_diff_se", "scenes_ahead",
        "worst_lag_se", "worst_lag_at"}``; thresholds keyed with two decimals.
    """
    for s in (strategy, reference):
        if s not in pc.curves:
            raise ScenexError(f"strategy {s!r} is not among the pooled ones ({', '.join(pc.curves)})")
    a, b, m = pc.curves[strategy], pc.curves[reference], pc.measurements
    out = {"n_scenes": int(a.shape[0]), "n_folders": int(np.unique(pc.folder).size), "crossing": {}}
    for thr in thresholds:
        xa = interpolated_crossing(m, a.mean(axis=0), thr)
        xb = interpolated_crossing(m, b.mean(axis=0), thr)
        per = []
        for f in range(len(pc.folders)):
            sel = pc.folder == f
            per.append(fewer_touches(interpolated_crossing(m, a[sel].mean(axis=0), thr),
                                     interpolated_crossing(m, b[sel].mean(axis=0), thr)) if sel.any() else None)
        got = np.array([p for p in per if p is not None], float)
        out["crossing"][f"{thr:.2f}"] = {
            "strategy": xa, "reference": xb, "fewer_pct": fewer_touches(xa, xb), "per_folder_fewer_pct": per,
            "folder_mean": float(got.mean()) if got.size else None,
            "folder_std": float(got.std(ddof=1)) if got.size > 1 else None,
            "folder_se": float(got.std(ddof=1) / np.sqrt(got.size)) if got.size > 1 else None}
    d = a.mean(axis=1) - b.mean(axis=1)
    n = d.size
    out["mean_auc_diff"] = float(d.mean())
    out["mean_auc_diff_se"] = float(d.std(ddof=1) / np.sqrt(n)) if n > 1 else None
    out["scenes_ahead"] = int((d > 0).sum())
    diff = a - b
    se = diff.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(m.size)
    z = np.where(se > 0, diff.mean(axis=0) / np.where(se > 0, se, 1.0), 0.0)
    k = int(np.argmin(z))
    out["worst_lag_se"] = float(-z[k]) if z[k] < 0 else 0.0
    out["worst_lag_at"] = int(m[k])
    return out


def markdown(pc: PooledCurves, results: dict, reference: str) -> str:
    """A markdown report of :func:`compare` results (strategy -> result) against ``reference``."""
    lines = [f"{len(pc.folder)} scenes from {len(pc.folders)} folders; reference {reference}.", ""]
    thr = list(next(iter(results.values()))["crossing"]) if results else []
    lines.append("| strategy | " + " | ".join(f"touches to {t} (fewer than {reference})" for t in thr)
                 + " | per-folder fewer at each, mean ± SE | mean AUC diff (×1e-3) | scenes ahead | worst lag |")
    lines.append("|---|" + "---|" * (len(thr) + 4))

    def num(x, fmt="{:.0f}"):
        return "never" if x is None else fmt.format(x)
    for s, r in results.items():
        cells = [f"{num(c['strategy'])} vs {num(c['reference'])} ({num(c['fewer_pct'], '{:+.1f}')} %)"
                 for c in r["crossing"].values()]
        spread = " / ".join("–" if c["folder_se"] is None else f"{c['folder_mean']:.1f} ± {c['folder_se']:.1f}"
                            for c in r["crossing"].values())
        se = "" if r["mean_auc_diff_se"] is None else f" ± {1e3 * r['mean_auc_diff_se']:.1f}"
        lag = "never behind" if r["worst_lag_se"] == 0 else f"{r['worst_lag_se']:.1f} SE at {r['worst_lag_at']}"
        lines.append(f"| {s} | " + " | ".join(cells) + f" | {spread} | {1e3 * r['mean_auc_diff']:+.1f}{se} | "
                     f"{r['scenes_ahead']}/{r['n_scenes']} | {lag} |")
    lines += ["", "Per folder, per cent fewer touches than the reference at each threshold:", "",
              "| folder | " + " | ".join(thr) + " |", "|---|" + "---:|" * len(thr)]
    for s, r in results.items():
        for i, folder in enumerate(pc.folders):
            vals = [r["crossing"][t]["per_folder_fewer_pct"][i] for t in thr]
            lines.append(f"| {s}: {folder} | " + " | ".join(num(v, "{:+.1f}") for v in vals) + " |")
    return "\n".join(lines) + "\n"


def plot(pc: PooledCurves, path, key_label: str = "GP-map AUC") -> None:
    """The pooled mean curve of every strategy with a band of one standard error over scenes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    m = pc.measurements
    for name, c in pc.curves.items():
        mean, se = c.mean(axis=0), c.std(axis=0, ddof=1) / np.sqrt(c.shape[0]) if c.shape[0] > 1 else 0 * m
        ax.plot(m, mean, label=f"{name} ({c.shape[0]} scenes)")
        ax.fill_between(m, mean - se, mean + se, alpha=0.25)
    ax.set_xlabel("haptic measurements")
    ax.set_ylabel(f"{key_label}, mean over scenes")
    ax.set_title(f"{len(pc.folder)} scenes from {len(pc.folders)} benchmark folders (band: 1 SE)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
