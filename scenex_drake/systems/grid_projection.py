"""GridProjection: each stereo view → one Bayes update of the table-aligned fine grid."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from scenex_drake.core.grid import CoarseFromFine, GridSpec, OccupancyGrid, TwoLevelGrid
from scenex_drake.vision import segmentation as seg
from scenex_drake.vision.projection import ProjectionParams, pack_grid, project_view, view_heights
from scenex_drake.vision.stereo import CameraIntrinsics, StereoView


class GridProjection(LeafSystem):
    """Adds the evidence of the current view to the fine grid (Fig. 2, Eq. 2).

    On each discrete update (forced, and periodic when ``period`` is given)
    the current stereo view and its segmentation make one Bayes update of the
    fine grid held in discrete state (see ``vision.projection.view_evidence``):
    the segmented object's voxels are occupied, every cell whose table
    surface the view sees is empty, cells in shadows stay as they were.

    Input ports:
        stereo_view: StereoView (abstract), e.g. StereoDepth's output.
        label_image: ndarray (H, W) int8 segmentation labels of the same view
            (FIGURE = 0 pixels are the object; UNSEEN elsewhere is fine).

    Output ports:
        vision_grid: BasicVector(2 * N_fine + 1): fine-grid log-odds
            (row-major, rows along table +y), known mask (0/1), and a ready
            flag (1 after the first projection); GridEstimator's input layout.
        coarse_grid: BasicVector(2 * N_coarse): the coarse planning grid
            derived from the fine one (TwoLevelGrid.coarse_from_fine):
            log-odds, then known mask (0/1).
        view_count: BasicVector(1), views projected so far.
        view_evidence: BasicVector(2 * N_fine + 1): the last view's own
            evidence, occupied mask (0/1), empty mask (0/1), and the number of
            that view (``view_count`` when it was projected; 0 = none): what
            a re-look during touch gives the GridEstimator.
        object_heights: BasicVector(N_fine): per fine cell (row-major), the
            top (m above the table) of the segmented objects the views saw
            above it: each view raises a cell to its object's highest point
            there and clears the cells where it sees the table (an object
            that moved away); 0 = nothing seen. What the arm keeps its links
            clear of.

    With ``triggered`` = (period, offset), every ``period`` s a view is
    projected when the input ``segment_count`` (BasicVector(1), the
    Segmentation's) is ahead of ``view_count``, and the ready flag of
    ``vision_grid`` is raised only when the input ``vision_done``
    (BasicVector(1), the FixationSequencer's) is 1: the GridEstimator takes
    the grid once, when vision is done.
    """

    def __init__(self, coarse_spec: GridSpec, factor: int, X_WT: np.ndarray, intrinsics: CameraIntrinsics,
                 params: ProjectionParams = ProjectionParams(), rule: CoarseFromFine = CoarseFromFine(),
                 period: float | None = None, triggered: tuple | None = None, name: str = "grid_projection"):
        super().__init__()
        self.set_name(name)
        self._grids = TwoLevelGrid(coarse_spec, factor)
        self.fine_spec = self._grids.fine.spec
        self.coarse_spec = coarse_spec
        self.X_WT = np.asarray(X_WT, float).copy()
        self.intrinsics = intrinsics
        self.params, self.rule = params, rule
        h, w = intrinsics.height, intrinsics.width
        nf = self.fine_spec.size
        self._view = self.DeclareAbstractInputPort("stereo_view", AbstractValue.Make(
            StereoView(np.zeros((h, w, 3), np.uint8), np.full((h, w), np.nan, np.float32),
                       np.full((h, w, 3), np.nan), np.eye(4))))
        self._labels = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(np.zeros((h, w), np.int8)))
        self._grid = self.DeclareDiscreteState(np.zeros(2 * nf + 1))
        self._count = self.DeclareDiscreteState(1)
        self._last = self.DeclareDiscreteState(np.zeros(2 * nf + 1))
        self._heights = self.DeclareDiscreteState(np.zeros(nf))
        self.DeclareForcedDiscreteUpdateEvent(self._project)
        if period is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._project)
        self._segments = self._done = None
        if triggered is None:
            self.DeclareStateOutputPort("vision_grid", self._grid)
        else:
            self._segments = self.DeclareVectorInputPort("segment_count", 1)
            self._done = self.DeclareVectorInputPort("vision_done", 1)
            self.DeclarePeriodicDiscreteUpdateEvent(triggered[0], triggered[1], self._project_new_view)
            self.DeclareVectorOutputPort("vision_grid", 2 * nf + 1, self._calc_gated,
                                         prerequisites_of_calc={self.discrete_state_ticket(self._grid),
                                                                self._done.ticket()})
        self.DeclareVectorOutputPort("coarse_grid", 2 * coarse_spec.size, self._calc_coarse,
                                     prerequisites_of_calc={self.discrete_state_ticket(self._grid)})
        self.DeclareStateOutputPort("view_count", self._count)
        self.DeclareStateOutputPort("view_evidence", self._last)
        self.DeclareStateOutputPort("object_heights", self._heights)

    def _project(self, context, discrete_state):
        grid = self.fine_grid_from_context(context)
        view = self._view.Eval(context)
        figure = np.asarray(self._labels.Eval(context)) == seg.FIGURE
        occupied, empty = project_view(grid, view, figure, self.X_WT, self.intrinsics, self.params)
        count = context.get_discrete_state(self._count).get_value()[0] + 1
        discrete_state.set_value(self._grid, np.concatenate([pack_grid(grid), [1.0]]))
        discrete_state.set_value(self._count, [count])
        discrete_state.set_value(self._last, np.concatenate([occupied.ravel(), empty.ravel(), [count]]).astype(float))
        heights = np.maximum(context.get_discrete_state(self._heights).get_value(),
                             view_heights(view, figure, self.X_WT, self.fine_spec, self.params).ravel())
        discrete_state.set_value(self._heights, np.where(empty.ravel(), 0.0, heights))

    def _project_new_view(self, context, discrete_state):
        if self._segments.Eval(context)[0] > context.get_discrete_state(self._count).get_value()[0]:
            self._project(context, discrete_state)

    def _calc_gated(self, context, output: BasicVector):
        x = context.get_discrete_state(self._grid).get_value().copy()
        x[-1] = float(x[-1] > 0.5 and self._done.Eval(context)[0] > 0.5)
        output.SetFromVector(x)

    def fine_grid_from_context(self, context) -> OccupancyGrid:
        """The fine grid held in this system's ``context`` (a copy)."""
        x = context.get_discrete_state(self._grid).get_value()
        nf = self.fine_spec.size
        g = OccupancyGrid(self.fine_spec)
        g.logodds = x[:nf].reshape(self.fine_spec.shape).copy()
        g.observed = x[nf:2 * nf].reshape(self.fine_spec.shape) > 0.5
        return g

    def _calc_coarse(self, context, output: BasicVector):
        two = TwoLevelGrid(self.coarse_spec, self._grids.factor)
        two.fine = self.fine_grid_from_context(context)
        two.coarse_from_fine(self.rule)
        output.SetFromVector(pack_grid(two.coarse))
