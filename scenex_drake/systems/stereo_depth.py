"""StereoDepth: a stereo pair's colour images → world point cloud (SGBM)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from scenex_drake.errors import ScenexError
from scenex_drake.systems.messages import Shared
from scenex_drake.vision.stereo import (
    CameraIntrinsics,
    SgbmParams,
    StereoView,
    disparity_to_camera_points,
    stereo_view,
    transform_points,
)


def force_update(system: LeafSystem, root_context) -> None:
    """Run ``system``'s forced state updates (unrestricted, then discrete) now and store them.

    Args:
        system: a subsystem of the diagram owning ``root_context`` (or the
            system itself with its own context).
        root_context: the root (diagram) context.
    """
    system.ExecuteForcedEvents(system.GetMyMutableContextFromRoot(root_context), publish=False)


def frozen(*arrays: np.ndarray) -> None:
    """Marks ``arrays`` read-only: payloads shared between context copies (``Shared``)."""
    for a in arrays:
        if a is not None:
            a.setflags(write=False)


class StereoDepth(LeafSystem):
    """Semi-global matching on the left/right colour images, reprojected to world.

    The images are read only in a state update (forced, and periodic when
    ``period`` is given): the StereoView of that instant (disparity, left
    colours, world points, camera pose) is stored in the context, so
    evaluating the outputs never re-renders (RgbdSensor renders on every
    evaluation). The view is abstract state holding a read-only snapshot
    (``Shared``), not a discrete vector: Drake copies a leaf's whole discrete
    state twice per event of that leaf, and the 640x480 view (1.5 M doubles)
    at the 10 ms request check cost 2.6 ms of CPU per event, about a fifth
    of the closed loop; a shared snapshot is copied by reference.

    Input ports:
        left_color_image: ImageRgba8U, left camera colour image.
        right_color_image: ImageRgba8U, right camera (at +baseline along the
            left camera's x axis, parallel optical axes).
        X_WC_left: RigidTransform, left camera pose in world (m).
        capture_request: BasicVector(1), captures requested so far; only with
            ``triggered`` = (period, offset): every ``period`` s a sample is
            taken when more captures were requested than samples taken.
        left_label_image: ImageLabel16I, the renderer's labels of the left
            image; only with ``excluded_labels``.
        left_depth_image: ImageDepth32F (m), the renderer's depth of the left
            image, evaluated (rendered) only when an occluding object is in
            view and read at its pixels only; only with ``excluded_labels``;
            unconnected = no ``excluded_p_W``.

    ``excluded_labels`` (render label values, e.g. body indices) mark objects
    excluded from visual observation (the paper's hidden object): they are
    rendered, so they occlude, but their pixels get no disparity and give no
    evidence. With the depth connected, the view also keeps the surface
    points of the ``occluding_labels`` among them (default: all;
    ``StereoView.excluded_p_W``), so the table seen under a hidden object's
    overhang is not taken for free space: a hidden object hides the table
    under it, as an occluded one would. The robot's own links are excluded
    but not occluding: the grid maps the objects, not the robot, so the table
    seen under the hand or the arm is free. Reading the renderer's labels and
    depth is a staging device for this one purpose only; nothing else in the
    vision chain uses ground truth.

    Output ports:
        point_cloud: ndarray (N, 6) [x, y, z (m, world), r, g, b (0..1)] of the
            valid disparities of the last sample (empty before any sample).
        stereo_view: StereoView of the last sample (disparity image in px,
            world points per pixel, colours, X_WC, the excluded pixels and the
            occluding objects' surface points), for the segmentation and the
            grid projection.
        sample_count: BasicVector(1), samples taken so far.
    """

    def __init__(self, intrinsics: CameraIntrinsics, baseline: float, params: SgbmParams = SgbmParams(),
                 period: float | None = None, max_depth: float = 2.5, excluded_labels=(),
                 triggered: tuple | None = None, name: str = "stereo_depth", occluding_labels=None):
        super().__init__()
        self.set_name(name)
        self.intrinsics, self.baseline, self.params, self.max_depth = intrinsics, float(baseline), params, max_depth
        h, w = intrinsics.height, intrinsics.width
        self._hw = (h, w)
        self._left = self.DeclareAbstractInputPort("left_color_image", AbstractValue.Make(ImageRgba8U(w, h)))
        self._right = self.DeclareAbstractInputPort("right_color_image", AbstractValue.Make(ImageRgba8U(w, h)))
        self._X_WC = self.DeclareAbstractInputPort("X_WC_left", AbstractValue.Make(RigidTransform()))
        self.excluded_labels = np.array(sorted(int(v) for v in excluded_labels), np.int64)
        self.occluding_labels = (self.excluded_labels if occluding_labels is None
                                 else np.array(sorted(int(v) for v in occluding_labels), np.int64))
        if not np.isin(self.occluding_labels, self.excluded_labels).all():
            raise ScenexError(f"{name}: occluding_labels {self.occluding_labels.tolist()} must be among "
                              f"excluded_labels {self.excluded_labels.tolist()} (a visible object's table "
                              "is seen, not hidden)")
        self._label = self._depth = None
        if len(self.excluded_labels):
            self._label = self.DeclareAbstractInputPort("left_label_image", AbstractValue.Make(ImageLabel16I(w, h)))
            self._depth = self.DeclareAbstractInputPort("left_depth_image", AbstractValue.Make(ImageDepth32F(w, h)))
        self._view = self.DeclareAbstractState(AbstractValue.Make(Shared(self._empty_view())))
        self._count = self.DeclareDiscreteState(1)
        self.DeclareForcedUnrestrictedUpdateEvent(self._sample)
        if period is not None:
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._sample)
        self._request = None
        if triggered is not None:
            self._request = self.DeclareVectorInputPort("capture_request", 1)
            self.DeclarePeriodicUnrestrictedUpdateEvent(triggered[0], triggered[1], self._sample_on_request)
        deps = {self.abstract_state_ticket(self._view)}
        self.DeclareAbstractOutputPort("point_cloud", lambda: AbstractValue.Make(np.zeros((0, 6))),
                                       self._calc_cloud, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort("stereo_view", lambda: AbstractValue.Make(self._empty_view()),
                                       self._calc_view, prerequisites_of_calc=deps)
        self.DeclareStateOutputPort("sample_count", self._count)

    def _empty_view(self) -> StereoView:
        h, w = self._hw
        view = StereoView(np.zeros((h, w, 3), np.uint8), np.full((h, w), np.nan, np.float32),
                          np.full((h, w, 3), np.nan), np.eye(4), np.zeros((h, w), bool))
        frozen(view.rgb, view.disparity, view.p_W, view.X_WC, view.excluded)
        return view

    def _sample(self, context, state):
        left = self._left.Eval(context).data
        right = self._right.Eval(context).data
        X_WC = self._X_WC.Eval(context).GetAsMatrix4()
        excluded = depth = occluding = None
        if self._label is not None:
            labels = self._label.Eval(context).data[:, :, 0]
            excluded = np.isin(labels, self.excluded_labels)
            occluding = np.isin(labels, self.occluding_labels)
            if occluding.any() and self._depth.HasValue(context):  # rendering the depth costs a render
                depth = self._depth.Eval(context).data[:, :, 0]
        sv = stereo_view(left, right, self.intrinsics, self.baseline, X_WC, self.params, self.max_depth, excluded,
                         depth, occluding)
        disp = sv.disparity.astype(np.float32)
        rgb = sv.rgb.astype(np.uint8)
        X_WC = np.array(X_WC, float)
        excluded = np.zeros(self._hw, bool) if excluded is None else np.asarray(excluded, bool).copy()
        # the points from the stored float32 disparity, as every consumer of this view sees it
        p_W = transform_points(X_WC, disparity_to_camera_points(disp, self.intrinsics, self.baseline))
        p_W[~np.isfinite(disp)] = np.nan
        hidden = sv.excluded_p_W
        frozen(rgb, disp, p_W, X_WC, excluded, hidden)
        state.get_mutable_abstract_state(self._view).set_value(
            Shared(StereoView(rgb, disp, p_W, X_WC, excluded, hidden)))
        count = state.get_mutable_discrete_state(self._count)
        count.set_value(context.get_discrete_state(self._count).get_value() + 1)
        return EventStatus.Succeeded()

    def _sample_on_request(self, context, state):
        # the images are only read (rendered) when a capture was requested
        if self._request.Eval(context)[0] > context.get_discrete_state(self._count).get_value()[0]:
            return self._sample(context, state)
        return EventStatus.DidNothing()

    def view_from_context(self, context) -> StereoView:
        """The stored sample of this system's ``context`` (read-only arrays)."""
        return context.get_abstract_state(self._view).get_value().value

    def _calc_view(self, context, output):
        output.set_value(self.view_from_context(context))

    def _calc_cloud(self, context, output):
        p, rgb = self.view_from_context(context).cloud()
        output.set_value(np.column_stack([p, rgb / 255.0]))
