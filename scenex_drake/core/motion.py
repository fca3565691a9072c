"""Fingertip motion in plain numbers: reach, yaw, Cartesian waypoints, timing.

No pydrake here: the IK and the trajectories built from these live in
``scenex_drake.planning``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linprog

from scenex_drake.errors import ScenexError

#: the paper (Sec. VIII-B): every table point within 780 mm of the arm's base is reachable
REACH_RADIUS = 0.78

#: peak over mean speed of a minimum-jerk move (:func:`min_jerk`): it takes 1.875x
#: the time of the same distance at its peak speed
MIN_JERK_PEAK = 1.875

#: fewest segments of a phase that cruises (``cruise_timing``)
MIN_CRUISE_SEGMENTS = 8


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


def fastest_yaw_step(J, dyaw: float, v_max, q=None, q_lower=None, q_upper=None) -> np.ndarray | None:
    """The joint step (rad) turning the fingertip by ``dyaw`` (rad) about the world
    vertical in least time, with the tip and its tilt held: the linear program
    min t s.t. J dq = [0, 0, dyaw, 0, 0, 0], |dq_i| <= v_max_i t, and q + dq inside
    [q_lower, q_upper] when given.

    Least squares on dq (an IK kept near the previous waypoint) leaves most of the
    turn to the last wrist joint; the fastest turn drives two joints at their
    limits and shares the rest (on the iiwa joints 3 and 7, with 1 and 5): up to
    a quarter more yaw rate, and with the joints' ramps a turn about 7 % shorter
    (``scripts/bench_turns.py``). Pass limits already lowered where a joint's
    ramp must not outlast the others' (``FingertipIk``'s turn rates).

    Args:
        J: (6, n) spatial velocity Jacobian of the fingertip in world,
            rows [w_x, w_y, w_z, v_x, v_y, v_z].
        dyaw: the turn (rad), small (a waypoint step): J is its linearisation.
        v_max: (n,) joint velocity limits (rad/s); only their ratios matter.

    Returns:
        (n,) dq, or None when no step keeps the joints inside their limits.
    """
    J = np.asarray(J, dtype=float)
    v = np.asarray(v_max, dtype=float)
    n = J.shape[1]
    if J.shape[0] != 6 or v.shape != (n,) or not np.all(v > 0):
        raise ScenexError(f"fastest_yaw_step needs a (6, n) Jacobian and n positive limits, "
                          f"got {J.shape} and {v.shape}")
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    if q is not None:
        lo = np.asarray(q_lower, dtype=float) - np.asarray(q, dtype=float)
        hi = np.asarray(q_upper, dtype=float) - np.asarray(q, dtype=float)
    # variables [dq, t]: minimise t
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    eye = np.eye(n)
    A_ub = np.vstack([np.hstack([eye, -v[:, None]]), np.hstack([-eye, -v[:, None]])])
    A_eq = np.hstack([J, np.zeros((6, 1))])
    b_eq = np.array([0.0, 0.0, float(dyaw), 0.0, 0.0, 0.0])
    bounds = [(float(a), float(b)) for a, b in zip(np.minimum(lo, 0.0), np.maximum(hi, 0.0))] + [(0.0, None)]
    res = linprog(cost, A_ub=A_ub, b_ub=np.zeros(2 * n), A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    return res.x[:n] if res.status == 0 else None


def segment_needs(qs, v_max, speed_fraction: float = 0.5, tip_points=None,
                  tip_speed: float = math.inf) -> np.ndarray:
    """Seconds each segment of the joint waypoints ``qs`` (m x n) needs at
    constant speed: its slowest joint at ``speed_fraction * v_max``, or its tip
    distance at ``tip_speed`` (m/s), whichever is longer; (m - 1,)."""
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    need = np.max(np.abs(np.diff(qs, axis=0)) / (speed_fraction * np.asarray(v_max, dtype=float)), axis=1)
    if tip_points is not None and math.isfinite(tip_speed):
        need = np.maximum(need, np.linalg.norm(np.diff(np.asarray(tip_points, dtype=float), axis=0), axis=1)
                          / tip_speed)
    return need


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
    return _jerk_timing(segment_needs(qs, v_max, speed_fraction, tip_points, tip_speed), min_duration)


def _jerk_timing(need: np.ndarray, min_duration: float = 0.05) -> tuple[float, np.ndarray]:
    """``phase_timing`` from the segments' needs (s, at least one segment)."""
    total = float(need.sum())
    if total <= 0:
        return min_duration, np.linspace(0.0, 1.0, len(need) + 1)
    u = np.concatenate([[0.0], np.cumsum(need) / total])
    return max(min_duration, MIN_JERK_PEAK * total), u


def cruise_timing(qs, v_max, a_max, speed_fraction: float = 0.5, tip_points=None,
                  tip_speed: float = math.inf, min_ramp: float = 0.05,
                  min_segments: int = MIN_CRUISE_SEGMENTS) -> tuple[float, np.ndarray, float | None]:
    """(duration s, knots ``u``, ramp s) of the faster of two traversals of ``qs``:
    the minimum-jerk one of :func:`phase_timing` (ramp None) or a cruise at the
    same speed share with smooth ramps (:func:`cruise_position`) whose ramp
    time keeps every joint's speeding up under its acceleration limit
    ``a_max`` (rad/s^2, finite and > 0).

    Minimum jerk spends 1.875x the time the speed limits need; a cruise spends
    that time plus one ramp, so a long move (a turn of the wrist, a hop across
    the table) takes about half as long at the same peak joint speeds. The
    cubic spline through the waypoints follows the cruise only where they are
    dense enough: phases of fewer than ``min_segments`` segments keep minimum
    jerk (with 2-4 segments the spline overshot the speed share by up to 19 %).
    On longer phases the spline still overshoots the ramps' acceleration by up
    to about 15 %. The path's curvature is not bounded (nor is it by minimum
    jerk): a curved joint path adds its own acceleration.
    """
    a_max = np.asarray(a_max, dtype=float)
    if not (np.all(np.isfinite(a_max)) and np.all(a_max > 0)):
        raise ScenexError(f"cruise_timing needs finite acceleration limits > 0 rad/s^2, got {a_max.tolist()}")
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    if len(qs) - 1 < min_segments:
        return (*phase_timing(qs, v_max, speed_fraction, tip_points, tip_speed), None)
    need = segment_needs(qs, v_max, speed_fraction, tip_points, tip_speed)
    T_jerk, u = _jerk_timing(need)
    total = float(need.sum())
    if total <= 0:
        return T_jerk, u, None
    moving = need > 0
    # joint speeds while cruising: segment k is crossed in its share of the time
    rates = np.abs(np.diff(qs, axis=0))[moving] / need[moving, None]
    ramp = max(min_ramp, 1.5 * float(np.max(rates / a_max)))
    T_cruise = max(total + ramp, 2.0 * ramp)
    if T_cruise >= T_jerk:
        return T_jerk, u, None
    return T_cruise, u, ramp


def cruise_position(t, duration: float, ramp: float):
    """Path parameter in [0, 1] at time ``t`` of a cruise of ``duration`` s with
    ramps of ``ramp`` s: the speed rises as 3x^2 - 2x^3 of x = t / ramp (zero
    acceleration at both ends of a ramp, peak 1.5 V / ramp), holds V, and falls
    symmetrically. Needs duration >= 2 ramp."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, duration)
    V = 1.0 / (duration - ramp)

    def ramp_part(x):
        return V * ramp * (x ** 3 - 0.5 * x ** 4)

    s = 0.5 * V * ramp + V * (t - ramp)
    s = np.where(t < ramp, ramp_part(t / ramp), s)
    s = np.where(t > duration - ramp, 1.0 - ramp_part((duration - t) / ramp), s)
    return s


def knot_times(u, duration: float, samples: int = 2001, ramp: float | None = None) -> np.ndarray:
    """Times (s, from the phase start) at which a traversal of ``duration``
    reaches the path parameters ``u`` (increasing, in [0, 1]): the inverse of
    :func:`min_jerk`, or of :func:`cruise_position` with ``ramp``, at each knot."""
    if ramp is None:
        s = np.linspace(0.0, 1.0, samples)
        return duration * np.interp(np.asarray(u, dtype=float), min_jerk(s), s)
    t = np.linspace(0.0, duration, samples)
    return np.interp(np.asarray(u, dtype=float), cruise_position(t, duration, ramp), t)


def rest_to_rest_time(distance: float, speed: float, accel: float = math.inf) -> float:
    """Least time (s) to cover ``distance`` from rest to rest at most at ``speed`` and
    ``accel`` (bang-bang, or accelerate-coast-brake); ``accel`` inf: distance / speed."""
    distance = abs(float(distance))
    if not (speed > 0 and accel > 0):
        raise ScenexError(f"rest_to_rest_time needs speed > 0 and accel > 0, got {speed!r}, {accel!r}")
    if math.isinf(accel):
        return distance / speed
    if distance <= speed * speed / accel:  # never reaches the speed
        return 2.0 * math.sqrt(distance / accel)
    return distance / speed + speed / accel


def touch_time_bound(cells, cell: float, tip_speed: float, yaw_rate: float, yaw_accel: float = math.inf,
                     hop_speed: float | None = None, faithful: bool = False) -> np.ndarray:
    """A kinematic floor (s) under each interval between consecutive haptic measurements.

    The model: the pads face the direction of motion (Sec. VIII-B), so a sweep
    into a neighbour that changes direction turns the hand by the change, from
    rest to rest at most at ``yaw_rate`` and ``yaw_accel`` (joint 7's limits when
    the wrist alone turns it); a sweep takes a cell at ``tip_speed`` with no
    speeding up (a straight run need not stop), and a turn the longer of the two
    (they may overlap); a move to a cell that is not a neighbour crosses at
    ``hop_speed`` and then sweeps into it, its turns ignored. Nothing else
    counts: no settling, no contact, no re-look. It is a floor for the model,
    not a proof: an interval can beat it where the run did something else, e.g.
    a contact met before the cell was swept, or a turn already made in the move
    before.

    With ``faithful`` the sweeps keep the closed loop's touch rules: the hand
    turns first and then sweeps (the pads face the way for the whole sweep), and
    each sweep is a rest-to-rest minimum-jerk move peaking at ``tip_speed``
    (1.875 cell / tip_speed, where an object is met on the profile's slopes),
    so a turn costs its turn plus that sweep.

    Args:
        cells: (N, 2) [row, col] grid indices of the measured cells, in order
            (row along the table's +y, col along +x).
        cell: cell size (m).
        tip_speed: sweep speed (m/s).
        yaw_rate: turning rate of the hand (rad/s); yaw_accel: its
            acceleration (rad/s^2), inf for none.
        hop_speed: crossing speed of a hop (m/s); default 2 x ``tip_speed``.

    Returns:
        (N - 1,) seconds, interval k being from measurement k to k + 1.
    """
    c = np.asarray(cells, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or not np.all(np.isfinite(c)):
        raise ScenexError(f"touch_time_bound needs finite (N, 2) [row, col] cells, got shape {c.shape}")
    hop = 2.0 * tip_speed if hop_speed is None else float(hop_speed)
    for name, v in (("cell", cell), ("tip_speed", tip_speed), ("yaw_rate", yaw_rate), ("yaw_accel", yaw_accel),
                    ("hop_speed", hop)):
        if not v > 0:
            raise ScenexError(f"touch_time_bound needs {name} > 0, got {v!r}")
    sweep = (MIN_JERK_PEAK if faithful else 1.0) * cell / tip_speed
    out, heading = [], None
    for step in np.diff(c, axis=0):
        if np.abs(step).sum() == 1:  # into a neighbour: a sweep, turning first if the way changed
            yaw = math.atan2(step[0], step[1])
            turn = 0.0 if heading is None else abs(wrap_angle(yaw - heading))
            t_turn = rest_to_rest_time(turn, yaw_rate, yaw_accel) if turn > 1e-9 else 0.0
            out.append(t_turn + sweep if faithful else max(sweep, t_turn))
            heading = yaw
        else:  # a hop (or a re-measure of the same cell): across, then a sweep in
            out.append(max(float(np.hypot(*step)) - 1.0, 0.0) * cell / hop + sweep)
            heading = None
    return np.asarray(out, dtype=float)
