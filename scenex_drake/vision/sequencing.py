"""The order of the vision phase in time: point the head, let it settle, capture, next look.

A pure state machine (no Drake) stepped by ``systems.fixation_sequencer``:

``move``    the pan/tilt command ramps towards the look at ``speed`` (rad/s),
            so the joint controller never sees a step;
``settle``  wait until the head is within ``position_tolerance`` of the
            command and slower than ``velocity_tolerance`` for
            ``settle_time`` s (or ``timeout`` s passed);
``capture`` one capture is requested; wait until that many views have been
            projected, then the next look (after the first look, ``plan``
            may append the looks attention chose);
``done``    every look made.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from scenex_drake.errors import ScenexError

MOVE, SETTLE, CAPTURE, DONE = "move", "settle", "capture", "done"


@dataclass(frozen=True)
class Look:
    """One head pose to visit.

    Attributes:
        pan_tilt: (pan, tilt) command (rad).
        p_WFix: fixation point in W (m); NaN = along the optical axis.
        index: object hypothesis k of the fixation; -1 = a wide look, not segmented.
        fovea_radius: foveal window (m); 0 = the segmentation's default.
    """

    pan_tilt: tuple
    p_WFix: tuple = (float("nan"),) * 3
    index: int = 0
    fovea_radius: float = 0.0

    def fixation_vector(self) -> np.ndarray:
        """[p_WFix (3), k, fovea radius]: the Segmentation's ``fixation`` input."""
        p = np.full(3, np.nan) if self.index < 0 else np.asarray(self.p_WFix, float)
        return np.r_[p, self.index, self.fovea_radius]


@dataclass(frozen=True)
class SequencerParams:
    """Timing of the vision phase.

    Attributes:
        speed: largest rate of the pan/tilt command (rad/s).
        position_tolerance: settled when within this of the command (rad).
        velocity_tolerance: settled when slower than this (rad/s).
        settle_time: how long it must stay settled before a capture (s).
        timeout: capture anyway this long after the command arrived (s).
    """

    speed: float = 1.0
    position_tolerance: float = 0.01
    velocity_tolerance: float = 0.01
    settle_time: float = 0.1
    timeout: float = 2.0

    def __post_init__(self):
        if not (self.speed > 0 and self.position_tolerance > 0 and self.velocity_tolerance > 0
                and self.settle_time >= 0 and self.timeout > 0):
            raise ScenexError("sequencer needs speed, tolerances and timeout > 0 and settle_time >= 0")


@dataclass(frozen=True)
class SequencerState:
    """Where the vision phase is.

    Attributes:
        looks: the looks to make, in order.
        current: index of the look being made.
        phase: MOVE, SETTLE, CAPTURE or DONE.
        command: the pan/tilt command (rad).
        since: time (s) the phase began; settled_since: time the head has
            been settled since (NaN: not settled).
        captures: captures requested so far.
        planned: ``plan`` has run (it runs once, after the first look).
        timeouts: looks captured on the timeout, not settled.
        relooks: re-look requests taken so far.
    """

    looks: tuple
    current: int = 0
    phase: str = MOVE
    command: tuple = (0.0, 0.0)
    since: float = 0.0
    settled_since: float = float("nan")
    captures: int = 0
    planned: bool = False
    timeouts: int = 0
    relooks: int = 0  # re-look requests taken (``relook_request`` of the sequencer system)
    log: tuple = field(default_factory=tuple)  # (time, look index, pan, tilt) of each capture

    def __deepcopy__(self, memo):
        # frozen, of tuples and frozen Looks: Drake's copies of the abstract state at every
        # tick (100 Hz for the whole run) can share it
        return self

    @property
    def done(self) -> bool:
        return self.phase == DONE

    def look(self) -> Look | None:
        return self.looks[self.current] if self.current < len(self.looks) else None


def start(looks, pan_tilt0) -> SequencerState:
    """The state at the start: commanding the head where it is, moving to the first look."""
    looks = tuple(looks)
    return SequencerState(looks, 0, MOVE if looks else DONE, tuple(float(v) for v in pan_tilt0))


def add_looks(state: SequencerState, looks) -> SequencerState:
    """Appends looks (e.g. re-looks during touch); a finished sequence starts moving again."""
    looks = tuple(looks)
    if not looks:
        return state
    phase = MOVE if state.phase == DONE else state.phase
    return replace(state, looks=state.looks + looks, phase=phase)


def step(state: SequencerState, t: float, dt: float, q, v, views_done: int, params: SequencerParams = SequencerParams(),
         plan=None) -> SequencerState:
    """Advances the sequence by one tick.

    Args:
        state: the current state.
        t: time now (s). dt: tick length (s).
        q, v: the head's measured (pan, tilt) (rad) and rates (rad/s).
        views_done: views projected so far (all captures up to it are done).
        params: timing.
        plan: called once when the first look is projected; returns looks
            to append (attention's fixations), or None.
    """
    look = state.look()
    if state.phase == DONE or look is None:
        return replace(state, phase=DONE)
    target = np.asarray(look.pan_tilt, float)
    cmd = np.asarray(state.command, float)
    if state.phase == MOVE:
        delta = target - cmd
        reach = params.speed * dt
        cmd = target if np.max(np.abs(delta)) <= reach else cmd + delta * (reach / np.max(np.abs(delta)))
        phase = SETTLE if np.array_equal(cmd, target) else MOVE
        return replace(state, command=tuple(cmd), phase=phase, since=t if phase == SETTLE else state.since,
                       settled_since=float("nan"))
    if state.phase == SETTLE:
        ok = (np.max(np.abs(np.asarray(q, float) - target)) < params.position_tolerance
              and np.max(np.abs(np.asarray(v, float))) < params.velocity_tolerance)
        since_ok = (state.settled_since if np.isfinite(state.settled_since) else t) if ok else float("nan")
        timed_out = t - state.since >= params.timeout
        if (ok and t - since_ok >= params.settle_time) or timed_out:
            entry = (t, state.current, float(q[0]), float(q[1]))
            return replace(state, phase=CAPTURE, captures=state.captures + 1, since=t, settled_since=float("nan"),
                           timeouts=state.timeouts + int(timed_out and not ok), log=state.log + (entry,))
        return replace(state, settled_since=since_ok)
    # CAPTURE: wait for the view to reach the grid
    if views_done < state.captures:
        return state
    looks, planned = state.looks, state.planned
    if plan is not None and not planned:
        looks = looks + tuple(plan() or ())
        planned = True
    nxt = state.current + 1
    return replace(state, looks=looks, planned=planned, current=nxt, since=t,
                   phase=DONE if nxt >= len(looks) else MOVE)
