"""The typed values the exploration systems exchange on abstract ports.

Each message is a small frozen dataclass, documented here once; a port that
carries one is declared with :func:`abstract_port_model` (``Value[object]``),
so the reader gets the object, never an index table. Drake copies abstract
values with ``copy.deepcopy``: messages stay small (grids of a few thousand
cells at most), and the state objects that are big and never changed in
place travel in a :class:`Shared` box.

Units are SI (metres, seconds, radians); cells are (row, col) of the
planning grid, rows along world +y and columns along world +x.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import Value


def abstract_port_model(message) -> Value:
    """The model value of an abstract port carrying ``message``'s type."""
    return Value[object](message)


class Shared:
    """A box whose deep copy shares its payload.

    Drake deep-copies abstract state on every unrestricted update and on
    ``Context.Clone``; a payload that is never mutated in place (a fitted
    GP, a trajectory) can then be shared by all copies safely. Whoever
    changes it builds a new payload and a new box.
    """

    __slots__ = ("value",)

    def __init__(self, value=None):
        self.value = value

    def __deepcopy__(self, memo):
        return Shared(self.value)


@dataclass(frozen=True)
class TouchEvent:
    """A confirmed contact, latched by the detector until the next one.

    Attributes:
        count: contacts confirmed so far (1, 2, ...); 0: none yet.
        frame: sample index of the frame that confirmed it.
        time: its sample time (s).
        pad: index of the deciding pad.
        log_p_occ, log_p_emp: the sensor model of that frame (Eq. 3).
        p_WC: contact point in world (m): the pressure-weighted centroid of
            the fired taxels, NaN when the pad's pose was not available.
        n_W: the deciding pad's outward normal in world (unit), pointing from
            the finger to what it touched; NaN with ``p_WC``.
    """

    count: int = 0
    frame: int = -1
    time: float = math.nan
    pad: int = -1
    log_p_occ: float = 0.0
    log_p_emp: float = 0.0
    p_WC: tuple = (math.nan, math.nan, math.nan)
    n_W: tuple = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class HapticReading:
    """The contact detector's verdict on the current tactile frame (Sec. IV-B).

    Attributes:
        calibrated: the noise profiles are fitted; before, nothing is evidence.
        contact: z_t, some pad's Mahalanobis distance exceeded phi (Eq. 1) in
            enough consecutive frames.
        log_p_occ: log P(h | occ) of the deciding pad (Eq. 3).
        log_p_emp: log P(h | emp) of the deciding pad (Eq. 3). Kept in log
            space: for a hard press P(h | emp) underflows to 0 in linear space.
        frame: sample index of the tactile frame judged (-1 before any).
        pad: index of the deciding pad (-1 when there is no contact).
        last_touch: the latest confirmed contact, kept until the next one,
            so that a reader polling slower than the sensor loses none.
    """

    calibrated: bool = False
    contact: bool = False
    log_p_occ: float = 0.0
    log_p_emp: float = 0.0
    frame: int = -1
    pad: int = -1
    last_touch: TouchEvent = TouchEvent()


@dataclass(frozen=True)
class HapticMeasurement:
    """One haptic measurement z_t of one planning cell, for Eq. 2.

    Attributes:
        seq: 1, 2, ... in the order taken; 0 means "none yet".
        cell: (row, col) of the planning cell measured.
        contact: z_t = occ.
        log_p_occ: log P(z_t | occ).
        log_p_emp: log P(z_t | emp).
        time: simulated time of the measurement (s).
    """

    seq: int = 0
    cell: tuple = (0, 0)
    contact: bool = False
    log_p_occ: float = 0.0
    log_p_emp: float = 0.0
    time: float = 0.0


@dataclass(frozen=True)
class PlannedPath:
    """The cells the finger still has to sweep, in order (K x 2 int array)."""

    cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))

    def __len__(self) -> int:
        return len(self.cells)


@dataclass(frozen=True)
class PlannerStatus:
    """Counters of the exploration (Algorithm 1).

    Attributes:
        done: no reachable unknown cell is left, or the budget is spent.
        seq: sequence number of the last measurement.
        n_measurements, n_contacts, n_replans, n_unreachable, n_blocked:
            measurements taken, of them contacts; plans made; cells found out
            of the arm's reach; moves stopped by contact off the pads.
    """

    done: bool = False
    seq: int = 0
    n_measurements: int = 0
    n_contacts: int = 0
    n_replans: int = 0
    n_unreachable: int = 0
    n_blocked: int = 0


@dataclass(frozen=True)
class FingertipTarget:
    """Where the exploring fingertip must go.

    Attributes:
        p_WF: fingertip position in world (m), NaN while there is none.
        yaw: direction of travel about world +z (rad); the pads face it.
        approach: the target is a cell to place the finger in, not to measure
            (the arm's first cell): reach it from above, clear of the objects.
        speed_scale: the sweep into it at this fraction of the controller's
            tip speed, in (0, 1] (a gentler pass beside a believed object);
            not part of the target's identity (``same_as``).
    """

    p_WF: tuple = (math.nan, math.nan, math.nan)
    yaw: float = 0.0
    approach: bool = False
    speed_scale: float = 1.0

    def is_set(self) -> bool:
        return all(map(math.isfinite, self.p_WF))

    def same_as(self, other: FingertipTarget, tol: float = 1e-6, yaw_tol: float = 1e-3) -> bool:
        if not (self.is_set() and other.is_set()):
            return False
        # plain floats: the controller asks this at every tick (numpy on three numbers: 5.5 us, this 2.6)
        d = max(abs(float(a) - float(b)) for a, b in zip(self.p_WF, other.p_WF, strict=True))
        dyaw = math.remainder(self.yaw - other.yaw, 2.0 * math.pi)
        return d < tol and abs(dyaw) < yaw_tol and self.approach == other.approach


class MotionStatus(enum.Enum):
    """What the fingertip controller is doing with the current target."""

    IDLE = "idle"              # no target yet
    MOVING = "moving"          # planned, on the way
    AT_TARGET = "at_target"    # the move is over and the tip is within tolerance
    IK_FAILED = "ik_failed"    # no plan reaches the target
    STOPPED = "stopped"        # the reflex stopped the arm at a new contact (pads or arm)
    TORQUE_CONTACT = "torque_contact"  # stopped by a contact the pads missed, which the joint torques
                                       # place at the fingertip: an obstacle where the force came from
    BLOCKED = "blocked"        # stopped on the way: something the pads do not face


@dataclass(frozen=True)
class ControllerStatus:
    """The fingertip controller's report on the target it was given.

    Attributes:
        status: see :class:`MotionStatus`.
        target: the target this report is about.
        reason: one line saying why, for IK_FAILED and BLOCKED; else empty.
        p_WC: for a reflex stop (STOPPED, TORQUE_CONTACT), where the joint
            torques place the obstacle (m, world): the fingertip plus 2 cm
            against the contact force, NaN when the torques do not point at
            the fingertip or its horizontal part is within the sensor's noise
            (``planning.torque_contact``).
        n_WC: with ``p_WC``, the horizontal unit direction from the
            fingertip to the obstacle (against the contact force); else NaN.
    """

    status: MotionStatus = MotionStatus.IDLE
    target: FingertipTarget = FingertipTarget()
    reason: str = ""
    p_WC: tuple = (math.nan, math.nan, math.nan)
    n_WC: tuple = (math.nan, math.nan, math.nan)

    def about(self, target: FingertipTarget) -> bool:
        """Is this report about ``target``?"""
        return self.target.same_as(target)


@dataclass(frozen=True)
class GridBelief:
    """An occupancy grid's belief, P(s_i = occ | z_1..t) (Eq. 2).

    Attributes:
        prob: P(occ) per cell (rows x cols).
        known: cells observed at least once (bool, rows x cols).
        version: -1 before vision; then the seq of the last measurement in it.
        relooks: re-look views applied since vision (a re-look changes the
            grid without a measurement).
    """

    prob: np.ndarray = field(default_factory=lambda: np.full((1, 1), 0.5))
    known: np.ndarray = field(default_factory=lambda: np.zeros((1, 1), dtype=bool))
    version: int = -1
    relooks: int = 0

    @property
    def ready(self) -> bool:
        return self.version >= 0


@dataclass(frozen=True)
class GpPrediction:
    """The GP's prediction of the planning grid (Eqs. 4-7).

    Attributes:
        mean: latent mean f (Eq. 4), rows x cols.
        variance: latent predictive variance (Eq. 5), >= 0.
        probability: P(occ) = Phi(f) (Eq. 7).
        version: the grid version it reflects (-1: none yet).
        relooks: the grid's re-look count it reflects.
    """

    mean: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))
    variance: np.ndarray = field(default_factory=lambda: np.ones((1, 1)))
    probability: np.ndarray = field(default_factory=lambda: np.full((1, 1), 0.5))
    version: int = -1
    relooks: int = 0
