"""ROC curve and area under it (AUC) of a probability map against ground truth.

Sec. VIII-A-1 treats map estimation as binary classification of cells into
occupied / empty; the ROC is swept over every threshold on P(occ) and the AUC
is its area (trapezoids, tied scores forming one step -- the same numbers as
scikit-learn's ``roc_curve`` / ``roc_auc_score``).
"""

from __future__ import annotations

import numpy as np

from scenex_drake.errors import ScenexError


def _flatten(prob, truth, mask):
    prob = np.asarray(prob, dtype=float)
    truth = np.asarray(truth, dtype=bool)
    if prob.shape != truth.shape:
        raise ScenexError(f"probability map shape {prob.shape} does not match ground truth shape {truth.shape}")
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        return prob[mask], truth[mask]
    return prob.ravel(), truth.ravel()


def roc_curve(prob, truth, mask=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ROC of scores ``prob`` against labels ``truth`` (True = occupied = positive).

    Args:
        prob: scores, any shape (e.g. a map of P(occ)).
        truth: labels of the same shape.
        mask: optional bool array of the same shape; only those cells count.

    Returns:
        ``fpr``, ``tpr``, ``thresholds``: one point per distinct score, from
        the highest threshold down, preceded by the (0, 0) point at +inf.
        Both are NaN-filled when one class is absent.
    """
    p, y = _flatten(prob, truth, mask)
    order = np.argsort(-p, kind="mergesort")
    p, y = p[order], y[order]
    # last index of every run of equal scores: a threshold admits whole ties
    last = np.flatnonzero(np.r_[p[1:] != p[:-1], True])
    tps = np.cumsum(y)[last]
    fps = (last + 1) - tps
    n_pos, n_neg = int(y.sum()), int(y.size - y.sum())
    tps = np.r_[0, tps].astype(float)
    fps = np.r_[0, fps].astype(float)
    thresholds = np.r_[np.inf, p[last]]
    tpr = tps / n_pos if n_pos else np.full_like(tps, np.nan)
    fpr = fps / n_neg if n_neg else np.full_like(fps, np.nan)
    return fpr, tpr, thresholds


def auc(prob, truth, mask=None) -> float:
    """Area under the ROC curve; NaN when only one class is present."""
    fpr, tpr, _ = roc_curve(prob, truth, mask)
    if np.isnan(fpr[-1]) or np.isnan(tpr[-1]):
        return float("nan")
    return float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1])) * 0.5)


def roc_on_grid(prob, truth, fpr_grid, mask=None) -> np.ndarray:
    """TPR of the ROC interpolated at ``fpr_grid`` (to average ROC curves over scenes)."""
    fpr, tpr, _ = roc_curve(prob, truth, mask)
    if np.isnan(fpr[-1]) or np.isnan(tpr[-1]):
        return np.full(np.shape(fpr_grid), np.nan)
    return np.interp(fpr_grid, fpr, tpr)


def first_crossing(measurements, curve, threshold: float) -> int | None:
    """The first checkpoint (a measurement count) at which ``curve`` reaches ``threshold``; None if it never does.

    Args:
        measurements: checkpoint measurement counts, increasing.
        curve: AUC at each checkpoint (NaN never counts as reached).
        threshold: the AUC level.
    """
    m = np.asarray(measurements)
    c = np.asarray(curve, dtype=float)
    if m.shape != c.shape:
        raise ScenexError(f"curve has {c.size} points but measurements has {m.size}")
    hit = np.flatnonzero(c >= threshold)
    return int(m[hit[0]]) if hit.size else None


def interpolated_crossing(measurements, curve, threshold: float) -> float | None:
    """Where ``curve`` first reaches ``threshold``, linearly interpolated between the two checkpoints around it.

    Resolves a crossing finer than the checkpoint step (two strategies that
    reach the level between the same two checkpoints are told apart).
    ``measurements[0]`` when the curve starts at or above it; None if it never
    gets there.
    """
    m = np.asarray(measurements, dtype=float)
    c = np.asarray(curve, dtype=float)
    if m.shape != c.shape:
        raise ScenexError(f"curve has {c.size} points but measurements has {m.size}")
    hit = np.flatnonzero(c >= threshold)
    if not hit.size:
        return None
    k = int(hit[0])
    if k == 0 or not np.isfinite(c[k - 1]):
        return float(m[k])
    return float(m[k - 1] + (threshold - c[k - 1]) / (c[k] - c[k - 1]) * (m[k] - m[k - 1]))


def crossings(measurements, curves, thresholds) -> dict:
    """Measurements needed to reach each AUC threshold, per run and summarised.

    Args:
        measurements: checkpoint measurement counts shared by every run.
        curves: one AUC curve per run (scene), each as long as ``measurements``.
        thresholds: AUC levels.

    Returns:
        ``{"0.95": {"per_scene": [int or None, ...], "mean": mean over the
        runs that reached it (None if none did), "count": how many did,
        "mean_curve": first crossing of the mean curve over runs (None if
        never), "mean_curve_interp": the same, interpolated between
        checkpoints (:func:`interpolated_crossing`)}, ...}``, keys formatted
        with two decimals.
    """
    curves = [np.asarray(c, dtype=float) for c in curves]
    mean_curve = np.nanmean(np.asarray(curves), axis=0) if curves else np.full(np.shape(measurements), np.nan)
    out = {}
    for thr in thresholds:
        per = [first_crossing(measurements, c, thr) for c in curves]
        got = [x for x in per if x is not None]
        out[f"{thr:.2f}"] = {"per_scene": per, "mean": float(np.mean(got)) if got else None, "count": len(got),
                             "mean_curve": first_crossing(measurements, mean_curve, thr),
                         "mean_curve_interp": interpolated_crossing(measurements, mean_curve, thr)}
    return out
