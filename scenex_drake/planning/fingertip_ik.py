"""Global IK and Cartesian motion planning for the exploring fingertip.

The finger points straight down and its tactile pads (the fingertip frame's
+x) face the direction of motion, so the hand's yaw follows the path (Sec.
VIII-B of the paper), at a constant height over the table.

A move to a new target is planned as a few *phases*, each a chain of
Cartesian waypoints (<= 1 cm, <= 10 deg apart) solved by global IK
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
measurement of the cell. A move that starts off the sweep height first goes
straight up or down where the tip is. No LeafSystem here: the controller
(``systems.fingertip_controller``) calls :meth:`FingertipIk.plan_move` and
turns the phases into a trajectory (``planning.trajectory``).

``FingertipIk`` keeps one scratch plant context, fully overwritten (every
position set) before each use, so no result depends on an earlier call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve

from scenex_drake.core.motion import REACH_RADIUS, cartesian_waypoints, fastest_yaw_step, within_reach, wrap_angle
from scenex_drake.planning.clearance import rising_count
from scenex_drake.planning.finger_pose import finger_down_rotation, rotation_error

#: a target this close (m) to the fingertip is where the tip already is: no move
AT_TARGET_DISTANCE = 0.002


#: how far (m) a move from above may first slide toward the arm's base where it cannot rise, and
#: how near (m) a seen object its fingertip may pass on that slide (the finger's corners: 19 mm)
INWARD, TIP_REACH = 0.09, 0.025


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
        whole_arm_turns: a turn in place goes at the fastest share of the yaw between the
            joints (``core.motion.fastest_yaw_step``); False: as any other step (the IK kept
            near the last waypoint, which leaves most of it to the wrist).
    """

    def __init__(self, plant, fingertip_frame, arm_joints, plant_context=None, base_frame=None,
                 reach_radius: float = REACH_RADIUS, position_tolerance: float = 2.5e-4,
                 angle_tolerance: float = 2e-3, q_nominal=None, limit_margin: float = 0.03,
                 nominal_weight: float = 0.05, whole_arm_turns: bool = True):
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
        a_max = np.array([j.acceleration_upper_limits()[0] for j in self.arm_joints])
        self.a_limits = a_max if np.all(np.isfinite(a_max)) else None  # the model's, rad/s^2 (or None)
        self.limit_margin = float(limit_margin)
        self.whole_arm_turns = bool(whole_arm_turns)
        # a turn's joints ramp no slower than the wrist's own (a cruise's ramp is set by its slowest)
        self._turn_rates = (self.v_max if self.a_limits is None else
                            np.minimum(self.v_max, self.a_limits * self.v_max[-1] / self.a_limits[-1]))
        self.q_lower_ik = self.q_lower + self.limit_margin
        self.q_upper_ik = self.q_upper - self.limit_margin
        self.q_nominal = np.clip(np.asarray(q_nominal, dtype=float) if q_nominal is not None
                                 else np.zeros(len(self.arm_joints)), self.q_lower_ik, self.q_upper_ik)
        self.nominal_weight = float(nominal_weight)
        self.clearance = None
        self.felt = None
        self._sphere_bodies: list = []

    def set_clearance(self, clearance) -> None:
        """Checks every planned move against ``clearance`` (a ``planning.clearance.Clearance``
        whose bodies are named on this plant; None: no check)."""
        self.clearance = clearance
        self._sphere_bodies = [] if clearance is None else [
            self.plant.GetBodyByName(name) for name in clearance.spheres.bodies]

    def sphere_centers(self, q_arm) -> np.ndarray:
        """World centres (k, 3) of the clearance spheres at the arm posture ``q_arm``."""
        self.plant.SetPositions(self.context, self._full_q(q_arm))
        out = []
        for body, p_B in zip(self._sphere_bodies, self.clearance.spheres.centers):
            X = self.plant.EvalBodyPoseInWorld(self.context, body)
            out.append(p_B @ X.rotation().matrix().T + X.translation())
        return np.vstack(out) if out else np.zeros((0, 3))

    def set_felt(self, felt) -> None:
        """Checks every planned move against ``felt`` (a ``planning.clearance.FeltObstacles``:
        where the reflex stopped the finger above the sweep height; None: no check)."""
        self.felt = felt

    def collision(self, phases) -> str:
        """Why the move ``phases`` (plan_move's) would take a link too near a seen object, or bring
        the fingertip down onto a felt one; "" if it would not (or there is no check)."""
        if self.felt is not None and phases:
            for _, tips in phases:
                k = self.felt.first_hit(tips)
                if k is not None:
                    return (f"felt: the fingertip would come down or cross at {np.round(tips[k], 3).tolist()}, "
                            f"within {self.felt.radius * 1e3:.0f} mm of where the reflex stopped it on something")
        c = self.clearance
        if c is None or c.points.shape[0] == 0 or not phases:
            return ""
        qs = np.vstack([p[0] for p in phases])
        tips = np.vstack([p[1] for p in phases])
        up = rising_count(tips)   # the yaws (a kinematics call each) only where the tip goes straight up
        rising = rising_count(tips[:up], [self.pad_yaw(q) for q in qs[:up]])
        hit = c.first_hit([self.sphere_centers(q) for q in qs], rising)
        if hit is None:
            return ""
        w, b, gap = hit
        tip = self.fingertip_pose(qs[w]).translation()
        return (f"collision: {c.spheres.bodies[b]} would come within {max(gap, 0.0) * 1e3:.0f} mm "
                f"(< {c.margin * 1e3:.0f} mm) of a seen object, with the fingertip at {np.round(tip, 3).tolist()}")

    @classmethod
    def on_plant(cls, plant, fingertip_frame: str, arm_joints, base_frame: str, q_nominal=None,
                 **kwargs) -> FingertipIk:
        """IK on a controller plant, its frames and joints given by name."""
        joints = [plant.GetJointByName(name) for name in arm_joints]
        return cls(plant, plant.GetFrameByName(fingertip_frame), joints,
                   base_frame=plant.GetFrameByName(base_frame), q_nominal=q_nominal, **kwargs)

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

    def jacobian(self, q_arm) -> np.ndarray:
        """(6, n) spatial velocity Jacobian of the fingertip in world at ``q_arm``: rows
        [w_x, w_y, w_z, v_x, v_y, v_z] per arm joint rate."""
        self.plant.SetPositions(self.context, self._full_q(q_arm))
        W = self.plant.world_frame()
        return self.plant.CalcJacobianSpatialVelocity(self.context, JacobianWrtVariable.kV, self.frame_F,
                                                      np.zeros(3), W, W)[:, self.arm_index]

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
            q_lead = self._turn_lead(q, np.asarray(p_WF, dtype=float), yaw)
            res = self._solve_once(np.asarray(p_WF, dtype=float), finger_down_rotation(yaw), q_lead, q_lead)
            if not res.ok:
                return False, qs, res.reason
            jump = float(np.max(np.abs(res.q - q)))
            if jump > max_joint_step:
                return False, qs, f"IK chain jumps {jump:.2f} rad between waypoints"
            q = res.q
            qs.append(q)
        return True, qs, ""

    def _turn_lead(self, q, p_WF, yaw: float) -> np.ndarray:
        """Where a turn in place from ``q`` to ``yaw`` at ``p_WF`` goes fastest (the IK stays near
        it: ``core.motion.fastest_yaw_step``); ``q`` itself for any other step."""
        if not self.whole_arm_turns or float(np.linalg.norm(self.fingertip_pose(q).translation() - p_WF)) > 1e-3:
            return q  # not a turn in place: most waypoints are a sweep's, and cost one kinematics call
        dyaw = wrap_angle(yaw - self.pad_yaw(q))
        dq = None if abs(dyaw) < 1e-6 else fastest_yaw_step(self.jacobian(q), dyaw, self._turn_rates, q,
                                                            self.q_lower_ik, self.q_upper_ik)
        return q if dq is None else q + dq

    def plan_move(self, q_now, p_WF, yaw: float, lift_height: float = 0.15,
                  max_step: float = 0.01, max_yaw_step: float = math.radians(10.0),
                  approach_z: float | None = None) -> tuple[bool, list, str]:
        """Phases of a move from ``q_now`` to the fingertip at ``p_WF`` facing
        ``yaw`` (see the module docstring for the three plans).

        With ``approach_z`` (world z, m), the target is reached from above
        instead (unless the tip is already there): up to ``approach_z`` (clear
        of every object), across, then straight down onto it. That is for
        placing the finger in a cell it does not measure (the first move from
        the start posture, or a hop to another part of the table), which a
        slide would reach through whatever stands between, so when that plan
        is refused at ``yaw`` it is tried a quarter turn either way and a half
        turn from it (the hand turned away from a tall box); it falls back to
        the plans below when the wrist cannot make it.

        Returns:
            (ok, phases, reason); each phase is (qs (m x n), tip points
            (m x 3)), starting at the previous phase's end (the first at q_now).
            No phases when the tip is already at ``p_WF`` (within
            ``AT_TARGET_DISTANCE``, whatever the yaw) and no approach is asked.
        """
        p_WF = np.asarray(p_WF, dtype=float).ravel()
        q_now = np.clip(np.asarray(q_now, dtype=float).ravel(), self.q_lower_ik, self.q_upper_ik)
        if p_WF.size != 3 or not np.all(np.isfinite(p_WF)) or not math.isfinite(yaw):
            return False, [], f"target must be finite: p_WF={p_WF}, yaw={yaw}"
        ok, dist = within_reach(p_WF, self.p_WB(), self.reach_radius)
        if not ok:
            return False, [], f"out of reach: {dist:.3f} m from the arm's base > {self.reach_radius:.3f} m"
        p0, yaw0 = self.fingertip_pose(q_now).translation(), self.pad_yaw(q_now)
        if approach_z is None and float(np.linalg.norm(p0 - p_WF)) <= AT_TARGET_DISTANCE:
            # already there: no phases. The pads' yaw matters for a sweep into a cell, not for
            # staying in one, and a turn in place asked for nothing can be the one move that
            # sweeps the hand through an object (the cell then counted as unreachable)
            return True, [], ""

        def phase(q_from, qs, poses):
            return (np.vstack([q_from, *qs]), np.vstack([self.fingertip_pose(q_from).translation(),
                                                         *[p for p, _ in poses]]))

        hits = []

        def clear(phases) -> bool:
            """True when no link comes too near a seen object on the way (planning.clearance)."""
            why = self.collision(phases)
            if why:
                hits.append(why)
            return not why

        over = math.hypot(p0[0] - p_WF[0], p0[1] - p_WF[1]) < 0.02
        if approach_z is not None and (p0[2] > p_WF[2] + 0.005 or not over):
            # straight down when already over the target, else across above every object
            z_top = p0[2] if over else max(float(approach_z), p0[2])
            for turn in (0.0, 0.5 * math.pi, -0.5 * math.pi, math.pi):
                ok, phases = self._plan_from_above(q_now, p0, yaw0, p_WF, yaw + turn, z_top, max_step, max_yaw_step)
                if ok:
                    phases = [phase(q_from, qs, poses) for q_from, qs, poses in phases]
                    if clear(phases):
                        return True, phases, ""
        if abs(p0[2] - p_WF[2]) > max(2.0 * self.position_tolerance, 1e-3):
            # off the sweep height (the start pose, or stopped in a lifted phase): first
            # straight up or down where the tip is, so the move into the target stays level
            level = np.array([p0[0], p0[1], p_WF[2]])
            vertical = cartesian_waypoints(p0, yaw0, level, yaw0, max_step, max_yaw_step)
            okv, q_vertical, reason = self.solve_chain(q_now, vertical)
            if not okv:
                return False, [], reason
            ok, phases, reason = self.plan_move(q_vertical[-1], p_WF, yaw, lift_height, max_step, max_yaw_step)
            if ok:
                phases = [phase(q_now, q_vertical, vertical)] + phases
                if clear(phases):
                    return True, phases, ""
            return False, [], (hits[0] if hits else reason)

        # 1. turn in place (the short way, else the long way round), then slide
        reason = ""
        if abs(wrap_angle(yaw - yaw0)) <= 2.0 * self.angle_tolerance:
            # no turn: the sweep's first waypoint takes up what the IK's tolerance left (a phase of
            # its own would be a 0.05 s stop)
            slide = cartesian_waypoints(p0, yaw, p_WF, yaw, max_step, max_yaw_step)
            ok2, q_slide, reason = self.solve_chain(q_now, slide)
            if ok2 and clear(phases := [phase(q_now, q_slide, slide)]):
                return True, phases, ""
        for long_way in (False, True):
            turn = cartesian_waypoints(p0, yaw0, p0, yaw, max_step, max_yaw_step, long_way=long_way)
            ok1, q_turn, reason = self.solve_chain(q_now, turn)
            if ok1:
                slide = cartesian_waypoints(p0, yaw, p_WF, yaw, max_step, max_yaw_step)
                ok2, q_slide, reason = self.solve_chain(q_turn[-1], slide)
                phases = [phase(q_now, q_turn, turn), phase(q_turn[-1], q_slide, slide)] if ok2 else []
                if ok2 and clear(phases):
                    return True, phases, ""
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
                phases = [phase(q_now, q_rise, rise), phase(q_rise[-1], q_turn, turn),
                          phase(q_turn[-1], q_lower, lower), phase(q_lower[-1], q_slide, slide)] if ok4 else []
                if ok4 and clear(phases):
                    return True, phases, ""
        # 3. a global IK at the target, its slide and lift planned backwards from
        # there; the one joint-space move (the tip leaves the line) is made lifted
        res = self.solve(p_WF, yaw, q_now)
        if not res.ok:
            return False, [], hits[0] if hits else res.reason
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
                phases = [phase(q_now, q_rise, rise), phase(q_a, q_joint, joint),
                          phase(q_lift[-1], q_lift[-2::-1] + [q_back[-1]], lower),
                          phase(q_back[-1], slide_qs, slide)]
                if clear(phases):
                    return True, phases, ""
        return False, [], hits[0] if hits else (reason or "no lifted re-configuration reaches the target's slide")

    def _plan_from_above(self, q_now, p0, yaw0, p_WF, yaw, z_top, max_step, max_yaw_step):
        """(ok, [(q_from, qs, poses)]) of rise to ``z_top``, across (turning to
        ``yaw``, the short way or the long way round), straight down onto ``p_WF``.
        Where the arm cannot rise that high (the far edge of its workspace, a tall
        object's height to clear), it first slides level toward its base, up to
        ``INWARD`` m in steps of 3 cm, and rises from there."""
        ok, phases = self._rise_across_down(q_now, p0, yaw0, p_WF, yaw, z_top, max_step, max_yaw_step)
        if ok or p0[2] >= z_top:
            return ok, phases
        d = self.p_WB()[:2] - p0[:2]
        u = d / max(float(np.linalg.norm(d)), 1e-9)
        for k in range(1, int(round(INWARD / 0.03)) + 1):
            p_in = np.array([p0[0] + 0.03 * k * u[0], p0[1] + 0.03 * k * u[1], p0[2]])
            slide = cartesian_waypoints(p0, yaw0, p_in, yaw0, max_step, max_yaw_step)
            okc, q_in, _ = self.solve_chain(q_now, slide)
            if not okc or (self.clearance is not None and
                           not self.clearance.clear_of(np.array([p for p, _ in slide]), TIP_REACH)):
                break
            ok, phases = self._rise_across_down(q_in[-1], p_in, yaw0, p_WF, yaw, z_top, max_step, max_yaw_step)
            if ok:
                return True, [(q_now, q_in, slide)] + phases
        return False, []

    def _rise_across_down(self, q_now, p0, yaw0, p_WF, yaw, z_top, max_step, max_yaw_step):
        top0, top1 = np.array([p0[0], p0[1], z_top]), np.array([p_WF[0], p_WF[1], z_top])
        rise = cartesian_waypoints(p0, yaw0, top0, yaw0, max_step, max_yaw_step)
        ok, q_rise, _ = self.solve_chain(q_now, rise)
        if not ok:
            return False, []
        for long_way in (False, True):
            across = cartesian_waypoints(top0, yaw0, top1, yaw, max_step, max_yaw_step, max_count=80,
                                         long_way=long_way)
            ok, q_across, _ = self.solve_chain(q_rise[-1], across)
            if not ok:
                continue
            down = cartesian_waypoints(top1, yaw, p_WF, yaw, max_step, max_yaw_step)
            ok, q_down, _ = self.solve_chain(q_across[-1], down)
            if ok:
                return True, [(q_now, q_rise, rise), (q_rise[-1], q_across, across), (q_across[-1], q_down, down)]
        return False, []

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
