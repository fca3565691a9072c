"""Where the external joint torques place a contact: tau = J^T f explained at the fingertip."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from scenex_drake.planning.torque_contact import (
    LOCATE_DISTANCE,
    LOCATE_MIN_FORCE,
    locate_from_torques,
    tip_force_from_torques,
)
from scenex_drake.sim.params import fingertip_ik
from scenex_drake.sim.scenario import Scenario
from scenex_drake.sim.station import make_arm_plant


@pytest.fixture(scope="module")
def arm():
    scenario = Scenario()
    ik = fingertip_ik(make_arm_plant(scenario), scenario)
    ok, qs, reason = ik.solve_chain(np.array(scenario.robot.iiwa_q0), [(np.array([0.55, 0.20, 0.77]), 0.0)])
    assert ok, reason
    q = qs[-1]
    ik.plant.SetPositions(ik.context, ik._full_q(q))
    W = ik.plant.world_frame()
    J = ik.plant.CalcJacobianTranslationalVelocity(ik.context, JacobianWrtVariable.kV, ik.frame_F, np.zeros(3),
                                                   W, W)[:, ik.arm_index]
    return ik, q, J


def test_a_force_at_the_fingertip_places_the_obstacle_against_it(arm):
    ik, q, J = arm
    tip = ik.fingertip_pose(q).translation()
    # the box pushes the finger toward -y (and a little up): it is on +y, 2 cm out
    placed = locate_from_torques(ik, q, J.T @ np.array([0.0, -2.0, 1.0]))
    assert placed.placed()
    assert placed.force_h == pytest.approx(2.0, rel=1e-6)
    np.testing.assert_allclose(placed.n_WC, [0.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(placed.p_WC, tip + [0.0, LOCATE_DISTANCE, 0.0], atol=1e-9)


def test_a_horizontal_force_within_the_noise_places_nothing(arm):
    ik, q, J = arm
    weak = locate_from_torques(ik, q, J.T @ np.array([0.03, 0.03, 1.4]))  # the bounce sample at 2 ms
    assert not weak.placed() and weak.force_h == 0.0
    # a corner meeting a box in a turn pushes back with about 0.3 N: placed
    corner = locate_from_torques(ik, q, J.T @ np.array([-0.28, 0.1, 0.05]))
    assert corner.placed() and corner.force_h == pytest.approx(np.hypot(0.28, 0.1), rel=1e-6)
    assert LOCATE_MIN_FORCE == pytest.approx(0.25)
    # the noise floor behind the threshold: 0.05 N m per joint gives a median horizontal tip force
    # well under it
    rng = np.random.default_rng(0)
    f_h = [np.linalg.norm(tip_force_from_torques(ik, q, rng.normal(0.0, 0.05, 7))[0][:2]) for _ in range(400)]
    assert np.median(f_h) < 0.6 * LOCATE_MIN_FORCE


def test_torques_a_fingertip_force_cannot_explain_place_nothing(arm):
    ik, q, _ = arm
    assert not locate_from_torques(ik, q, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0])).placed()  # wrist twist
    assert not locate_from_torques(ik, q, np.zeros(7)).placed()
    assert not locate_from_torques(ik, q, np.ones(3)).placed()  # not one torque per joint
