"""ROC / AUC against scikit-learn, with ties."""

import numpy as np
import pytest
from sklearn.metrics import roc_auc_score
from sklearn.metrics import roc_curve as sk_roc_curve

from scenex_drake.core.metrics import auc, roc_curve, roc_on_grid
from scenex_drake.errors import ScenexError


@pytest.mark.parametrize("seed", range(5))
def test_auc_matches_sklearn_with_ties(seed):
    rng = np.random.default_rng(seed)
    truth = rng.random((40, 50)) < rng.uniform(0.1, 0.6)
    # coarse scores give many ties, some correlated with the labels
    prob = np.round(np.clip(0.3 * truth + rng.random(truth.shape), 0, 1), 1)
    assert abs(auc(prob, truth) - roc_auc_score(truth.ravel(), prob.ravel())) <= 1e-12
    fpr, tpr, thr = roc_curve(prob, truth)
    sk_fpr, sk_tpr, sk_thr = sk_roc_curve(truth.ravel(), prob.ravel(), drop_intermediate=False)
    np.testing.assert_allclose(fpr, sk_fpr, atol=1e-12)
    np.testing.assert_allclose(tpr, sk_tpr, atol=1e-12)
    np.testing.assert_array_equal(thr[1:], sk_thr[1:])


def test_auc_known_values_and_mask():
    truth = np.array([[True, False], [True, False]])
    assert auc(np.array([[0.9, 0.1], [0.8, 0.2]]), truth) == 1.0
    assert auc(np.array([[0.1, 0.9], [0.2, 0.8]]), truth) == 0.0
    assert auc(np.full((2, 2), 0.5), truth) == 0.5
    # positives {0.6, 0.1} vs negatives {0.7, 0.5}: 1 of 4 pairs ordered right
    prob = np.array([[0.6, 0.7], [0.1, 0.5]])
    assert auc(prob, truth) == pytest.approx(0.25)
    mask = np.array([[True, True], [False, True]])
    assert auc(prob, truth, mask) == pytest.approx(0.5)  # 0.6 vs {0.7, 0.5}
    assert np.isnan(auc(prob, np.zeros((2, 2), bool)))


def test_roc_on_grid_interpolates():
    truth = np.array([True, True, False, False])
    prob = np.array([0.9, 0.4, 0.6, 0.1])
    np.testing.assert_allclose(roc_on_grid(prob, truth, [0.0, 0.5, 1.0]), [0.5, 1.0, 1.0])


def test_first_crossing_and_crossings_on_a_hand_made_curve():
    from scenex_drake.core.metrics import crossings, first_crossing

    marks = [0, 10, 20, 30, 40]
    a = [0.88, 0.91, 0.96, 0.95, 0.98]   # dips after crossing 0.95: the first crossing counts
    b = [0.85, 0.89, 0.90, 0.94, 0.94]   # never reaches 0.95
    c = [0.80, np.nan, 0.97, 0.97, 0.97]  # NaN never counts as reached
    assert first_crossing(marks, a, 0.95) == 20
    assert first_crossing(marks, b, 0.95) is None
    assert first_crossing(marks, c, 0.90) == 20
    assert first_crossing(marks, a, 0.88) == 0
    with pytest.raises(ScenexError, match="curve"):
        first_crossing(marks, a[:3], 0.9)
    out = crossings(marks, [a, b, c], (0.90, 0.95, 0.97))
    assert set(out) == {"0.90", "0.95", "0.97"}
    assert out["0.90"]["per_scene"] == [10, 20, 20]
    assert out["0.90"]["mean"] == pytest.approx(50 / 3) and out["0.90"]["count"] == 3
    assert out["0.95"]["per_scene"] == [20, None, 20]
    assert out["0.95"]["mean"] == 20.0 and out["0.95"]["count"] == 2
    assert out["0.97"]["per_scene"] == [40, None, 20] and out["0.97"]["mean"] == 30.0
    # the mean curve (NaN ignored): 0.8433, 0.90, 0.9433, 0.9533, 0.9633
    assert out["0.90"]["mean_curve"] == 10
    assert out["0.95"]["mean_curve"] == 30
    # interpolated: 0.9433 at 20, 0.9533 at 30, so 0.95 two thirds of the way
    assert out["0.95"]["mean_curve_interp"] == pytest.approx(20 + 10 * (0.95 - 2.83 / 3) / (2.86 / 3 - 2.83 / 3))
    assert out["0.97"]["mean_curve"] is None
    empty = crossings(marks, [b], (0.99,))["0.99"]
    assert empty == {"per_scene": [None], "mean": None, "count": 0, "mean_curve": None, "mean_curve_interp": None}


def test_interpolated_crossing_lies_between_the_checkpoints():
    from scenex_drake.core.metrics import interpolated_crossing

    marks = [0, 20, 40, 60]
    curve = [0.80, 0.90, 0.98, 0.99]
    # 0.95 lies 5/8 of the way from 0.90 (at 20) to 0.98 (at 40): 20 + 12.5
    assert interpolated_crossing(marks, curve, 0.95) == pytest.approx(32.5)
    assert interpolated_crossing(marks, curve, 0.90) == pytest.approx(20.0)
    assert interpolated_crossing(marks, curve, 0.70) == 0.0
    assert interpolated_crossing(marks, curve, 0.995) is None
