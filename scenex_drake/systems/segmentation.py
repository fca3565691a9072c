"""Segmentation: figure / background / supporting surface of one fixated view."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from scenex_drake.errors import ScenexError
from scenex_drake.systems.messages import Shared
from scenex_drake.systems.stereo_depth import frozen
from scenex_drake.vision import segmentation as seg
from scenex_drake.vision.pipeline import labelled_cloud
from scenex_drake.vision.stereo import CameraIntrinsics, StereoView

log = logging.getLogger("scenex_drake.vision")


class Segmentation(LeafSystem):
    """Björkman–Kragic figure/ground/plane segmentation around the fixation.

    Runs in a state update (forced, and periodic with ``period`` and
    ``offset`` when ``period`` is given) on the current stereo view and stores
    the label image in the context (a read-only snapshot in abstract state,
    copied by reference, for the reason given in ``StereoDepth``); one object
    hypothesis per fixation. Simultaneous updates read the old state, so a
    periodic segmentation should run after (``offset`` > 0) the stereo sample
    it uses.
    ``labelled_points`` pairs the stored labels with the *current* stereo
    view: update both together.

    Input ports:
        stereo_view: StereoView (abstract), e.g. StereoDepth's output.
        fixation: BasicVector(5): the fixation point p_WFix in world (m;
            NaN = the image centre, i.e. along the optical axis), the object
            index k of this fixation's hypothesis (k < 0: a wide view, not
            segmented) and the foveal radius (m; <= 0 or NaN = the default).

    With ``triggered`` = (period, offset), an input ``stereo_count``
    (BasicVector(1), StereoDepth's ``sample_count``) is checked every
    ``period`` s and a new stereo sample is segmented once.

    A fixation that finds nothing to segment (no object near the fixation
    point, too few stereo points) logs one warning naming the fixation and
    leaves every pixel UNSEEN; the run goes on.

    Output ports:
        label_image: ndarray (H, W) int8 of segmentation labels (FIGURE=0,
            BACKGROUND=1, SURFACE=2, UNSEEN=-1) of the last update.
        labelled_points: ndarray (N, 8) [x, y, z (m, world), r, g, b (0..1),
            label, view]: the valid segmented pixels of the current stereo
            view; label = 0 background, 1 supporting surface, 2 + k object k.
        segment_count: BasicVector(1), segmentations run so far.
        found: BasicVector(1), 1 if the last segmentation found an object.
        objects_found: BasicVector(1), segmentations so far that found one.
    """

    def __init__(self, intrinsics: CameraIntrinsics, baseline: float,
                 params: seg.SegmentationParams = seg.SegmentationParams(), period: float | None = None,
                 offset: float = 0.0, triggered: tuple | None = None, name: str = "segmentation",
                 support_z: float | None = None, support_tolerance: float = 0.01):
        """``support_z``: world height (m) of the supporting surface (the table top), or None;
        the initial plane is fitted to pixels within ``support_tolerance`` (m) of it
        (``vision.segmentation.segment``'s ``support``)."""
        super().__init__()
        self.set_name(name)
        self.support_z = None if support_z is None else float(support_z)
        self.support_tolerance = float(support_tolerance)
        self.intrinsics, self.baseline, self.params = intrinsics, float(baseline), params
        h, w = intrinsics.height, intrinsics.width
        self._hw = (h, w)
        self._view = self.DeclareAbstractInputPort("stereo_view", AbstractValue.Make(
            StereoView(np.zeros((h, w, 3), np.uint8), np.full((h, w), np.nan, np.float32),
                       np.full((h, w, 3), np.nan), np.eye(4))))
        self._fix = self.DeclareVectorInputPort("fixation", 5)
        unseen = np.full((h, w), seg.UNSEEN, np.int8)
        frozen(unseen)
        self._labels = self.DeclareAbstractState(AbstractValue.Make(Shared(unseen)))
        # [object index, segmentations run, found (0/1), fixations that found an object]
        self._meta = self.DeclareDiscreteState(np.zeros(4))
        self.DeclareForcedUnrestrictedUpdateEvent(self._segment)
        if period is not None:
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._segment)
        self._stereo_count = None
        if triggered is not None:
            self._stereo_count = self.DeclareVectorInputPort("stereo_count", 1)
            self.DeclarePeriodicUnrestrictedUpdateEvent(triggered[0], triggered[1], self._segment_new_sample)
        labels_ticket = self.abstract_state_ticket(self._labels)
        self.DeclareAbstractOutputPort("label_image", lambda: AbstractValue.Make(np.zeros((h, w), np.int8)),
                                       self._calc_labels, prerequisites_of_calc={labels_ticket})
        self.DeclareAbstractOutputPort(
            "labelled_points", lambda: AbstractValue.Make(np.zeros((0, 8))), self._calc_points,
            prerequisites_of_calc={labels_ticket, self.discrete_state_ticket(self._meta),
                                   self._view.ticket()})
        meta_ticket = {self.discrete_state_ticket(self._meta)}
        self.DeclareVectorOutputPort("segment_count", 1, self._calc_count, prerequisites_of_calc=meta_ticket)
        self.DeclareVectorOutputPort("found", 1, lambda c, o: o.SetAtIndex(0, self._meta_of(c)[2]),
                                     prerequisites_of_calc=meta_ticket)
        self.DeclareVectorOutputPort("objects_found", 1, lambda c, o: o.SetAtIndex(0, self._meta_of(c)[3]),
                                     prerequisites_of_calc=meta_ticket)

    def _meta_of(self, context) -> np.ndarray:
        return context.get_discrete_state(self._meta).get_value()

    def _segment(self, context, state):
        view: StereoView = self._view.Eval(context)
        fix = np.asarray(self._fix.Eval(context), float)
        k = int(fix[3])
        labels = np.full(self._hw, seg.UNSEEN, np.int8)
        found = False
        if k >= 0:
            params = self.params
            if np.isfinite(fix[4]) and fix[4] > 0:
                params = dataclasses.replace(params, roi_radius=float(fix[4]),
                                             init_radius=min(params.init_radius, float(fix[4])))
            where = (f"fixation {k} at ({fix[0]:.3f}, {fix[1]:.3f}, {fix[2]:.3f}) m"
                     if np.all(np.isfinite(fix[:3])) else f"fixation {k} (along the optical axis)")
            try:
                if np.all(np.isfinite(fix[:3])):
                    fix_px = seg.fixation_pixel(fix[:3], view.X_WC, self.intrinsics)
                else:
                    fix_px = np.array([self.intrinsics.cx, self.intrinsics.cy])
                support = None
                if self.support_z is not None:
                    with np.errstate(invalid="ignore"):
                        support = np.abs(view.p_W[..., 2] - self.support_z) <= self.support_tolerance
                labels = seg.segment(view.rgb, view.disparity, self.intrinsics, self.baseline, fix_px,
                                     params, support=support).labels
                found = bool(np.any(labels == seg.FIGURE))
                if not found:
                    log.warning("vision: %s segmented no object; going on", where)
            except (ScenexError, np.linalg.LinAlgError, ValueError) as exc:
                # a degenerate window (too few points, a singular covariance) is not worth a crash
                log.warning("vision: %s found nothing to segment (%s); going on", where, exc)
        labels = np.asarray(labels, np.int8).reshape(self._hw).copy()
        frozen(labels)
        state.get_mutable_abstract_state(self._labels).set_value(Shared(labels))
        meta = self._meta_of(context)
        state.get_mutable_discrete_state(self._meta).set_value(
            np.array([float(max(k, 0)), meta[1] + 1, float(found), meta[3] + found]))
        return EventStatus.Succeeded()

    def _segment_new_sample(self, context, state):
        if self._stereo_count.Eval(context)[0] > self._meta_of(context)[1]:
            return self._segment(context, state)
        return EventStatus.DidNothing()

    def _label_image(self, context) -> np.ndarray:
        """The stored label image (H, W) int8, read-only."""
        return context.get_abstract_state(self._labels).get_value().value

    def _calc_labels(self, context, output):
        output.set_value(self._label_image(context))

    def _calc_points(self, context, output):
        view = self._view.Eval(context)
        meta = context.get_discrete_state(self._meta).get_value()
        cloud = labelled_cloud(view, self._label_image(context), int(meta[0]), view_index=max(int(meta[1]) - 1, 0))
        output.set_value(cloud.as_array())

    def _calc_count(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._meta).get_value()[1])
