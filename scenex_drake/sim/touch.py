"""Wires the touch systems onto a station: the pads (TactileArray -> ContactDetector)
and collision sensing for the whole arm (JointTorqueSensor -> ContactDetector
on the external joint torques)."""

from __future__ import annotations

from pydrake.systems.framework import DiagramBuilder

from scenex_drake.core.haptic import HapticConfig
from scenex_drake.sim import models as M
from scenex_drake.sim.params import haptic_config
from scenex_drake.sim.scenario import TouchConfig
from scenex_drake.systems.contact_detector import ContactDetector
from scenex_drake.systems.tactile_array import TactileArray, finger_pads
from scenex_drake.systems.torque_sensor import JointTorqueSensor

#: the joint-torque sensor: sampling period (s) and noise per joint (N m); the
#: LBR iiwa reports its external torques at 1 kHz, with an error of the order
#: of 0.1-0.5 N m when its load model is right
TORQUE_PERIOD = 0.005
TORQUE_NOISE_STD = 0.05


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
        config=haptic or haptic_config(touch), min_consecutive=touch.consecutive_frames,
        pad_frames=tactile.pad_frames(), pad_grids=[p.grid for p in pads], indexed=True))
    for p in pads:
        builder.Connect(tactile.GetOutputPort(f"{p.name}_pressure"), detector.GetInputPort(f"{p.name}_pressure"))
    builder.Connect(tactile.GetOutputPort("sample_index"), detector.GetInputPort("sample_index"))
    builder.Connect(station.diagram.GetOutputPort("body_poses"), detector.GetInputPort("body_poses"))
    return tactile, detector


def add_collision_sensing(builder: DiagramBuilder, station, touch: TouchConfig | None = None,
                          period: float = TORQUE_PERIOD, noise_std: float = TORQUE_NOISE_STD):
    """Adds the arm's joint-torque sensor and a collision detector on it
    (a noise profile calibrated at start-up, the same outlier test as the pads).

    Returns:
        (joint_torque_sensor, collision_detector), both added to ``builder``.
    """
    touch = touch or TouchConfig()
    sensor = builder.AddSystem(JointTorqueSensor(7, period=period, noise_std=noise_std, seed=touch.seed))
    builder.Connect(station.diagram.GetOutputPort("iiwa_generalized_contact_forces"),
                    sensor.GetInputPort("generalized_contact_forces"))
    detector = builder.AddSystem(ContactDetector(
        {"torque_external": 7}, period=period, n_calibration=touch.calibration_frames,
        config=haptic_config(touch), min_consecutive=touch.consecutive_frames,
        name="collision_detector", port_suffix="", indexed=True, window=touch.collision_window))
    builder.Connect(sensor.GetOutputPort("torque_external"), detector.GetInputPort("torque_external"))
    builder.Connect(sensor.GetOutputPort("sample_index"), detector.GetInputPort("sample_index"))
    return sensor, detector


def sweep_trajectory(arm_plant, q_guess, p_start, p_end, t_start: float, speed: float,
                     step: float = 0.01, frame: str = M.FINGERTIP_FRAME, seed: int = 0):
    """Joint-space trajectory that sweeps the fingertip along a straight line.

    The finger points down (frame +z along -z_W) with its pads (frame +x)
    facing the direction of motion, as in the paper's exploration (Sec.
    VIII-B). One global IK (pydrake ``InverseKinematics``, quadratic cost to
    the previous solution) every ``step`` metres, joint positions linear in
    between. Holds ``q(p_start)`` until ``t_start``, then moves at ``speed``.
    The first IK is seeded with ``q_guess`` and, should it fail, with up to 20
    seeded random joint vectors within the limits.

    Args:
        arm_plant: the 7-dof controller plant (``Station.arm_plant``).
        q_guess: (7,) initial guess for the first IK (rad).
        p_start, p_end: (3,) fingertip positions in W (m), p_end != p_start.
        t_start: start of the sweep (s). speed: fingertip speed (m/s).
        step: IK spacing along the line (m). seed: seed of the random restarts.

    Returns:
        (PiecewisePolynomial of the (7,) iiwa_position command, q at p_start).
    """
    import numpy as np
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve
    from pydrake.trajectories import PiecewisePolynomial

    from scenex_drake.errors import ScenexError

    p0, p1 = np.asarray(p_start, float), np.asarray(p_end, float)
    d = p1 - p0
    d[2] = 0.0
    if np.linalg.norm(d) < 1e-9:
        raise ScenexError("sweep: p_end must differ from p_start horizontally")
    x_F = d / np.linalg.norm(d)
    z_F = np.array([0.0, 0.0, -1.0])
    R_WF = RotationMatrix(np.column_stack([x_F, np.cross(z_F, x_F), z_F]))
    F = arm_plant.GetFrameByName(frame)

    def solve(p, q_seed):
        ik = InverseKinematics(arm_plant)
        ik.AddPositionConstraint(F, [0, 0, 0], arm_plant.world_frame(), p - 1e-4, p + 1e-4)
        ik.AddOrientationConstraint(F, RotationMatrix(), arm_plant.world_frame(), R_WF, 1e-3)
        prog, q = ik.get_mutable_prog(), ik.q()
        prog.AddQuadraticErrorCost(np.eye(q.size), q_seed, q)
        prog.SetInitialGuess(q, q_seed)
        result = Solve(prog)
        return result.GetSolution(q) if result.is_success() else None

    rng = np.random.default_rng(seed)
    lo, hi = arm_plant.GetPositionLowerLimits(), arm_plant.GetPositionUpperLimits()
    seeds = [np.asarray(q_guess, float)] + [rng.uniform(0.8 * lo, 0.8 * hi) for _ in range(20)]
    q_first = next((q for q in (solve(p0, s) for s in seeds) if q is not None), None)
    if q_first is None:
        raise ScenexError(f"sweep: no IK solution for the fingertip at {np.round(p0, 4).tolist()}")
    length = float(np.linalg.norm(p1 - p0))
    n = max(1, int(np.ceil(length / step)))
    qs = [q_first]
    for s in np.linspace(0.0, 1.0, n + 1)[1:]:
        q = solve(p0 + s * (p1 - p0), qs[-1])
        if q is None:
            raise ScenexError(f"sweep: no IK solution for the fingertip at {np.round(p0 + s * (p1 - p0), 4).tolist()}")
        qs.append(q)
    times = [0.0] + [t_start + s * length / speed for s in np.linspace(0.0, 1.0, n + 1)]
    return PiecewisePolynomial.FirstOrderHold(times, np.column_stack([qs[0]] + qs)), qs[0]
