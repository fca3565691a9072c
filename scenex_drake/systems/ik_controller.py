"""FingertipIkController: moves the exploring fingertip to table targets.

The finger points straight down and its tactile pads (the fingertip frame's
+x) face the direction of motion, so the hand's yaw follows the path (Sec.
VIII-B of the paper). Each new target is solved once by global IK
(``InverseKinematics`` + ``Solve``: fingertip position, full fingertip
orientation within a small angle, quadratic cost to the current q, seeded
with it, retried from a nominal posture); the arm then follows a minimum-jerk
joint-space interpolation whose duration keeps every joint under a fraction
of its velocity limit. A target the IK cannot reach raises ``ik_failed``
(the planner marks the cell unreachable); nothing is thrown into the
simulator.

Pure logic (reach test, yaw, orientation, timing, interpolation) lives in plain
functions tested without a Simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from scenex_drake.errors import ScenexError

#: the paper (Sec. VIII-B): every table point within 780 mm of the arm's base is reachable
REACH_RADIUS = 0.78


# ----------------------------------------------------------------- pure logic
def yaw_from_direction(direction_xy, fallback: float = 0.0) -> float:
    """Yaw (rad, about world +z) of a planar direction of motion; ``fallback``
    when the direction is (near) zero."""
    d = np.asarray(direction_xy, dtype=float).ravel()[:2]
    if not np.all(np.isfinite(d)) or np.hypot(*d) < 1e-9:
        return float(fallback)
    return math.atan2(d[1], d[0])


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return float(math.pi - ((math.pi - a) % (2.0 * math.pi)))


def finger_down_rotation(yaw: float) -> RotationMatrix:
    """R_WF of the fingertip frame F (+z out of the tip, +x = pad normal) with
    the finger pointing straight down (F's z = -W's z) and the pads facing the
    horizontal direction ``yaw`` (F's x = [cos yaw, sin yaw, 0])."""
    c, s = math.cos(yaw), math.sin(yaw)
    # columns: x_F, y_F = z_F x x_F, z_F
    return RotationMatrix(np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]]))


def within_reach(p_WF, p_WB, reach_radius: float = REACH_RADIUS) -> tuple[bool, float]:
    """Planar reach test of the paper: is the target's horizontal distance to
    the arm's base ``p_WB`` at most ``reach_radius``? Returns (ok, distance m)."""
    d = float(np.hypot(p_WF[0] - p_WB[0], p_WF[1] - p_WB[1]))
    return d <= reach_radius, d


def move_duration(q_from, q_to, v_max, speed_fraction: float = 0.5, min_duration: float = 0.05,
                  distance: float = 0.0, tip_speed: float = math.inf) -> float:
    """Duration (s) of a minimum-jerk move from ``q_from`` to ``q_to`` whose
    peak joint speed (1.875 x the mean speed for a quintic) stays at or under
    ``speed_fraction * v_max`` on every joint, and whose mean fingertip speed
    over ``distance`` (m) is at most ``tip_speed`` / 1.875 (so its peak is
    about ``tip_speed``, m/s); at least ``min_duration``."""
    dq = np.abs(np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float))
    v = speed_fraction * np.asarray(v_max, dtype=float)
    T = 1.875 * max(float(np.max(dq / v)), distance / tip_speed)
    return float(max(min_duration, T))


def min_jerk(s):
    """Quintic time scaling 10s^3 - 15s^4 + 6s^5 on s clipped to [0, 1]
    (zero velocity and acceleration at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 + s * (-15.0 + 6.0 * s))


def interpolate(q_from, q_to, t_start: float, duration: float, t: float) -> np.ndarray:
    """Joint positions at time ``t`` on the minimum-jerk move."""
    q_from = np.asarray(q_from, dtype=float)
    s = (t - t_start) / duration if duration > 0 else 1.0
    return q_from + min_jerk(s) * (np.asarray(q_to, dtype=float) - q_from)


def rotation_error(R_a: RotationMatrix, R_b: RotationMatrix) -> float:
    """Angle (rad) of the rotation taking ``R_a`` to ``R_b``."""
    return float(R_a.InvertAndCompose(R_b).ToAngleAxis().angle())


def pointing_error(R_WF: RotationMatrix) -> float:
    """Angle (rad) between the finger axis (F's +z) and straight down."""
    z = R_WF.matrix()[:, 2]
    return float(math.acos(np.clip(-z[2], -1.0, 1.0)))


@dataclass
class IkResult:
    """Outcome of :func:`solve_fingertip_ik`.

    Attributes:
        ok: True if q puts the fingertip within tolerance.
        q: the arm's joint positions (rad), the guess when not ok.
        position_error: |p_WF(q) - p_WF_desired| (m), inf when not solved.
        angle_error: angle between R_WF(q) and the desired rotation (rad).
        reason: empty when ok, else one line saying why.
    """

    ok: bool
    q: np.ndarray
    position_error: float
    angle_error: float
    reason: str = ""


class FingertipIk:
    """Global IK for the fingertip on a (controller) plant.

    Args:
        plant: a finalised MultibodyPlant holding the arm and the hand; joints
            other than ``arm_joints`` stay at their values in ``plant_context``.
        fingertip_frame: the exploring fingertip frame F.
        arm_joints: the arm's joints, in command order.
        plant_context: context fixing the non-arm joints (default context if None).
        base_frame: the arm's base frame (for the reach test).
        reach_radius: planar reach radius from the base (m).
        position_tolerance: half-width of the position box (m).
        angle_tolerance: allowed angle from the desired orientation (rad).
        q_nominal: second seed when the first solve fails (rad).
        limit_margin: solutions keep this far inside the position limits
            (rad); a target on a limit makes the simulated joint-limit
            constraint fight the position controller.
    """

    def __init__(self, plant, fingertip_frame, arm_joints, plant_context=None, base_frame=None,
                 reach_radius: float = REACH_RADIUS, position_tolerance: float = 2.5e-4,
                 angle_tolerance: float = 2e-3, q_nominal=None, limit_margin: float = 0.03):
        self.plant = plant
        self.frame_F = fingertip_frame
        self.arm_joints = list(arm_joints)
        self.context = plant_context if plant_context is not None else plant.CreateDefaultContext()
        self.base_frame = base_frame if base_frame is not None else self.arm_joints[0].frame_on_parent()
        self.reach_radius = float(reach_radius)
        self.position_tolerance = float(position_tolerance)
        self.angle_tolerance = float(angle_tolerance)
        self.arm_index = np.array([j.position_start() for j in self.arm_joints])
        self.q_lower = np.array([j.position_lower_limits()[0] for j in self.arm_joints])
        self.q_upper = np.array([j.position_upper_limits()[0] for j in self.arm_joints])
        self.v_max = np.array([j.velocity_upper_limits()[0] for j in self.arm_joints])
        self.limit_margin = float(limit_margin)
        self.q_lower_ik = self.q_lower + self.limit_margin
        self.q_upper_ik = self.q_upper - self.limit_margin
        self.q_nominal = np.clip(np.asarray(q_nominal, dtype=float) if q_nominal is not None
                                 else np.zeros(len(self.arm_joints)), self.q_lower_ik, self.q_upper_ik)

    @classmethod
    def for_arm_plant(cls, arm_plant, q_nominal=None, **kwargs) -> "FingertipIk":
        """IK on the station's controller plant (``station.make_arm_plant``:
        iiwa + hand welded in its posture, our model names)."""
        from scenex_drake.sim import models as M

        joints = [arm_plant.GetJointByName(name) for name in M.IIWA_JOINTS]
        return cls(arm_plant, arm_plant.GetFrameByName(M.FINGERTIP_FRAME), joints,
                   base_frame=arm_plant.GetFrameByName(M.IIWA_BASE_FRAME), q_nominal=q_nominal, **kwargs)

    def _full_q(self, q_arm) -> np.ndarray:
        q = self.plant.GetPositions(self.context).copy()
        q[self.arm_index] = q_arm
        return q

    def fingertip_pose(self, q_arm) -> RigidTransform:
        """X_WF at arm positions ``q_arm``."""
        self.plant.SetPositions(self.context, self._full_q(q_arm))
        return self.frame_F.CalcPoseInWorld(self.context)

    def p_WB(self) -> np.ndarray:
        """The arm's base origin in world (m)."""
        return self.base_frame.CalcPoseInWorld(self.context).translation()

    def solve(self, p_WF, yaw: float, q_guess) -> IkResult:
        """Arm positions putting the fingertip at ``p_WF`` (m), pointing down
        with the pads facing ``yaw`` (rad); joint limits hold."""
        p_WF = np.asarray(p_WF, dtype=float).ravel()
        q_guess = np.clip(np.asarray(q_guess, dtype=float).ravel(), self.q_lower_ik, self.q_upper_ik)
        if p_WF.size != 3 or not np.all(np.isfinite(p_WF)) or not math.isfinite(yaw):
            return IkResult(False, q_guess, math.inf, math.inf, f"target must be finite: p_WF={p_WF}, yaw={yaw}")
        ok, dist = within_reach(p_WF, self.p_WB(), self.reach_radius)
        if not ok:
            return IkResult(False, q_guess, math.inf, math.inf,
                            f"out of reach: {dist:.3f} m from the arm's base > {self.reach_radius:.3f} m")
        R_WF = finger_down_rotation(yaw)
        best = None
        for seed in self._seeds(q_guess, yaw):
            res = self._solve_once(p_WF, R_WF, q_guess, seed)
            if res.ok:
                return res
            best = best or res
        return best

    def _seeds(self, q_guess, yaw: float):
        """Initial guesses: the current q, the nominal q, then both with the
        last (tool-roll) joint turned by the yaw still missing, in every
        2*pi branch inside its limits (the IK is local; a large yaw change
        otherwise runs the wrist into its limit)."""
        yield q_guess
        yield self.q_nominal
        for base in (q_guess, self.q_nominal):
            pad = self.fingertip_pose(base).rotation().matrix()[:, 0]
            d = wrap_angle(yaw - math.atan2(pad[1], pad[0]))
            lo, hi = self.q_lower_ik[-1], self.q_upper_ik[-1]
            for sign in (-1.0, 1.0):
                for k in (-1, 0, 1):
                    q7 = base[-1] + sign * d + 2.0 * math.pi * k
                    if lo <= q7 <= hi and abs(q7 - base[-1]) > 1e-3:
                        seed = base.copy()
                        seed[-1] = q7
                        yield seed

    def _solve_once(self, p_WF, R_WF, q_cost, q_seed) -> IkResult:
        plant, W = self.plant, self.plant.world_frame()
        ik = InverseKinematics(plant, self.context, with_joint_limits=False)
        q = ik.q()
        prog = ik.get_mutable_prog()
        tol = self.position_tolerance
        ik.AddPositionConstraint(self.frame_F, np.zeros(3), W, p_WF - tol, p_WF + tol)
        ik.AddOrientationConstraint(W, R_WF, self.frame_F, RotationMatrix(), self.angle_tolerance)
        q_full_guess = self._full_q(q_seed)
        others = np.setdiff1d(np.arange(plant.num_positions()), self.arm_index)
        if others.size:
            fixed = self._full_q(q_seed)[others]
            prog.AddBoundingBoxConstraint(fixed, fixed, q[others])
        prog.AddBoundingBoxConstraint(self.q_lower_ik, self.q_upper_ik, q[self.arm_index])
        prog.AddQuadraticErrorCost(np.eye(len(self.arm_index)), np.asarray(q_cost), q[self.arm_index])
        prog.SetInitialGuess(q, q_full_guess)
        try:
            result = Solve(prog)
        except Exception as exc:  # a solver error must not escape into the simulator
            return IkResult(False, np.asarray(q_seed), math.inf, math.inf, f"IK solver error: {exc}")
        q_sol = result.GetSolution(q)[self.arm_index]
        X = self.fingertip_pose(q_sol)
        pos_err = float(np.linalg.norm(X.translation() - p_WF))
        ang_err = rotation_error(X.rotation(), R_WF)
        in_limits = bool(np.all(q_sol >= self.q_lower_ik - 1e-6) and np.all(q_sol <= self.q_upper_ik + 1e-6))
        if result.is_success() and in_limits and pos_err <= 2.0 * tol and ang_err <= 2.0 * self.angle_tolerance:
            return IkResult(True, q_sol, pos_err, ang_err)
        return IkResult(False, np.asarray(q_seed), pos_err, ang_err,
                        f"IK found no solution ({result.get_solver_id().name()}: "
                        f"{result.get_solution_result().name}, position error {pos_err * 1e3:.1f} mm, "
                        f"angle error {math.degrees(ang_err):.1f} deg)")


def solve_fingertip_ik(ik: FingertipIk, p_WF, yaw: float, q_guess) -> tuple[bool, np.ndarray, float, str]:
    """Cell-level API: (ok, q, position error m, reason) for one target."""
    r = ik.solve(p_WF, yaw, q_guess)
    return r.ok, r.q, r.position_error, r.reason


# --------------------------------------------------------------- the system
class FingertipIkController(LeafSystem):
    """Drives the arm so that the fingertip reaches ``p_WF_desired``.

    Input ports:
        p_WF_desired: BasicVector(3): fingertip target in world (m).
        motion_yaw: BasicVector(1): direction of travel, rad about world +z;
            the pads (fingertip +x) face it.
        iiwa_state: BasicVector(2 * n_arm): measured arm [q (rad), v (rad/s)].

    Output ports:
        iiwa_position: BasicVector(n_arm): commanded arm positions (rad),
            a minimum-jerk interpolation to the IK solution, within the joint
            position limits and ``speed_fraction`` of the velocity limits.
        at_target: BasicVector(1): 1.0 when the current target was solved, the
            move is over and the measured fingertip is within ``tolerance``
            of it; else 0.0.
        ik_failed: BasicVector(1): 1.0 when the IK could not reach the
            current target (out of reach, or no solution); else 0.0.

    State: discrete [q_from(n), q_to(n), t_start, duration, target(3), yaw,
    failed, initialised]; updated every ``period`` s: a new target (or yaw)
    starts a new move from the commanded position.
    """

    def __init__(self, ik: FingertipIk, period: float = 0.01, speed_fraction: float = 0.5,
                 tolerance: float = 0.003, yaw_tolerance: float = 1e-3, tip_speed: float = math.inf):
        """
        Args:
            ik: the IK problem (plant, fingertip frame, limits).
            period: seconds between target checks (a new target is solved at
                the next one).
            speed_fraction: share of each joint's velocity limit a move may use.
            tolerance: fingertip distance (m) under which ``at_target`` is 1.
            yaw_tolerance: yaw change (rad) that counts as a new target.
            tip_speed: peak fingertip speed (m/s) of a move, e.g. the
                scenario's ``exploration.speed``; inf = joint limits only.
        """
        super().__init__()
        if not tip_speed > 0:
            raise ScenexError(f"ik tip_speed must be > 0 m/s, got {tip_speed}")
        if not 0 < speed_fraction <= 1:
            raise ScenexError(f"ik speed_fraction must be in (0, 1], got {speed_fraction}")
        if not period > 0:
            raise ScenexError(f"ik period must be > 0 s, got {period}")
        self.set_name("fingertip_ik_controller")
        self.ik = ik
        self._speed = float(speed_fraction)
        self._tol = float(tolerance)
        self._yaw_tol = float(yaw_tolerance)
        self._tip_speed = float(tip_speed)
        n = self._n = len(ik.arm_joints)
        self.last_reason = ""
        self._target_in = self.DeclareVectorInputPort("p_WF_desired", 3)
        self._yaw_in = self.DeclareVectorInputPort("motion_yaw", 1)
        self._state_in = self.DeclareVectorInputPort("iiwa_state", 2 * n)
        init = np.concatenate([np.zeros(2 * n), [0.0, 0.0], np.full(3, np.nan), [0.0, 0.0, 0.0]])
        self._state = self.DeclareDiscreteState(init)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialise)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)
        x_dep = self.discrete_state_ticket(self._state)
        self.DeclareVectorOutputPort("iiwa_position", n, self._calc_position,
                                     prerequisites_of_calc={x_dep, self.time_ticket()})
        self.DeclareVectorOutputPort(
            "at_target", 1, self._calc_at_target,
            prerequisites_of_calc={x_dep, self.time_ticket(), self._target_in.ticket(),
                                   self._yaw_in.ticket(), self._state_in.ticket()})
        self.DeclareVectorOutputPort(
            "ik_failed", 1, self._calc_failed,
            prerequisites_of_calc={x_dep, self._target_in.ticket(), self._yaw_in.ticket()})

    # -- state layout
    def _unpack(self, x):
        n = self._n
        return dict(q_from=x[:n], q_to=x[n:2 * n], t0=x[2 * n], T=x[2 * n + 1], target=x[2 * n + 2:2 * n + 5],
                    yaw=x[2 * n + 5], failed=x[2 * n + 6], init=x[2 * n + 7])

    def _pack(self, q_from, q_to, t0, T, target, yaw, failed, init):
        return np.concatenate([q_from, q_to, [t0, T], target, [yaw, failed, init]])

    def _x(self, context):
        return context.get_discrete_state(self._state).get_value()

    def _same_target(self, s, target, yaw) -> bool:
        return (bool(np.all(np.isfinite(s["target"])))
                and float(np.max(np.abs(s["target"] - target))) < 1e-6
                and abs(wrap_angle(s["yaw"] - yaw)) < self._yaw_tol)

    # -- events
    def _initialise(self, context, discrete_state):
        q = np.asarray(self._state_in.Eval(context))[: self._n]
        t = context.get_time()
        discrete_state.set_value(self._state, self._pack(q, q, t, 0.0, np.full(3, np.nan), 0.0, 0.0, 1.0))
        return EventStatus.Succeeded()

    def _update(self, context, discrete_state):
        x = self._x(context)
        s = self._unpack(x)
        t = context.get_time()
        if s["init"] < 0.5:
            return self._initialise(context, discrete_state)
        target = np.asarray(self._target_in.Eval(context), dtype=float)
        yaw = float(self._yaw_in.Eval(context)[0])
        if self._same_target(s, target, yaw):
            return EventStatus.DidNothing()
        q_now = interpolate(s["q_from"], s["q_to"], s["t0"], s["T"], t)
        res = self.ik.solve(target, yaw, q_now)
        if res.ok:
            dist = float(np.linalg.norm(self.ik.fingertip_pose(q_now).translation() - target))
            T = move_duration(q_now, res.q, self.ik.v_max, self._speed, distance=dist, tip_speed=self._tip_speed)
            self.last_reason = ""
            new = self._pack(q_now, res.q, t, T, target, yaw, 0.0, 1.0)
        else:
            # hold still where we are; the planner moves on
            self.last_reason = res.reason
            new = self._pack(q_now, q_now, t, 0.0, target, yaw, 1.0, 1.0)
        discrete_state.set_value(self._state, new)
        return EventStatus.Succeeded()

    # -- outputs
    def _calc_position(self, context, output: BasicVector):
        s = self._unpack(self._x(context))
        output.SetFromVector(interpolate(s["q_from"], s["q_to"], s["t0"], s["T"], context.get_time()))

    def _calc_failed(self, context, output: BasicVector):
        s = self._unpack(self._x(context))
        target = np.asarray(self._target_in.Eval(context), dtype=float)
        yaw = float(self._yaw_in.Eval(context)[0])
        output.SetAtIndex(0, 1.0 if (s["failed"] > 0.5 and self._same_target(s, target, yaw)) else 0.0)

    def _calc_at_target(self, context, output: BasicVector):
        s = self._unpack(self._x(context))
        target = np.asarray(self._target_in.Eval(context), dtype=float)
        yaw = float(self._yaw_in.Eval(context)[0])
        done = context.get_time() >= s["t0"] + s["T"]
        ok = s["failed"] < 0.5 and done and self._same_target(s, target, yaw)
        if ok:
            q = np.asarray(self._state_in.Eval(context))[: self._n]
            err = np.linalg.norm(self.ik.fingertip_pose(q).translation() - target)
            ok = err <= self._tol
        output.SetAtIndex(0, 1.0 if ok else 0.0)
