"""FixationSequencer: the vision phase in simulated time (Algorithm 1: look first, then touch)."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from scenex_drake.errors import ScenexError
from scenex_drake.vision import sequencing as sq
from scenex_drake.vision.stereo import StereoView

log = logging.getLogger("scenex_drake.vision")


class FixationSequencer(LeafSystem):
    """Drives the head through its looks and triggers each capture once it has settled.

    The pan/tilt command ramps to each look (the station's joint controller
    follows it: no teleport); once the head has settled, one capture is
    requested (StereoDepth samples, Segmentation segments, GridProjection
    projects, each on its own tick); when that view is projected the next
    look begins. With ``plan``, the looks after the first one come from
    ``plan(stereo_view)`` evaluated on the first view (attention on the wide
    look). The logic is ``vision.sequencing``; this system holds its state
    (abstract, small) and ticks it every ``period`` s.

    Input ports:
        head_state: BasicVector(4) [pan, tilt (rad), pan rate, tilt rate (rad/s)].
        view_count: BasicVector(1), views projected so far (GridProjection).
        stereo_view: StereoView (abstract), the last stereo sample (for ``plan``).
        relook_request: BasicVector(4) [requests so far, p_WFix (m, W)]; optional
            (only with ``aim``). A count ahead of the re-looks taken appends one
            look at p_WFix (a re-look during touch, e.g. at the touched region).

    Output ports:
        head_position: BasicVector(2), the (pan, tilt) command (rad).
        capture_request: BasicVector(1), captures requested so far.
        fixation: BasicVector(5) [p_WFix (m, W; NaN = optical axis), k
            (-1 = wide look), fovea radius (m; 0 = default)] of the current
            look: the Segmentation's ``fixation`` input.
        vision_done: BasicVector(1), 1 once every look is projected.
        sequence: SequencerState (abstract), for logs and metrics.
    """

    def __init__(self, looks, pan_tilt0, plan=None, params: sq.SequencerParams = sq.SequencerParams(),
                 period: float = 0.01, name: str = "fixation_sequencer", aim=None):
        super().__init__()
        self.set_name(name)
        if not period > 0:
            raise ScenexError(f"fixation sequencer period must be > 0 s, got {period}")
        self.params, self.period, self._plan = params, float(period), plan
        self._head = self.DeclareVectorInputPort("head_state", 4)
        self._views = self.DeclareVectorInputPort("view_count", 1)
        self._view = self.DeclareAbstractInputPort("stereo_view", AbstractValue.Make(
            StereoView(np.zeros((1, 1, 3), np.uint8), np.full((1, 1), np.nan, np.float32), np.full((1, 1, 3), np.nan),
                       np.eye(4))))
        self._state = self.DeclareAbstractState(AbstractValue.Make(sq.start(looks, pan_tilt0)))
        self._aim = aim  # p_WFix (3,) -> (pan, tilt) in rad, within the head's range
        self._relook = self.DeclareVectorInputPort("relook_request", 4) if aim is not None else None
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._tick)
        deps = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("head_position", 2, self._calc_command, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("capture_request", 1,
                                     lambda c, o: o.SetAtIndex(0, self.state_of(c).captures),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("fixation", 5, self._calc_fixation, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("vision_done", 1, lambda c, o: o.SetAtIndex(0, float(self.state_of(c).done)),
                                     prerequisites_of_calc=deps)
        self.DeclareStateOutputPort("sequence", self._state)

    def state_of(self, context) -> sq.SequencerState:
        """The SequencerState held in this system's ``context``."""
        return context.get_abstract_state(self._state).get_value()

    def request_looks(self, context, looks) -> None:
        """Appends ``looks`` (sequencing.Look) to the sequence in ``context``: re-looks.

        ``vision_done`` drops to 0 until they are made. (In the closed loop the
        planner asks through the ``relook_request`` port instead; each view
        reaches the GridEstimator as GridProjection's ``view_evidence``.)
        """
        context.get_mutable_abstract_state(int(self._state)).set_value(sq.add_looks(self.state_of(context), looks))

    def _tick(self, context, state):
        s = self.state_of(context)
        if self._relook is not None and self._relook.HasValue(context):
            req = self._relook.Eval(context)
            if req[0] > s.relooks:
                p = tuple(float(v) for v in req[1:4])
                look = sq.Look(tuple(float(v) for v in self._aim(p)), p, len(s.looks))
                s = replace(sq.add_looks(s, [look]), relooks=int(req[0]))
                state.get_mutable_abstract_state(self._state).set_value(s)
        if s.done:
            return
        x = self._head.Eval(context)
        views = int(self._views.Eval(context)[0])
        plan = (lambda: self._plan(self._view.Eval(context))) if self._plan is not None else None
        new = sq.step(s, context.get_time(), self.period, x[:2], x[2:], views, self.params, plan)
        if new.timeouts > s.timeouts:
            log.warning("vision: look %d did not settle within %.1f s; captured anyway", s.current,
                        self.params.timeout)
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _calc_command(self, context, output: BasicVector):
        output.SetFromVector(np.asarray(self.state_of(context).command, float))

    def _calc_fixation(self, context, output: BasicVector):
        look = self.state_of(context).look()
        output.SetFromVector(look.fixation_vector() if look is not None else np.r_[np.full(3, np.nan), -1.0, 0.0])
