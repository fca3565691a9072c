"""Where the arm's external joint torques place a contact (the collision sensing's localisation).

The torques are explained as a force at the fingertip, tau = J_v^T f
(:func:`tip_force_from_torques`); the obstacle is put ``distance`` from the fingertip's
axis against the force's horizontal part. A force that leaves most of tau unexplained was not
at the fingertip, and a horizontal part below ``min_force`` points nowhere in particular. Either
gives no place. The floor is set by the sensor's noise alone (0.05 N m per joint): at a
finger-down pose it gives a horizontal tip force of median 0.08 N and 95th percentile 0.18 N,
and a sample that both passes the explained test and exceeds the floor 3.5 % of the time at
0.15 N, 1.3 % at 0.2 N, 0.3 % at 0.25 N (20 000 draws). A reflex stop reads 6 samples (the
stop and its 30 ms hold), so 0.25 N keeps a noise placement near 2 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: how far from the fingertip's axis (m) the obstacle is put: the finger's half-width (15 mm)
#: and a little
LOCATE_DISTANCE = 0.02
#: the least horizontal tip force (N) whose direction places a contact
LOCATE_MIN_FORCE = 0.25
#: the largest share of |tau| a tip force may leave unexplained and still place it
LOCATE_MAX_UNEXPLAINED = 0.5

_NAN3 = (math.nan,) * 3


def tip_force_from_torques(ik, q_arm, tau) -> tuple[np.ndarray, float]:
    """The force on the fingertip (world, N) that best explains the arm's external joint torques
    ``tau`` (N m), tau = J_v(q)^T f, with J_v the fingertip's translational Jacobian
    (``FingertipIk.jacobian``); and the share of |tau| it leaves unexplained (near 0: the contact
    is at the fingertip; near 1: elsewhere)."""
    J = ik.jacobian(q_arm)[3:]
    tau = np.asarray(tau, dtype=float)
    f, *_ = np.linalg.lstsq(J.T, tau, rcond=None)
    norm = float(np.linalg.norm(tau))
    return f, (float(np.linalg.norm(tau - J.T @ f)) / norm if norm > 0 else 1.0)


@dataclass(frozen=True)
class TorqueContact:
    """A contact placed by the joint torques.

    Attributes:
        p_WC: the obstacle's point (W, m), NaN when the torques place nothing.
        n_WC: the horizontal unit direction from the fingertip to it, NaN likewise.
        force_h: the horizontal tip force (N) that placed it; 0 when nothing was placed.
    """

    p_WC: tuple = _NAN3
    n_WC: tuple = _NAN3
    force_h: float = 0.0

    def placed(self) -> bool:
        return all(math.isfinite(v) for v in self.p_WC)


def locate_from_torques(ik, q, tau, distance: float = LOCATE_DISTANCE,
                        min_force: float = LOCATE_MIN_FORCE) -> TorqueContact:
    """The contact the external joint torques ``tau`` (N m) place with the arm at ``q``
    (``ik``: a FingertipIk); an empty TorqueContact when they place none."""
    if len(tau) != len(ik.arm_index):
        return TorqueContact()
    f, unexplained = tip_force_from_torques(ik, q, tau)
    f_h = np.array([f[0], f[1], 0.0])
    size = float(np.linalg.norm(f_h))
    if unexplained > LOCATE_MAX_UNEXPLAINED or size < max(min_force, 1e-6):
        return TorqueContact()
    p_WF = ik.fingertip_pose(np.clip(q, ik.q_lower_ik, ik.q_upper_ik)).translation()
    n = -f_h / size
    return TorqueContact(tuple(float(v) for v in p_WF + distance * n), tuple(float(v) for v in n), size)
