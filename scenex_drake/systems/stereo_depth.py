"""StereoDepth: a stereo pair's colour images → world point cloud (SGBM)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageLabel16I, ImageRgba8U

from scenex_drake.vision.stereo import (
    CameraIntrinsics,
    SgbmParams,
    StereoView,
    disparity_to_camera_points,
    stereo_view,
    transform_points,
)


def force_discrete_update(system: LeafSystem, root_context) -> None:
    """Run ``system``'s forced discrete update now and store the result.

    Args:
        system: a subsystem of the diagram owning ``root_context`` (or the
            system itself with its own context).
        root_context: the root (diagram) context.
    """
    ctx = system.GetMyMutableContextFromRoot(root_context)
    xd = system.AllocateDiscreteVariables()
    system.CalcForcedDiscreteVariableUpdate(ctx, xd)
    ctx.SetDiscreteState(xd)


class StereoDepth(LeafSystem):
    """Semi-global matching on the left/right colour images, reprojected to world.

    The images are read only in a discrete update (forced, and periodic when
    ``period`` is given): the disparity, the left colours and the camera pose
    of that instant are stored as a discrete state vector, so evaluating the
    outputs never re-renders (RgbdSensor renders on every evaluation).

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

    ``excluded_labels`` (render label values, e.g. body indices) mark objects
    excluded from visual observation (the paper's hidden object): they are
    rendered, so they occlude, but their pixels get no disparity and give no
    evidence. Reading the renderer's label image is a staging device for this
    one purpose only; nothing else in the vision chain uses ground truth.

    Output ports:
        point_cloud: ndarray (N, 6) [x, y, z (m, world), r, g, b (0..1)] of the
            valid disparities of the last sample (empty before any sample).
        stereo_view: StereoView of the last sample (disparity image in px,
            world points per pixel, colours, X_WC), for the segmentation.
        sample_count: BasicVector(1), samples taken so far.
    """

    def __init__(self, intrinsics: CameraIntrinsics, baseline: float, params: SgbmParams = SgbmParams(),
                 period: float | None = None, max_depth: float = 2.5, excluded_labels=(),
                 triggered: tuple | None = None, name: str = "stereo_depth"):
        super().__init__()
        self.set_name(name)
        self.intrinsics, self.baseline, self.params, self.max_depth = intrinsics, float(baseline), params, max_depth
        h, w = intrinsics.height, intrinsics.width
        self._hw = (h, w)
        self._left = self.DeclareAbstractInputPort("left_color_image", AbstractValue.Make(ImageRgba8U(w, h)))
        self._right = self.DeclareAbstractInputPort("right_color_image", AbstractValue.Make(ImageRgba8U(w, h)))
        self._X_WC = self.DeclareAbstractInputPort("X_WC_left", AbstractValue.Make(RigidTransform()))
        self.excluded_labels = np.array(sorted(int(v) for v in excluded_labels), np.int64)
        self._label = None
        if len(self.excluded_labels):
            self._label = self.DeclareAbstractInputPort("left_label_image", AbstractValue.Make(ImageLabel16I(w, h)))
        # [disparity (h*w, NaN invalid) | rgb (h*w*3) | X_WC (16, row-major) | excluded (h*w, 0/1)]
        init = np.concatenate([np.full(h * w, np.nan), np.zeros(3 * h * w), np.eye(4).ravel(), np.zeros(h * w)])
        self._view = self.DeclareDiscreteState(init)
        self._count = self.DeclareDiscreteState(1)
        self.DeclareForcedDiscreteUpdateEvent(self._sample)
        if period is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self._request = None
        if triggered is not None:
            self._request = self.DeclareVectorInputPort("capture_request", 1)
            self.DeclarePeriodicDiscreteUpdateEvent(triggered[0], triggered[1], self._sample_on_request)
        deps = {self.discrete_state_ticket(self._view)}
        self.DeclareAbstractOutputPort("point_cloud", lambda: AbstractValue.Make(np.zeros((0, 6))),
                                       self._calc_cloud, prerequisites_of_calc=deps)
        self.DeclareAbstractOutputPort("stereo_view", lambda: AbstractValue.Make(self._empty_view()),
                                       self._calc_view, prerequisites_of_calc=deps)
        self.DeclareStateOutputPort("sample_count", self._count)

    def _empty_view(self) -> StereoView:
        h, w = self._hw
        return StereoView(np.zeros((h, w, 3), np.uint8), np.full((h, w), np.nan, np.float32),
                          np.full((h, w, 3), np.nan), np.eye(4), np.zeros((h, w), bool))

    def _sample(self, context, discrete_state):
        left = self._left.Eval(context).data
        right = self._right.Eval(context).data
        X_WC = self._X_WC.Eval(context).GetAsMatrix4()
        excluded = None
        if self._label is not None:
            excluded = np.isin(self._label.Eval(context).data[:, :, 0], self.excluded_labels)
        sv = stereo_view(left, right, self.intrinsics, self.baseline, X_WC, self.params, self.max_depth, excluded)
        ex = np.zeros(self._hw[0] * self._hw[1]) if excluded is None else excluded.ravel().astype(float)
        discrete_state.set_value(self._view, np.concatenate([sv.disparity.ravel().astype(float),
                                                              sv.rgb.ravel().astype(float), X_WC.ravel(), ex]))
        discrete_state.set_value(self._count, context.get_discrete_state(self._count).get_value() + 1)

    def _sample_on_request(self, context, discrete_state):
        # the images are only read (rendered) when a capture was requested
        if self._request.Eval(context)[0] > context.get_discrete_state(self._count).get_value()[0]:
            self._sample(context, discrete_state)

    def view_from_context(self, context) -> StereoView:
        """The stored sample of this system's ``context`` as a StereoView."""
        h, w = self._hw
        x = context.get_discrete_state(self._view).get_value()
        disp = x[: h * w].reshape(h, w).astype(np.float32)
        rgb = x[h * w: 4 * h * w].reshape(h, w, 3).astype(np.uint8)
        X_WC = x[4 * h * w: 4 * h * w + 16].reshape(4, 4).copy()  # get_value() aliases the context memory
        excluded = x[4 * h * w + 16:].reshape(h, w) > 0.5
        p_W = transform_points(X_WC, disparity_to_camera_points(disp, self.intrinsics, self.baseline))
        p_W[~np.isfinite(disp)] = np.nan
        return StereoView(rgb, disp, p_W, X_WC, excluded)

    def _calc_view(self, context, output):
        output.set_value(self.view_from_context(context))

    def _calc_cloud(self, context, output):
        p, rgb = self.view_from_context(context).cloud()
        output.set_value(np.column_stack([p, rgb / 255.0]))
