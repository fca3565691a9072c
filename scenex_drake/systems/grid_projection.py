"""GridProjection: labelled world points → the table-aligned fine occupancy grid."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from scenex_drake.core.grid import CoarseFromFine, GridSpec, OccupancyGrid, TwoLevelGrid
from scenex_drake.vision.projection import ProjectionParams, pack_grid, project_to_grid


class GridProjection(LeafSystem):
    """Voxelises object points and projects them (and the seen table) onto the grid.

    On each discrete update (forced, and periodic when ``period`` is given)
    the grid is rebuilt from the prior (P = 0.5 everywhere) and one projection
    of the input cloud: object voxels give occupied evidence, table points
    empty evidence, everything else stays unknown. Feed it the merged,
    cleaned cloud of all views (CloudAggregator).

    Input ports:
        labelled_points: ndarray (N, 8) [x, y, z (m, world), r, g, b, label,
            view] (label 1 = supporting surface, >= 2 = object).

    Output ports:
        vision_grid: BasicVector(2 * N_fine + 1): fine-grid log-odds
            (row-major, rows along table +y), known mask (0/1), and a ready
            flag (1 after the first projection); GridEstimator's input layout.
        coarse_grid: BasicVector(2 * N_coarse): the coarse planning grid
            derived from the fine one (TwoLevelGrid.coarse_from_fine):
            log-odds, then known mask (0/1).
    """

    def __init__(self, coarse_spec: GridSpec, factor: int, X_WT: np.ndarray,
                 params: ProjectionParams = ProjectionParams(), rule: CoarseFromFine = CoarseFromFine(),
                 period: float | None = None, name: str = "grid_projection"):
        super().__init__()
        self.set_name(name)
        self._grids = TwoLevelGrid(coarse_spec, factor)
        self.fine_spec = self._grids.fine.spec
        self.coarse_spec = coarse_spec
        self.X_WT = np.asarray(X_WT, float).copy()
        self.params, self.rule = params, rule
        nf = self.fine_spec.size
        self._in = self.DeclareAbstractInputPort("labelled_points", AbstractValue.Make(np.zeros((0, 8))))
        self._grid = self.DeclareDiscreteState(np.zeros(2 * nf + 1))
        self.DeclareForcedDiscreteUpdateEvent(self._project)
        if period is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._project)
        self.DeclareStateOutputPort("vision_grid", self._grid)
        self.DeclareVectorOutputPort("coarse_grid", 2 * coarse_spec.size, self._calc_coarse,
                                     prerequisites_of_calc={self.discrete_state_ticket(self._grid)})

    def _project(self, context, discrete_state):
        pts = np.asarray(self._in.Eval(context), float).reshape(-1, 8)
        grid = OccupancyGrid(self.fine_spec)
        project_to_grid(grid, pts[:, :3], pts[:, 6].astype(np.int64), self.X_WT, self.params)
        discrete_state.set_value(self._grid, np.concatenate([pack_grid(grid), [1.0]]))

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
