"""CloudAggregator: labelled clouds of several views merged in world and cleaned."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from scenex_drake.errors import ScenexError
from scenex_drake.vision.projection import remove_outliers, voxel_downsample

POINT_WIDTH = 8  # [x, y, z, r, g, b, label, view]


class CloudAggregator(LeafSystem):
    """Appends the current labelled cloud on each (forced) discrete update.

    Incoming points are thinned to one per ``voxel`` cube and stored in a
    fixed-capacity discrete state vector (so the merged cloud is copied as
    plain doubles, not deep-copied as a Python object). The output is the
    merged cloud after statistical outlier removal (Sec. III: "once
    aggregated, the whole point cloud is cleaned").

    Input ports:
        labelled_points: ndarray (N, 8) [x, y, z (m, world), r, g, b (0..1),
            label, view], e.g. Segmentation's output.

    Output ports:
        merged_points: ndarray (M, 8), same layout, all views so far, cleaned.
        point_count: BasicVector(1), stored points (before cleaning).
    """

    def __init__(self, capacity: int = 300_000, voxel: float = 0.002, outlier_k: int = 8,
                 outlier_std_ratio: float = 2.0, name: str = "cloud_aggregator"):
        super().__init__()
        self.set_name(name)
        if capacity < 1 or not voxel > 0:
            raise ScenexError("cloud aggregator needs capacity >= 1 point and voxel > 0 m")
        self.capacity, self.voxel = int(capacity), float(voxel)
        self.outlier_k, self.outlier_std_ratio = int(outlier_k), float(outlier_std_ratio)
        self._in = self.DeclareAbstractInputPort("labelled_points", AbstractValue.Make(np.zeros((0, POINT_WIDTH))))
        self._points = self.DeclareDiscreteState(np.zeros(self.capacity * POINT_WIDTH))
        self._count = self.DeclareDiscreteState(1)
        self.DeclareForcedDiscreteUpdateEvent(self._append)
        deps = {self.discrete_state_ticket(self._points), self.discrete_state_ticket(self._count)}
        self.DeclareAbstractOutputPort("merged_points", lambda: AbstractValue.Make(np.zeros((0, POINT_WIDTH))),
                                       self._calc_merged, prerequisites_of_calc=deps)
        self.DeclareStateOutputPort("point_count", self._count)

    def _append(self, context, discrete_state):
        new = np.asarray(self._in.Eval(context), float).reshape(-1, POINT_WIDTH)
        new = new[np.all(np.isfinite(new[:, :3]), axis=1)]
        if len(new):
            new = new[voxel_downsample(new, self.voxel)]
        n = int(context.get_discrete_state(self._count).get_value()[0])
        if n + len(new) > self.capacity:
            raise ScenexError(f"cloud aggregator capacity of {self.capacity} points exceeded "
                              f"({n} stored + {len(new)} new); raise capacity or voxel")
        x = context.get_discrete_state(self._points).get_value().copy()
        x[n * POINT_WIDTH:(n + len(new)) * POINT_WIDTH] = new.ravel()
        discrete_state.set_value(self._points, x)
        discrete_state.set_value(self._count, np.array([float(n + len(new))]))

    def _calc_merged(self, context, output):
        n = int(context.get_discrete_state(self._count).get_value()[0])
        pts = context.get_discrete_state(self._points).get_value()[: n * POINT_WIDTH].reshape(n, POINT_WIDTH)
        output.set_value(pts[remove_outliers(pts, self.outlier_k, self.outlier_std_ratio)].copy())
