"""Projection of labelled points onto the fine grid; CloudAggregator and GridProjection systems."""

import numpy as np
import pytest

from _vision_scene import DEFAULT_OBJECTS, SceneObject, build_scene, default_views
from scenex_drake.core.grid import GridSpec, OccupancyGrid, TwoLevelGrid, expit
from scenex_drake.core.metrics import auc
from scenex_drake.errors import ScenexError
from scenex_drake.systems.cloud_aggregator import CloudAggregator
from scenex_drake.systems.grid_projection import GridProjection
from scenex_drake.systems.stereo_depth import force_discrete_update
from scenex_drake.vision.pipeline import merge_views, process_view, vision_grid
from scenex_drake.vision.projection import (LABEL_BACKGROUND, LABEL_OBJECT, LABEL_SURFACE, ProjectionParams,
                                            pack_grid, project_to_grid, projection_evidence, remove_outliers,
                                            unpack_grid)

SPEC = GridSpec((10, 10), 0.01, (0.0, 0.0))
HIDDEN = SceneObject("hidden_box", "box", (0.08, 0.08, 0.10), (0.95, -0.33), (0.9, 0.8, 0.1, 1.0), visible=False)


def _synthetic_cloud():
    """Object points filling cells rows 2-3, cols 4-6 up to 5 cm; table points on rows 0-7."""
    xs, ys, zs = np.meshgrid(np.arange(0.042, 0.07, 0.004), np.arange(0.022, 0.04, 0.004),
                             np.arange(0.01, 0.05, 0.004), indexing="ij")
    obj = np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()])
    tx, ty = np.meshgrid(np.arange(0.002, 0.1, 0.004), np.arange(0.002, 0.08, 0.004), indexing="ij")
    table = np.column_stack([tx.ravel(), ty.ravel(), np.zeros(tx.size)])
    p = np.vstack([obj, table])
    labels = np.r_[np.full(len(obj), LABEL_OBJECT), np.full(len(table), LABEL_SURFACE)]
    return p, labels


def test_object_cells_occupied_table_cells_empty_rest_unknown():
    p, labels = _synthetic_cloud()
    grid = OccupancyGrid(SPEC)
    params = ProjectionParams(p_occ_object=0.9, p_occ_surface=0.2)
    occ, emp = project_to_grid(grid, p, labels, np.eye(4), params)
    expected = np.zeros(SPEC.shape, bool)
    expected[2:4, 4:7] = True
    assert np.array_equal(occ, expected)
    prob = grid.prob()
    assert np.allclose(prob[expected], 0.9)
    seen_table = np.zeros(SPEC.shape, bool)
    seen_table[0:8, :] = True
    assert np.allclose(prob[seen_table & ~expected], 0.2)
    assert np.allclose(prob[8:, :], 0.5) and not grid.observed[8:, :].any()
    assert grid.observed[seen_table].all()


def test_table_frame_height_gates_and_stray_points():
    p, labels = _synthetic_cloud()
    X_WT = np.eye(4)
    X_WT[:3, 3] = [0.0, 0.0, 0.75]  # table top at 0.75 m
    p_W = p + [0.0, 0.0, 0.75]
    stray = np.array([[0.085, 0.085, 0.80]])  # one object point alone in its voxel
    low = np.array([[0.005, 0.075, 0.752]] * 5)  # object-labelled but on the table surface
    occ, emp = projection_evidence(np.vstack([p_W, stray, low]),
                                   np.r_[labels, LABEL_OBJECT, [LABEL_OBJECT + 1] * 5], X_WT, SPEC)
    assert occ.sum() == 6 and not occ[8, 8] and not occ[7, 0]
    # background points give no evidence at all
    occ2, emp2 = projection_evidence(p_W, np.full(len(p_W), LABEL_BACKGROUND), X_WT, SPEC)
    assert not occ2.any() and not emp2.any()


def test_outlier_removal_drops_isolated_points():
    rng = np.random.default_rng(0)
    cluster = rng.normal(0, 0.01, (2000, 3))
    far = rng.uniform(0.3, 1.0, (20, 3))
    keep = remove_outliers(np.vstack([cluster, far]), k=8, std_ratio=2.0)
    assert not keep[2000:].any()
    assert keep[:2000].mean() > 0.95


def test_pack_unpack_round_trip_and_size_check():
    g = OccupancyGrid(SPEC)
    g.update_inverse((np.array([1, 2]), np.array([3, 4])), 0.8)
    back = unpack_grid(pack_grid(g), SPEC)
    assert np.array_equal(back.logodds, g.logodds) and np.array_equal(back.observed, g.observed)
    with pytest.raises(ScenexError, match="entries"):
        unpack_grid(np.zeros(7), SPEC)
    with pytest.raises(ScenexError, match="p_occ_object"):
        ProjectionParams(p_occ_object=0.4)


def test_grid_projection_system_outputs_fine_and_coarse_grid():
    p, labels = _synthetic_cloud()
    coarse = GridSpec((5, 5), 0.02, (0.0, 0.0))
    sys = GridProjection(coarse, 2, np.eye(4))
    assert sys.get_name() == "grid_projection"
    ctx = sys.CreateDefaultContext()
    pts = np.column_stack([p, np.zeros((len(p), 3)), labels, np.zeros(len(p))])
    sys.GetInputPort("labelled_points").FixValue(ctx, pts)
    assert sys.GetOutputPort("vision_grid").Eval(ctx)[-1] == 0.0  # not ready before the update
    force_discrete_update(sys, ctx)
    out = sys.GetOutputPort("vision_grid").Eval(ctx)
    ref = OccupancyGrid(SPEC)
    project_to_grid(ref, p, labels, np.eye(4))
    assert np.allclose(out, np.r_[pack_grid(ref), 1.0])
    two = TwoLevelGrid(coarse, 2)
    two.fine = ref
    two.coarse_from_fine()
    c = sys.GetOutputPort("coarse_grid").Eval(ctx)
    assert np.allclose(c, pack_grid(two.coarse))
    assert np.isclose(expit(c[1 * 5 + 2]), 0.9)  # coarse cell (1, 2) holds object fine cells
    # a second update rebuilds from the prior, it does not add up
    force_discrete_update(sys, ctx)
    assert np.allclose(sys.GetOutputPort("vision_grid").Eval(ctx), out)


def test_cloud_aggregator_merges_thins_and_cleans():
    rng = np.random.default_rng(5)
    a = np.column_stack([rng.uniform(0, 0.1, (3000, 3)), np.zeros((3000, 3)), np.full(3000, 2.0), np.zeros(3000)])
    b = a.copy()
    b[:, 7] = 1.0
    b[:, 0] += 0.2
    outlier = np.array([[3.0, 3.0, 3.0, 0, 0, 0, 1.0, 1.0]])
    sys = CloudAggregator(capacity=10_000, voxel=0.01)
    ctx = sys.CreateDefaultContext()
    for cloud in (a, np.vstack([b, outlier])):
        sys.GetInputPort("labelled_points").FixValue(ctx, cloud)
        force_discrete_update(sys, ctx)
    n = sys.GetOutputPort("point_count").Eval(ctx)[0]
    assert 1800 < n <= 2001  # at most one point per 1 cm voxel of each 10 cm cube, plus the outlier
    merged = sys.GetOutputPort("merged_points").Eval(ctx)
    assert len(merged) < n and not np.any(merged[:, 0] > 1.0)
    assert set(np.unique(merged[:, 7])) == {0.0, 1.0}
    many = np.column_stack([rng.uniform(0, 1.0, (9000, 3)), np.zeros((9000, 4)), np.ones(9000)])
    sys.GetInputPort("labelled_points").FixValue(ctx, many)
    with pytest.raises(ScenexError, match="capacity"):
        force_discrete_update(sys, ctx)


@pytest.fixture(scope="module")
def rendered_grid():
    objects = DEFAULT_OBJECTS + (HIDDEN,)
    scene = build_scene(default_views(), objects=objects)
    results = [process_view(v.left, v.right, scene.intrinsics, scene.baseline, v.X_WC, v.target, k, k)
               for k, v in enumerate(scene.views)]
    cloud = merge_views([r.cloud for r in results])
    spec = GridSpec((90, 100), 0.01, (0.1, -0.45))  # the whole table top
    return scene, vision_grid(cloud, np.eye(4), spec)


def test_rendered_scene_grid_auc_and_hidden_object_unknown(rendered_grid):
    scene, grid = rendered_grid
    xy = grid.spec.cell_centers()
    truth = np.zeros(grid.spec.size, bool)
    for o in scene.objects:
        truth |= o.footprint(xy[:, 0], xy[:, 1])
    a = auc(grid.prob().ravel(), truth)
    hidden = HIDDEN.footprint(xy[:, 0], xy[:, 1]).reshape(grid.spec.shape)
    print(f"vision-only grid AUC {a:.3f}; known cells {grid.observed.mean():.2f}; "
          f"hidden object cells known: {grid.observed[hidden].sum()} of {hidden.sum()}")
    assert a >= 0.8
    assert not grid.observed[hidden].any()
    for o in DEFAULT_OBJECTS:  # each fixated object: much of its footprint seen occupied, little beside it
        foot = o.footprint(xy[:, 0], xy[:, 1]).reshape(grid.spec.shape)
        occ = grid.prob() > 0.5
        print(f"{o.name}: {occ[foot].mean():.2f} of the footprint occupied")
        assert occ[foot].mean() > 0.4, o.name
    assert (grid.prob()[~truth.reshape(grid.spec.shape)] > 0.5).mean() < 0.01


def test_space_behind_objects_stays_unknown(rendered_grid):
    scene, grid = rendered_grid
    # the cameras sit at x = -0.2: the strip just beyond the tall red box (+x) is occluded
    box = DEFAULT_OBJECTS[0]
    x0 = box.xy[0] + box.size[0] / 2 + 0.02
    r, c, _ = grid.spec.cell_of([[x0, box.xy[1]], [x0 + 0.04, box.xy[1]]])
    assert not grid.observed[r, c].any()
    # while the table in front of it (-x) was seen empty
    r, c, _ = grid.spec.cell_of([[box.xy[0] - 0.08, box.xy[1]]])
    assert grid.observed[r[0], c[0]] and grid.prob()[r[0], c[0]] < 0.5
