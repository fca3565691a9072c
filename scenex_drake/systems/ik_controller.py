"""FingertipIkController: moves the exploring fingertip to table targets.

The finger points straight down and its tactile pads (the fingertip frame's
+x) face the direction of motion, so the hand's yaw follows the path (Sec.
VIII-B of the paper), at a constant height over the table.

Each new target is planned once, when it arrives, as a few *phases*, each a
chain of Cartesian waypoints (<= 1 cm, <= 10 deg apart) solved by global IK
(``InverseKinematics`` + ``Solve``: fingertip position, full fingertip
orientation within a small angle, quadratic cost to the previous waypoint's
q, seeded with it), so that the tip stays on the straight line in between:

1. turn in place to the new yaw, then slide to the target (the sweep); if a
   waypoint has no solution or the chain jumps to another configuration
   (typically the last wrist joint at its limit), turn the long way round;
2. failing that, the turn ``lift_height`` higher: rise, turn, lower back onto
   the start, then the same slide;
3. failing that, one global IK at the target, the slide and the lift solved
   backwards from it, and a joint-space move between the two lifted poses.

The finger never comes down onto its target: every plan ends with the
horizontal slide into it, pads first, because that sweep *is* the haptic
measurement of the cell. Lowered onto an unknown cell, the finger would
land on (or beside) an object, push it, and feel nothing on its pads. A
move that starts off the sweep height (the start pose, or an arm stopped in
a lifted phase) first goes straight up or down where the tip is.

Each phase is traversed with a minimum-jerk time scaling whose duration keeps
every joint under a fraction of its velocity limit (and the tip under a peak
speed). A target none of them reaches raises ``ik_failed`` (the planner marks
the cell unreachable); nothing is thrown into the simulator.

Pure logic (reach test, yaw, orientation, waypoints, timing, interpolation)
lives in plain functions tested without a Simulator.
"""

from __future__ import annotations

import bisect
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

#: the controller's status slot
STATUS_OK, STATUS_FAILED, STATUS_BLOCKED = 0.0, 1.0, 2.0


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


def min_jerk(s):
    """Quintic time scaling 10s^3 - 15s^4 + 6s^5 on s clipped to [0, 1]
    (zero velocity and acceleration at both ends)."""
    if isinstance(s, float):
        s = min(max(s, 0.0), 1.0)
    else:
        s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 + s * (-15.0 + 6.0 * s))


def cartesian_waypoints(p0, yaw0: float, p1, yaw1: float, max_step: float = 0.01,
                        max_yaw_step: float = math.radians(10.0), max_count: int = 40,
                        long_way: bool = False) -> list:
    """Poses (p, yaw) on the straight line from (p0, yaw0) to (p1, yaw1), the
    yaw turning the short way (or the long way round), at most ``max_step`` m
    and ``max_yaw_step`` rad apart (fewer if that needs more than
    ``max_count``); the start is excluded, the end included."""
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    dyaw = wrap_angle(yaw1 - yaw0)
    if long_way and abs(dyaw) > 1e-9:
        dyaw -= math.copysign(2.0 * math.pi, dyaw)
    n = max(1, math.ceil(float(np.linalg.norm(p1 - p0)) / max_step - 1e-9),
            math.ceil(abs(dyaw) / max_yaw_step - 1e-9))
    n = min(n, max_count)
    return [(p0 + (k / n) * (p1 - p0), wrap_angle(yaw0 + (k / n) * dyaw)) for k in range(1, n + 1)]


def phase_timing(qs, v_max, speed_fraction: float = 0.5, tip_points=None, tip_speed: float = math.inf,
                 min_duration: float = 0.05) -> tuple[float, np.ndarray]:
    """Duration (s) and knots ``u`` in [0, 1] of a minimum-jerk traversal of
    the joint waypoints ``qs`` (m x n).

    Segment k gets the share of the phase its slowest joint needs at
    ``speed_fraction * v_max`` (or its tip distance at ``tip_speed``), so with
    the quintic's 1.875x peak of the mean rate no joint exceeds that speed.
    """
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    if len(qs) < 2:
        return min_duration, np.zeros(len(qs))
    need = np.max(np.abs(np.diff(qs, axis=0)) / (speed_fraction * np.asarray(v_max, dtype=float)), axis=1)
    if tip_points is not None and math.isfinite(tip_speed):
        need = np.maximum(need, np.linalg.norm(np.diff(np.asarray(tip_points, dtype=float), axis=0), axis=1)
                          / tip_speed)
    total = float(need.sum())
    if total <= 0:
        return min_duration, np.linspace(0.0, 1.0, len(qs))
    u = np.concatenate([[0.0], np.cumsum(need) / total])
    return max(min_duration, 1.875 * total), u


class JointTrajectory:
    """Joint positions as phases of waypoints, each phase traversed with a
    minimum-jerk time scaling (at rest at both ends), linear in between the
    waypoints of a phase. Flattens to rows ``[q(n), u, t_a, t_b]`` so that it
    can live in a discrete state vector."""

    def __init__(self, n: int):
        self.n = n
        self.rows = np.zeros((0, n + 3))

    @classmethod
    def hold(cls, q, t: float) -> "JointTrajectory":
        traj = cls(len(q))
        traj.rows = np.concatenate([np.asarray(q, dtype=float), [1.0, t, t]])[None, :]
        return traj

    def add_phase(self, qs, u, t_a: float, duration: float):
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        block = np.column_stack([qs, u, np.full(len(qs), t_a), np.full(len(qs), t_a + duration)])
        self.rows = np.vstack([self.rows, block])

    @property
    def end_time(self) -> float:
        return float(self.rows[-1, self.n + 2])

    def _phases(self):
        """(t_b list, [(t_a, t_b, first row, last row + 1)]) of the phases, cached."""
        if getattr(self, "_phase_cache", None) is None or self._phase_cache[0] is not self.rows:
            n, rows, groups = self.n, self.rows, []
            start = 0
            for i in range(1, len(rows) + 1):
                if i == len(rows) or rows[i, n + 1] != rows[start, n + 1] or rows[i, n + 2] != rows[start, n + 2]:
                    groups.append((float(rows[start, n + 1]), float(rows[start, n + 2]), start, i))
                    start = i
            self._phase_cache = (self.rows, [g[1] for g in groups], groups)
        return self._phase_cache[1], self._phase_cache[2]

    def value(self, t: float) -> np.ndarray:
        """Joint positions at time ``t`` (held before the start and after the end)."""
        n, rows = self.n, self.rows
        ends, groups = self._phases()
        g = bisect.bisect_right(ends, t)
        if g >= len(groups):
            return rows[-1, :n].copy()
        t_a, t_b, i0, i1 = groups[g]
        if t <= t_a or i1 - i0 == 1:  # before this phase: at rest at its first waypoint
            return rows[i0, :n].copy()
        u = float(min_jerk((t - t_a) / (t_b - t_a)))
        us = rows[i0:i1, n]
        k = min(max(bisect.bisect_right(us.tolist(), u) - 1, 0), i1 - i0 - 2)
        du = us[k + 1] - us[k]
        w = 0.0 if du <= 0 else (u - us[k]) / du
        return rows[i0 + k, :n] + w * (rows[i0 + k + 1, :n] - rows[i0 + k, :n])

    def to_vector(self, max_rows: int) -> np.ndarray:
        if len(self.rows) > max_rows:
            raise ScenexError(f"trajectory has {len(self.rows)} waypoints, more than max_waypoints={max_rows}")
        out = np.zeros((max_rows, self.n + 3))
        out[: len(self.rows)] = self.rows
        return np.concatenate([[len(self.rows)], out.ravel()])

    @classmethod
    def from_vector(cls, v, n: int) -> "JointTrajectory":
        traj = cls(n)
        k = int(v[0])
        traj.rows = np.asarray(v[1:], dtype=float).reshape(-1, n + 3)[:k].copy()
        return traj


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
        q_nominal: second seed when the first solve fails (rad), and the
            posture the solutions are weakly pulled toward.
        nominal_weight: weight of that pull relative to staying near the
            current q (0 = none).
        limit_margin: solutions keep this far inside the position limits
            (rad); a target on a limit makes the simulated joint-limit
            constraint fight the position controller.
    """

    def __init__(self, plant, fingertip_frame, arm_joints, plant_context=None, base_frame=None,
                 reach_radius: float = REACH_RADIUS, position_tolerance: float = 2.5e-4,
                 angle_tolerance: float = 2e-3, q_nominal=None, limit_margin: float = 0.03,
                 nominal_weight: float = 0.05):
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
        self.nominal_weight = float(nominal_weight)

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

    def pad_yaw(self, q_arm) -> float:
        """Yaw (rad) the pads (fingertip +x) face at ``q_arm``."""
        x = self.fingertip_pose(q_arm).rotation().matrix()[:, 0]
        return math.atan2(x[1], x[0])

    def solve_chain(self, q_start, poses, max_joint_step: float = 0.35) -> tuple[bool, list, str]:
        """IK for each (p_WF, yaw) of ``poses`` in turn, each seeded with (and
        kept close to) the previous solution; a step moving any joint more
        than ``max_joint_step`` rad is a jump to another configuration (the
        tip would leave the line in between) and fails the chain. Returns
        (ok, the q of every pose solved, reason of the first failure)."""
        qs, q = [], np.asarray(q_start, dtype=float)
        for p_WF, yaw in poses:
            res = self._solve_once(np.asarray(p_WF, dtype=float), finger_down_rotation(yaw), q, q)
            if not res.ok:
                return False, qs, res.reason
            jump = float(np.max(np.abs(res.q - q)))
            if jump > max_joint_step:
                return False, qs, f"IK chain jumps {jump:.2f} rad between waypoints"
            q = res.q
            qs.append(q)
        return True, qs, ""

    def plan_move(self, q_now, p_WF, yaw: float, lift_height: float = 0.15,
                  max_step: float = 0.01, max_yaw_step: float = math.radians(10.0)) -> tuple[bool, list, str]:
        """Phases of a move from ``q_now`` to the fingertip at ``p_WF`` facing
        ``yaw`` (see the module docstring for the three plans).

        Returns:
            (ok, phases, reason); each phase is (qs (m x n), tip points
            (m x 3)), starting at the previous phase's end (the first at q_now).
        """
        p_WF = np.asarray(p_WF, dtype=float).ravel()
        q_now = np.clip(np.asarray(q_now, dtype=float).ravel(), self.q_lower_ik, self.q_upper_ik)
        if p_WF.size != 3 or not np.all(np.isfinite(p_WF)) or not math.isfinite(yaw):
            return False, [], f"target must be finite: p_WF={p_WF}, yaw={yaw}"
        ok, dist = within_reach(p_WF, self.p_WB(), self.reach_radius)
        if not ok:
            return False, [], f"out of reach: {dist:.3f} m from the arm's base > {self.reach_radius:.3f} m"
        p0, yaw0 = self.fingertip_pose(q_now).translation(), self.pad_yaw(q_now)

        def phase(q_from, qs, poses):
            return (np.vstack([q_from, *qs]), np.vstack([self.fingertip_pose(q_from).translation(),
                                                         *[p for p, _ in poses]]))

        if abs(p0[2] - p_WF[2]) > max(2.0 * self.position_tolerance, 1e-3):
            # off the sweep height (the start pose, or stopped in a lifted phase): first
            # straight up or down where the tip is, so the move into the target stays level
            level = np.array([p0[0], p0[1], p_WF[2]])
            vertical = cartesian_waypoints(p0, yaw0, level, yaw0, max_step, max_yaw_step)
            okv, q_vertical, reason = self.solve_chain(q_now, vertical)
            if not okv:
                return False, [], reason
            ok, phases, reason = self.plan_move(q_vertical[-1], p_WF, yaw, lift_height, max_step, max_yaw_step)
            return ok, ([phase(q_now, q_vertical, vertical)] + phases if ok else []), reason

        # 1. turn in place (the short way, else the long way round), then slide
        reason = ""
        for long_way in (False, True):
            turn = cartesian_waypoints(p0, yaw0, p0, yaw, max_step, max_yaw_step, long_way=long_way)
            ok1, q_turn, reason = self.solve_chain(q_now, turn)
            if ok1:
                slide = cartesian_waypoints(p0, yaw, p_WF, yaw, max_step, max_yaw_step)
                ok2, q_slide, reason = self.solve_chain(q_turn[-1], slide)
                if ok2:
                    return True, [phase(q_now, q_turn, turn), phase(q_turn[-1], q_slide, slide)], ""
            if abs(wrap_angle(yaw - yaw0)) < 1e-9:
                break
        # 2. the same turn lifted by lift_height (clear of the objects): rise,
        # turn, lower back onto the start, then the same slide
        up = np.array([0.0, 0.0, lift_height])
        rise = cartesian_waypoints(p0, yaw0, p0 + up, yaw0, max_step, max_yaw_step)
        ok1, q_rise, _ = self.solve_chain(q_now, rise)
        if ok1:
            for long_way in (False, True):
                turn = cartesian_waypoints(p0 + up, yaw0, p0 + up, yaw, max_step, max_yaw_step, long_way=long_way)
                ok2, q_turn, _ = self.solve_chain(q_rise[-1], turn)
                lower = cartesian_waypoints(p0 + up, yaw, p0, yaw, max_step, max_yaw_step)
                ok3, q_lower, _ = self.solve_chain(q_turn[-1], lower) if ok2 else (False, [], "")
                slide = cartesian_waypoints(p0, yaw, p_WF, yaw, max_step, max_yaw_step)
                ok4, q_slide, _ = self.solve_chain(q_lower[-1], slide) if ok3 else (False, [], "")
                if ok4:
                    return True, [phase(q_now, q_rise, rise), phase(q_rise[-1], q_turn, turn),
                                  phase(q_turn[-1], q_lower, lower), phase(q_lower[-1], q_slide, slide)], ""
        # 3. a global IK at the target, its slide and lift planned backwards from
        # there; the one joint-space move (the tip leaves the line) is made lifted
        res = self.solve(p_WF, yaw, q_now)
        if not res.ok:
            return False, [], res.reason
        back = cartesian_waypoints(p_WF, yaw, p0, yaw, max_step, max_yaw_step)
        okb, q_back, reason = self.solve_chain(res.q, back)
        if okb and ok1:
            lift = cartesian_waypoints(p0, yaw, p0 + up, yaw, max_step, max_yaw_step)
            okl, q_lift, reason = self.solve_chain(q_back[-1], lift)
            if okl:
                slide_qs = q_back[-2::-1] + [res.q]
                lower = [(p, yaw) for p, _ in lift[-2::-1]] + [(p0, yaw)]
                slide = cartesian_waypoints(p0, yaw, p_WF, yaw, max_step, max_yaw_step)
                # the joint-space move in steps, so that its timing sees the tip's path too
                q_a, q_b = q_rise[-1], q_lift[-1]
                k = min(40, max(2, math.ceil(float(np.max(np.abs(q_b - q_a))) / 0.05)))
                q_joint = [q_a + (i / k) * (q_b - q_a) for i in range(1, k + 1)]
                joint = [(self.fingertip_pose(q).translation(), yaw) for q in q_joint]
                return True, [phase(q_now, q_rise, rise),
                              phase(q_a, q_joint, joint),
                              phase(q_lift[-1], q_lift[-2::-1] + [q_back[-1]], lower),
                              phase(q_back[-1], slide_qs, slide)], ""
        return False, [], reason or "no lifted re-configuration reaches the target's slide"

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
        if self.nominal_weight > 0:
            # the arm is redundant: without a pull toward the nominal posture, a long sweep lets
            # the null space drift toward the joint limits, where chains fail and moves get long
            prog.AddQuadraticErrorCost(self.nominal_weight * np.eye(len(self.arm_index)), self.q_nominal,
                                       q[self.arm_index])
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
        iiwa_position: BasicVector(n_arm): commanded arm positions (rad) along
            the planned phases, within the joint position limits and
            ``speed_fraction`` of the velocity limits.
        at_target: BasicVector(1): 1.0 when the current target was planned,
            the move is over and the measured fingertip is within
            ``tolerance`` of it; else 0.0.
        ik_failed: BasicVector(1): 1.0 when no plan reaches the current
            target (out of reach, or no IK solution); else 0.0.
        blocked: BasicVector(1): 1.0 when the measured fingertip fell more
            than ``block_distance`` behind the commanded one on the way to
            the current target, or is still more than ``tolerance`` from it
            ``settle_time`` after the move (something the pads do not face
            is in the way); the arm then holds where it is, so as not to
            push it on.

    State: discrete [target(3), yaw, status (0 ok, 1 IK failed, 2 blocked),
    initialised, plan id, trajectory (1 + max_waypoints * (n + 3))]; every
    ``period`` s a new target (or yaw) is planned from the commanded position,
    or from the measured one when the two are apart (the arm was stopped).
    """

    def __init__(self, ik: FingertipIk, period: float = 0.01, speed_fraction: float = 0.5,
                 tolerance: float = 0.003, yaw_tolerance: float = 1e-3, tip_speed: float = math.inf,
                 lift_height: float = 0.15, max_waypoints: int = 160, block_distance: float = 0.01,
                 settle_time: float = 0.5):
        """
        Args:
            ik: the IK problem (plant, fingertip frame, limits).
            period: seconds between target checks (a new target is planned
                at the next one).
            speed_fraction: share of each joint's velocity limit a move may use.
            tolerance: fingertip distance (m) under which ``at_target`` is 1.
            yaw_tolerance: yaw change (rad) that counts as a new target.
            tip_speed: peak fingertip speed (m/s) of a move, e.g. the
                scenario's ``exploration.speed``; inf = joint limits only.
            lift_height: how far the finger rises (m) when it must
                re-configure the wrist (clear of the objects).
            max_waypoints: trajectory rows held in the state.
            block_distance: fingertip tracking error (m) that counts as
                blocked; 0 = never.
            settle_time: seconds after a move's end by which the fingertip
                must be within ``tolerance`` of the target; later, it counts
                as blocked (unless block_distance is 0).
        """
        super().__init__()
        if not 0 < speed_fraction <= 1:
            raise ScenexError(f"ik speed_fraction must be in (0, 1], got {speed_fraction}")
        if not period > 0:
            raise ScenexError(f"ik period must be > 0 s, got {period}")
        if not tip_speed > 0:
            raise ScenexError(f"ik tip_speed must be > 0 m/s, got {tip_speed}")
        if not (block_distance == 0 or block_distance > tolerance):
            raise ScenexError(f"ik block_distance must be 0 (off) or > tolerance = {tolerance} m, got {block_distance}")
        if not settle_time > 0:
            raise ScenexError(f"ik settle_time must be > 0 s, got {settle_time}")
        self.set_name("fingertip_ik_controller")
        self.ik = ik
        self._speed = float(speed_fraction)
        self._tol = float(tolerance)
        self._yaw_tol = float(yaw_tolerance)
        self._tip_speed = float(tip_speed)
        self._lift = float(lift_height)
        self._max_wp = int(max_waypoints)
        self._block = float(block_distance)
        self._settle = float(settle_time)
        n = self._n = len(ik.arm_joints)
        self.last_reason = ""
        self._target_in = self.DeclareVectorInputPort("p_WF_desired", 3)
        self._yaw_in = self.DeclareVectorInputPort("motion_yaw", 1)
        self._state_in = self.DeclareVectorInputPort("iiwa_state", 2 * n)
        self._plan_id, self._cache = 0, None
        init = np.concatenate([np.full(3, np.nan), [0.0, 0.0, 0.0, 0.0],
                               JointTrajectory.hold(np.zeros(n), 0.0).to_vector(self._max_wp)])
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
        self.DeclareVectorOutputPort(
            "blocked", 1, self._calc_blocked,
            prerequisites_of_calc={x_dep, self._target_in.ticket(), self._yaw_in.ticket()})

    # -- state layout: [target(3), yaw, status, initialised, plan id, trajectory...]
    def _x(self, context):
        return context.get_discrete_state(self._state).get_value()

    def trajectory(self, context) -> JointTrajectory:
        """The planned joint trajectory held in ``context``."""
        x = self._x(context)
        # parsed once per plan: plan ids come from a per-system counter, so
        # equal ids mean equal trajectories (also across contexts)
        if self._cache is None or self._cache[0] != x[6]:
            self._cache = (x[6], JointTrajectory.from_vector(x[7:], self._n))
        return self._cache[1]

    def _pack(self, target, yaw, status, traj: JointTrajectory):
        self._plan_id += 1
        return np.concatenate([target, [yaw, status, 1.0, self._plan_id], traj.to_vector(self._max_wp)])

    def _same_target(self, x, target, yaw) -> bool:
        return (bool(np.all(np.isfinite(x[:3])))
                and float(np.max(np.abs(x[:3] - target))) < 1e-6
                and abs(wrap_angle(x[3] - yaw)) < self._yaw_tol)

    # -- events
    def _initialise(self, context, discrete_state):
        q = np.asarray(self._state_in.Eval(context))[: self._n]
        discrete_state.set_value(self._state, self._pack(np.full(3, np.nan), 0.0, 0.0,
                                                         JointTrajectory.hold(q, context.get_time())))
        return EventStatus.Succeeded()

    def _update(self, context, discrete_state):
        x = self._x(context)
        if x[5] < 0.5:
            return self._initialise(context, discrete_state)
        target = np.asarray(self._target_in.Eval(context), dtype=float)
        yaw = float(self._yaw_in.Eval(context)[0])
        same = self._same_target(x, target, yaw)
        if same and (x[4] != STATUS_OK or self._block <= 0):
            return EventStatus.DidNothing()
        t = context.get_time()
        q_cmd = self.trajectory(context).value(t)
        q_meas = np.clip(np.asarray(self._state_in.Eval(context))[: self._n], self.ik.q_lower_ik, self.ik.q_upper_ik)
        p_meas = self.ik.fingertip_pose(q_meas).translation()
        lag = float(np.linalg.norm(p_meas - self.ik.fingertip_pose(q_cmd).translation()))
        if same:
            short = 0.0
            if t > self.trajectory(context).end_time + self._settle:
                # the move is over but the tip never got there: held off by
                # something, by less than block_distance
                short = float(np.linalg.norm(p_meas - target))
            if lag > self._block or short > self._tol:
                self.last_reason = (f"blocked: the fingertip is {max(lag, short) * 1e3:.0f} mm from where it "
                                    f"is commanded, on the way to {np.round(target, 3).tolist()}")
                discrete_state.set_value(self._state, self._pack(target, yaw, STATUS_BLOCKED,
                                                                 JointTrajectory.hold(q_meas, t)))
                return EventStatus.Succeeded()
            return EventStatus.DidNothing()
        # a stopped or deflected arm starts its next move from where it is
        q_now = q_meas if lag > self._tol else q_cmd
        try:
            ok, phases, reason = self.ik.plan_move(q_now, target, yaw, self._lift)
        except Exception as exc:  # nothing may escape into the simulator
            ok, phases, reason = False, [], f"IK planning error: {exc}"
        traj = JointTrajectory.hold(q_now, t)
        if ok:
            t_a = t
            for qs, tips in phases:
                T, u = phase_timing(qs, self.ik.v_max, self._speed, tips, self._tip_speed)
                traj.add_phase(qs, u, t_a, T)
                t_a += T
            if len(traj.rows) > self._max_wp:
                ok, reason = False, f"move needs {len(traj.rows)} waypoints > max_waypoints={self._max_wp}"
                traj = JointTrajectory.hold(q_now, t)
        # on failure hold still where we are; the planner moves on
        self.last_reason = "" if ok else reason
        discrete_state.set_value(self._state, self._pack(target, yaw, STATUS_OK if ok else STATUS_FAILED, traj))
        return EventStatus.Succeeded()

    # -- outputs
    def _calc_position(self, context, output: BasicVector):
        output.SetFromVector(self.trajectory(context).value(context.get_time()))

    def _calc_failed(self, context, output: BasicVector):
        x = self._x(context)
        target = np.asarray(self._target_in.Eval(context), dtype=float)
        yaw = float(self._yaw_in.Eval(context)[0])
        output.SetAtIndex(0, 1.0 if (x[4] == STATUS_FAILED and self._same_target(x, target, yaw)) else 0.0)

    def _calc_blocked(self, context, output: BasicVector):
        x = self._x(context)
        target = np.asarray(self._target_in.Eval(context), dtype=float)
        yaw = float(self._yaw_in.Eval(context)[0])
        output.SetAtIndex(0, 1.0 if (x[4] == STATUS_BLOCKED and self._same_target(x, target, yaw)) else 0.0)

    def _calc_at_target(self, context, output: BasicVector):
        x = self._x(context)
        target = np.asarray(self._target_in.Eval(context), dtype=float)
        yaw = float(self._yaw_in.Eval(context)[0])
        ok = (x[4] == STATUS_OK and self._same_target(x, target, yaw)
              and context.get_time() >= self.trajectory(context).end_time)
        if ok:
            q = np.asarray(self._state_in.Eval(context))[: self._n]
            ok = np.linalg.norm(self.ik.fingertip_pose(q).translation() - target) <= self._tol
        output.SetAtIndex(0, 1.0 if ok else 0.0)
