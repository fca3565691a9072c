"""Joint references for the arm: planned phases as Drake trajectories.

Each phase of a move (``FingertipIk.plan_move``) is a chain of joint
waypoints that starts and ends at rest. It is timed by a minimum-jerk time
scaling (``core.motion.phase_timing``: no joint over its share of the
velocity limit) and interpolated by a cubic spline with continuous second
derivatives through the waypoints at those times, zero velocity at both
ends, so the inverse-dynamics controller gets a consistent desired position,
velocity and acceleration (no velocity kinks at the waypoints).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from scenex_drake.core.motion import cruise_timing, knot_times, phase_timing

#: ``scenex simulate --debug scenex_drake.motion``: one line per timed phase of every move
#: (``scripts/phase_budget.py`` sums them by kind)
log = logging.getLogger("scenex_drake.motion")


class JointReference:
    """q(t), v(t), a(t) of a planned move; at rest before its start and after its end.

    Immutable once built (it is shared between cloned contexts).

    Args:
        q_start: joint positions (rad) held until ``t_start``.
        t_start: time (s) the move starts.
        trajectory: the move, a PiecewisePolynomial starting at ``t_start``,
            or None for "hold ``q_start``".
    """

    def __init__(self, q_start, t_start: float, trajectory: PiecewisePolynomial | None = None):
        self.q_start = np.asarray(q_start, dtype=float).copy()
        self.t_start = float(t_start)
        self._traj = trajectory
        self._qdot = trajectory.derivative(1) if trajectory is not None else None
        self._qddot = trajectory.derivative(2) if trajectory is not None else None
        self.end_time = float(trajectory.end_time()) if trajectory is not None else self.t_start
        self.q_end = (np.asarray(trajectory.value(self.end_time)).ravel() if trajectory is not None
                      else self.q_start.copy())
        # sample() is called several times per plant step (both controller outputs, the
        # integrator's stages): the cubic coefficients of each segment are read from the
        # PiecewisePolynomial once and evaluated in numpy, and the last sample is kept
        self._zero = np.zeros_like(self.q_start)
        self._segments: dict[int, tuple[float, np.ndarray]] = {}
        self._last: tuple[float, tuple] | None = None

    def __deepcopy__(self, memo):
        return self  # immutable: shared by every copy of a context

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q (rad), v (rad/s), a (rad/s^2)) at time ``t`` (s); the same numbers as
        :meth:`value`, :meth:`velocity` and :meth:`acceleration`. Do not modify them."""
        t = float(t)
        last = self._last
        if last is not None and last[0] == t:
            return last[1]
        if self._traj is None or t <= self.t_start:
            out = (self.q_start, self._zero, self._zero)
        elif t >= self.end_time:
            out = (self.q_end, self._zero, self._zero)
        else:
            k = self._traj.get_segment_index(t)
            seg = self._segments.get(k)
            if seg is None:
                seg = self._segments[k] = self._coefficients(k)
            t0, W = seg
            h = t - t0
            qva = np.dot((1.0, h, h * h, h * h * h), W)
            n = self.q_start.size
            out = (qva[:n], qva[n: 2 * n], qva[2 * n:])
        self._last = (t, out)
        return out

    def _coefficients(self, k: int) -> tuple[float, np.ndarray]:
        """(start time, W (4, 3n)) of segment k: [1, h, h^2, h^3] @ W = [q, v, a] at
        h = t - start, from the cubic's coefficients c0..c3."""
        traj = self._traj
        n = traj.rows()
        c = np.zeros((4, n))
        for i in range(n):
            coeffs = np.asarray(traj.getPolynomial(k, i, 0).GetCoefficients(), dtype=float)[:4]
            c[: coeffs.size, i] = coeffs
        W = np.zeros((4, 3 * n))
        W[:, :n] = c
        W[:3, n: 2 * n] = c[1:] * np.array([[1.0], [2.0], [3.0]])
        W[:2, 2 * n:] = c[2:] * np.array([[2.0], [6.0]])
        return float(traj.start_time(k)), W

    @classmethod
    def hold(cls, q, t: float) -> JointReference:
        return cls(q, t, None)

    @property
    def trajectory(self) -> PiecewisePolynomial | None:
        return self._traj

    def _inside(self, t: float) -> bool:
        return self._traj is not None and self.t_start < t < self.end_time

    def value(self, t: float) -> np.ndarray:
        if self._traj is None or t <= self.t_start:
            return self.q_start.copy()
        if t >= self.end_time:
            return self.q_end.copy()
        return np.asarray(self._traj.value(t)).ravel()

    def velocity(self, t: float) -> np.ndarray:
        return np.asarray(self._qdot.value(t)).ravel() if self._inside(t) else np.zeros_like(self.q_start)

    def acceleration(self, t: float) -> np.ndarray:
        return np.asarray(self._qddot.value(t)).ravel() if self._inside(t) else np.zeros_like(self.q_start)


def phase_spline(qs, t_a: float, duration: float, u, ramp: float | None = None) -> PiecewisePolynomial | None:
    """The cubic spline of one phase: waypoints ``qs`` (m x n) reached at the
    minimum-jerk times of their path parameters ``u`` (or a cruise's with
    ``ramp``: ``core.motion.cruise_position``), at rest at both ends.
    None when the phase does not move."""
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    times = t_a + knot_times(u, duration, ramp=ramp)
    keep = np.concatenate([[True], np.diff(times) > 1e-6])  # repeated knots (a joint-free segment)
    times, qs = times[keep], qs[keep]
    if len(times) < 2:
        return None
    times[-1] = t_a + duration
    zero = np.zeros(qs.shape[1])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(times, qs.T, zero, zero)


def reference_from_phases(q_start, t_start: float, phases, v_max, speed_fraction: float,
                          tip_speed: float = math.inf, transit_fraction: float | None = None,
                          transit_tip_speed: float | None = None, a_max=None) -> JointReference:
    """A JointReference through the phases [(qs, tip points), ...] of a move,
    one after the other from ``t_start``, each timed by ``phase_timing``.

    The last phase (the sweep into the target: the haptic measurement) runs at
    ``speed_fraction`` of the joint limits and at most ``tip_speed`` (m/s);
    the phases before it (turns in place, lifts, joint-space moves: the finger
    measures nothing there) at ``transit_fraction`` and ``transit_tip_speed``
    when given, else at the same limits. With the joints' acceleration limits
    ``a_max`` (rad/s^2), a transit phase cruises at its speed share between
    smooth ramps when that is faster (``core.motion.cruise_timing``); the sweep
    keeps its minimum-jerk timing either way, but a last phase that goes
    straight down (a move from above putting the finger on the table) cruises
    at the sweep's own speed: never faster than the sweep's peak, in about half
    its minimum-jerk time."""
    traj, t_a = None, float(t_start)
    last = len(phases) - 1
    for k, (qs, tips) in enumerate(phases):
        transit = k < last
        frac = transit_fraction if (transit and transit_fraction is not None) else speed_fraction
        v_tip = transit_tip_speed if (transit and transit_tip_speed is not None) else tip_speed
        if a_max is not None and (transit or is_descent(tips)):
            T, u, ramp = cruise_timing(qs, v_max, a_max, frac, tips, v_tip)
        else:
            (T, u), ramp = phase_timing(qs, v_max, frac, tips, v_tip), None
        if log.isEnabledFor(logging.DEBUG):
            log.debug("%s", phase_record(t_a, T, ramp, qs, tips, sweep=not transit))
        piece = phase_spline(qs, t_a, T, u, ramp)
        t_a += T
        if piece is None:
            continue
        if traj is None:
            if piece.start_time() > t_start:  # keep the reference continuous in time
                piece = _prepend_rest(piece, q_start, t_start)
            traj = piece
        else:
            if piece.start_time() > traj.end_time() + 1e-9:
                traj.ConcatenateInTime(_rest(traj.value(traj.end_time()).ravel(), traj.end_time(),
                                             piece.start_time()))
            traj.ConcatenateInTime(piece)
    return JointReference(q_start, t_start, traj)


def is_descent(tips, min_drop: float = 0.05, max_side: float = 0.01) -> bool:
    """Does the tip path ``tips`` (m x 3, m) go down more than ``min_drop`` while moving
    less than ``max_side`` sideways? False without a tip path (None)."""
    if tips is None:
        return False
    tips = np.atleast_2d(np.asarray(tips, dtype=float))
    d = np.diff(tips, axis=0)
    return bool(tips[0, 2] - tips[-1, 2] > min_drop and np.hypot(d[:, 0], d[:, 1]).sum() < max_side)


def phase_record(t_a: float, duration: float, ramp: float | None, qs, tips, sweep: bool) -> str:
    """One phase as ``phase key=value ...``: start ``t`` and duration ``T`` (s), the
    timing (``cruise`` or ``min_jerk``), whether it is the move's sweep, the tip's
    horizontal path ``xy`` and vertical travel ``z`` (m; 0 without a tip path), joint
    7's turn ``q7`` and the largest joint move ``dq`` (rad)."""
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    d = np.diff(np.zeros((1, 3)) if tips is None else np.atleast_2d(np.asarray(tips, dtype=float)), axis=0)
    dq = np.abs(qs[-1] - qs[0])
    return (f"phase t={t_a:.4f} T={duration:.4f} timing={'min_jerk' if ramp is None else 'cruise'} "
            f"sweep={int(sweep)} xy={float(np.hypot(d[:, 0], d[:, 1]).sum()):.4f} "
            f"z={float(np.abs(d[:, 2]).sum()):.4f} q7={float(dq[-1]):.4f} dq={float(dq.max()):.4f}")


def _rest(q, t_a: float, t_b: float) -> PiecewisePolynomial:
    return PiecewisePolynomial.ZeroOrderHold([t_a, t_b], np.column_stack([q, q]))


def _prepend_rest(piece: PiecewisePolynomial, q, t_a: float) -> PiecewisePolynomial:
    rest = _rest(np.asarray(q, dtype=float), t_a, piece.start_time())
    rest.ConcatenateInTime(piece)
    return rest
