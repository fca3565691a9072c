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
