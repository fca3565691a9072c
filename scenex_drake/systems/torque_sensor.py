"""JointTorqueSensor: the arm's external joint torques as a joint-torque sensor reads them."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from scenex_drake.errors import ScenexError


class JointTorqueSensor(LeafSystem):
    """Samples the external joint torques of the arm with sensor noise.

    What the LBR iiwa's driver reports as ``torque_external`` (measured minus
    modelled joint torque) is, in simulation, the generalized contact forces
    the plant applies at the arm's joints: contact anywhere on the arm or the
    hand shows up in it, wherever it is. Seeded Gaussian noise per joint
    stands for the sensor and model errors; a detector calibrates a noise
    profile on it at start-up, like the pads'.

    Input ports:
        generalized_contact_forces: BasicVector(n), the plant's generalized
            contact forces at the arm's joints (N m).

    Output ports:
        torque_external: BasicVector(n), the sampled external torques (N m).
        sample_index: BasicVector(1), k of the sample held (time k * period).
    """

    def __init__(self, n: int = 7, period: float = 0.005, noise_std: float = 0.05, seed: int = 0):
        """
        Args:
            n: number of joints.
            period: sampling period (s).
            noise_std: noise per joint (N m); 0 = noise-free.
            seed: sample k's noise is drawn from ``default_rng((seed, k))``.
        """
        super().__init__()
        if not period > 0:
            raise ScenexError(f"torque sensor period must be positive seconds, got {period!r}")
        if not noise_std >= 0:
            raise ScenexError(f"torque sensor noise_std must be >= 0 N m, got {noise_std!r}")
        self.set_name("joint_torque_sensor")
        self._n, self._period, self._noise, self._seed = int(n), float(period), float(noise_std), int(seed)
        self._tau_in = self.DeclareVectorInputPort("generalized_contact_forces", self._n)
        self._tau = self.DeclareDiscreteState(self._n)
        self._index = self.DeclareDiscreteState([-1.0])
        self.DeclareStateOutputPort("torque_external", self._tau)
        self.DeclareStateOutputPort("sample_index", self._index)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)

    def _sample(self, context, discrete_state):
        k = int(round(context.get_time() / self._period))
        tau = np.asarray(self._tau_in.Eval(context), dtype=float).copy()
        if self._noise > 0:
            tau += np.random.default_rng((self._seed, k, 1)).normal(0.0, self._noise, self._n)
        discrete_state.set_value(self._tau, tau)
        discrete_state.set_value(self._index, [float(k)])
