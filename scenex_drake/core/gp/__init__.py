"""Gaussian-process prediction of an occupancy grid (Sec. VI "Map prediction", Eqs. 4-7).

The GP regresses state labels ``y`` of known cells on their integer cell
coordinates (row, col) and predicts the latent mean (Eq. 4) and variance
(Eq. 5) of every cell of the grid; Eq. 7 squashes the mean through the
cumulative Gaussian. The prior mean is zero, so far from any training cell the
prediction falls back to P(occ) = 0.5.

Modules:

* ``config``: ``GpConfig`` (every option with its default), targets, Eq. 7.
* ``kernels``: the squared-exponential kernel (Eq. 6) and the neural-network kernel.
* ``estimator``: ``GridGP``, the exact / Kronecker / incremental predictor.
* ``learning``: log marginal likelihood and ML-II hyperparameter learning.
"""

from scenex_drake.core.gp.config import KERNELS, LEARNT, SQUASH, TARGETS, GpConfig, probit, targets_from_probabilities
from scenex_drake.core.gp.estimator import GridGP
from scenex_drake.core.gp.learning import learn_hyperparameters, log_marginal_likelihood

__all__ = ["KERNELS", "LEARNT", "SQUASH", "TARGETS", "GpConfig", "GridGP", "learn_hyperparameters",
           "log_marginal_likelihood", "probit", "targets_from_probabilities"]
