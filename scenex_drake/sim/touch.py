"""Wires the touch systems (TactileArray -> ContactDetector) onto a station."""

from __future__ import annotations

from pydrake.systems.framework import DiagramBuilder

from scenex_drake.core.haptic import HapticConfig
from scenex_drake.sim import models as M
from scenex_drake.sim.scenario import TouchConfig
from scenex_drake.systems.contact_detector import ContactDetector
from scenex_drake.systems.tactile_array import TactileArray, finger_pads


def haptic_config(touch: TouchConfig) -> HapticConfig:
    """The haptic model choices a TouchConfig sets (the rest keep defaults)."""
    return HapticConfig(quantile=touch.phi_quantile)


def add_touch(builder: DiagramBuilder, station, touch: TouchConfig | None = None,
              finger: str = M.EXPLORING_FINGER, haptic: HapticConfig | None = None):
    """Adds a TactileArray and a ContactDetector for ``finger``'s two pads.

    Args:
        builder: the builder that already holds ``station.diagram``.
        station: a ``scenex_drake.sim.station.Station`` (its ``contact_results``
            and ``body_poses`` outputs are connected).
        touch: sampling rate, noise, calibration frames, phi quantile, seed
            (default ``TouchConfig()``).
        finger: the exploring finger (``f3`` in ``models/sdh2_hand.sdf``).
        haptic: full haptic model choices; default from ``touch``.

    Returns:
        (tactile_array, contact_detector), both added to ``builder``.
    """
    touch = touch or TouchConfig()
    period = 1.0 / float(touch.sample_rate)
    pads = finger_pads(finger)
    tactile = builder.AddSystem(TactileArray(
        station.plant, station.scene_graph.model_inspector(), pads, period=period,
        noise_std=touch.noise_std, seed=touch.seed))
    builder.Connect(station.diagram.GetOutputPort("contact_results"), tactile.GetInputPort("contact_results"))
    builder.Connect(station.diagram.GetOutputPort("body_poses"), tactile.GetInputPort("body_poses"))
    detector = builder.AddSystem(ContactDetector(
        {p.name: p.rows * p.cols for p in pads}, period=period, n_calibration=touch.calibration_frames,
        config=haptic or haptic_config(touch)))
    for p in pads:
        builder.Connect(tactile.GetOutputPort(f"{p.name}_pressure"), detector.GetInputPort(f"{p.name}_pressure"))
    return tactile, detector


def sweep_trajectory(arm_plant, q_start, p_start, p_end, t_start: float, speed: float,
                     step: float = 0.01, frame: str = M.FINGERTIP_FRAME):
    """Joint-space trajectory that sweeps the fingertip along a straight line.

    Keeps the fingertip orientation it has at ``q_start``; one global IK
    (pydrake ``InverseKinematics``, quadratic cost to the previous solution)
    every ``step`` metres, joint positions linear in between. Holds
    ``q(p_start)`` until ``t_start``, then moves at ``speed``.

    Args:
        arm_plant: the 7-dof controller plant (``Station.arm_plant``).
        q_start: (7,) joint angles fixing the fingertip orientation (rad).
        p_start, p_end: (3,) fingertip positions in W (m).
        t_start: start of the sweep (s). speed: fingertip speed (m/s).

    Returns:
        (PiecewisePolynomial of the (7,) iiwa_position command, q at p_start).
    """
    import numpy as np
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve
    from pydrake.trajectories import PiecewisePolynomial

    from scenex_drake.errors import ScenexError

    ctx = arm_plant.CreateDefaultContext()
    arm_plant.SetPositions(ctx, np.asarray(q_start, float))
    F = arm_plant.GetFrameByName(frame)
    R_WF = F.CalcPoseInWorld(ctx).rotation()

    def solve(p, q_guess):
        ik = InverseKinematics(arm_plant)
        ik.AddPositionConstraint(F, [0, 0, 0], arm_plant.world_frame(), p - 1e-4, p + 1e-4)
        ik.AddOrientationConstraint(F, RotationMatrix(), arm_plant.world_frame(), R_WF, 1e-3)
        prog, q = ik.get_mutable_prog(), ik.q()
        prog.AddQuadraticErrorCost(np.eye(q.size), q_guess, q)
        prog.SetInitialGuess(q, q_guess)
        result = Solve(prog)
        if not result.is_success():
            raise ScenexError(f"sweep: no IK solution for the fingertip at {np.round(p, 4).tolist()}")
        return result.GetSolution(q)

    p0, p1 = np.asarray(p_start, float), np.asarray(p_end, float)
    length = float(np.linalg.norm(p1 - p0))
    n = max(1, int(np.ceil(length / step)))
    qs = [solve(p0, np.asarray(q_start, float))]
    for s in np.linspace(0.0, 1.0, n + 1)[1:]:
        qs.append(solve(p0 + s * (p1 - p0), qs[-1]))
    times = [0.0] + [t_start + s * length / speed for s in np.linspace(0.0, 1.0, n + 1)]
    return PiecewisePolynomial.FirstOrderHold(times, np.column_stack([qs[0]] + qs)), qs[0]
