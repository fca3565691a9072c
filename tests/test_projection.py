"""Projection of labelled points onto the fine grid; CloudAggregator and GridProjection systems."""

import numpy as np
import pytest
from _vision_scene import DEFAULT_OBJECTS, SceneObject, build_scene, default_views, look_at

from scenex_drake.core.grid import GridSpec, OccupancyGrid, TwoLevelGrid, expit
from scenex_drake.core.metrics import auc
from scenex_drake.errors import ScenexError
from scenex_drake.systems.cloud_aggregator import CloudAggregator
from scenex_drake.systems.grid_projection import GridProjection
from scenex_drake.systems.stereo_depth import force_update
from scenex_drake.vision import segmentation as seg
from scenex_drake.vision.pipeline import process_view
from scenex_drake.vision.projection import (
    LABEL_BACKGROUND,
    LABEL_OBJECT,
    LABEL_SURFACE,
    ProjectionParams,
    pack_grid,
    project_to_grid,
    project_view,
    projection_evidence,
    remove_outliers,
    unpack_grid,
    view_evidence,
    view_heights,
)
from scenex_drake.vision.stereo import CameraIntrinsics, StereoView, depth_points_W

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


# --- one synthetic view, ray-cast: a table plane z = 0 and a box, no rendering ---------------------
INTR = CameraIntrinsics(320, 240, 240.0, 240.0, 159.5, 119.5)
BOX = (0.05, 0.15, -0.05, 0.05, 0.0, 0.20)  # xmin, xmax, ymin, ymax, zmin, zmax (m)
EYE = np.array([-0.5, 0.0, 0.5])


def _ray_cast_view(box=BOX):
    """StereoView of the table and the box seen from EYE (camera looking at (0.1, 0, 0)), and the box pixels."""
    X_WC = look_at(EYE, [0.1, 0.0, 0.0]).GetAsMatrix4()
    v, u = np.mgrid[0:INTR.height, 0:INTR.width].astype(float)
    d_C = np.dstack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)])
    d = d_C @ X_WC[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = np.where(d[..., 2] < 0, -EYE[2] / d[..., 2], np.inf)
        lo = (np.array(box[0::2]) - EYE) / d
        hi = (np.array(box[1::2]) - EYE) / d
    t_in = np.nanmax(np.minimum(lo, hi), axis=-1)
    t_out = np.nanmin(np.maximum(lo, hi), axis=-1)
    on_box = (t_in <= t_out) & (t_in > 0) & (t_in < t_table)
    t = np.where(on_box, t_in, t_table)
    p_W = EYE + t[..., None] * d
    disp = np.where(np.isfinite(t), 10.0, np.nan).astype(np.float32)  # only finiteness matters here
    p_W[~np.isfinite(t)] = np.nan
    return StereoView(np.zeros((INTR.height, INTR.width, 3), np.uint8), disp, p_W, X_WC), on_box


VIEW_SPEC = GridSpec((40, 60), 0.01, (-0.2, -0.2))  # x in [-0.2, 0.4], y in [-0.2, 0.2]


def _cell(x, y):
    r, c, _ = VIEW_SPEC.cell_of([[x, y]])
    return r[0], c[0]


def test_view_evidence_table_seen_empty_box_occupied_shadow_unknown():
    view, on_box = _ray_cast_view()
    occ, emp = view_evidence(view, on_box, np.eye(4), VIEW_SPEC, INTR)
    xy = VIEW_SPEC.cell_centers().reshape(VIEW_SPEC.rows, VIEW_SPEC.cols, 2)
    foot = (np.abs(xy[..., 0] - 0.10) < 0.05) & (np.abs(xy[..., 1]) < 0.05)
    print(f"box footprint: {foot.sum()} cells, {occ[foot].sum()} occupied; occupied elsewhere {occ[~foot].sum()}; "
          f"empty {emp.sum()} of {emp.size}")
    assert occ[foot].mean() > 0.9 and occ[~foot].sum() <= 12  # voxels of the box's edge faces
    assert not emp[foot].any()
    # in front of the box (towards the camera) the table is seen empty, over the whole view, not a fovea
    assert emp[_cell(-0.1, 0.0)] and emp[_cell(0.0, 0.15)] and emp[_cell(0.25, 0.15)]
    # its shadow (the 20 cm box from 0.5 m up at 0.55 m: 0.2 / (0.5 - 0.2) * 0.65 = 0.43 m long) stays unknown
    for x in (0.17, 0.25, 0.35):
        assert not emp[_cell(x, 0.0)] and not occ[_cell(x, 0.0)], x
    # one Bayes update per view: two views give twice the log-odds
    grid = OccupancyGrid(VIEW_SPEC)
    project_view(grid, view, on_box, np.eye(4), INTR)
    l1 = grid.logodds.copy()
    project_view(grid, view, on_box, np.eye(4), INTR)
    assert np.allclose(grid.logodds, np.clip(2 * l1, -grid.l_max, grid.l_max))
    assert np.isclose(grid.prob()[_cell(-0.1, 0.0)], 0.2**2 / (0.2**2 + 0.8**2))


def test_excluded_object_gives_no_evidence_but_shadows():
    view, on_box = _ray_cast_view()
    view.excluded = on_box
    view.disparity[on_box] = np.nan
    view.p_W[on_box] = np.nan
    occ, emp = view_evidence(view, on_box, np.eye(4), VIEW_SPEC, INTR)
    xy = VIEW_SPEC.cell_centers().reshape(VIEW_SPEC.rows, VIEW_SPEC.cols, 2)
    foot = (np.abs(xy[..., 0] - 0.10) < 0.05) & (np.abs(xy[..., 1]) < 0.05)
    assert not occ.any()
    assert not emp[foot].any()  # every cell whose centre is in the footprint stays unknown
    assert not emp[_cell(0.25, 0.0)] and emp[_cell(-0.1, 0.0)]


def test_grid_projection_system_adds_one_update_per_view():
    view, on_box = _ray_cast_view()
    coarse = GridSpec((20, 30), 0.02, VIEW_SPEC.origin)
    sys = GridProjection(coarse, 2, np.eye(4), INTR)
    assert sys.get_name() == "grid_projection"
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("stereo_view").FixValue(ctx, view)
    sys.GetInputPort("label_image").FixValue(ctx, np.where(on_box, seg.FIGURE, seg.UNSEEN).astype(np.int8))
    assert sys.GetOutputPort("vision_grid").Eval(ctx)[-1] == 0.0  # not ready before the update
    force_update(sys, ctx)
    out = sys.GetOutputPort("vision_grid").Eval(ctx)
    ref = OccupancyGrid(VIEW_SPEC)
    project_view(ref, view, on_box, np.eye(4), INTR)
    assert np.allclose(out, np.r_[pack_grid(ref), 1.0])
    two = TwoLevelGrid(coarse, 2)
    two.fine = ref
    two.coarse_from_fine()
    c = sys.GetOutputPort("coarse_grid").Eval(ctx)
    assert np.allclose(c, pack_grid(two.coarse))
    r, k, _ = coarse.cell_of([[0.10, 0.0]])
    assert np.isclose(expit(c[r[0] * coarse.cols + k[0]]), 0.9)  # a coarse cell inside the box
    # a second view adds its evidence (Eq. 2), it does not overwrite
    force_update(sys, ctx)
    project_view(ref, view, on_box, np.eye(4), INTR)
    assert np.allclose(sys.GetOutputPort("vision_grid").Eval(ctx), np.r_[pack_grid(ref), 1.0])
    assert sys.GetOutputPort("view_count").Eval(ctx)[0] == 2


def test_height_map_is_the_box_top_and_clears_where_the_table_is_seen():
    """The 20 cm box's cells get its height (the top face is seen from above), nothing
    else does; in the system a later view that sees the table there clears it."""
    view, on_box = _ray_cast_view()
    h = view_heights(view, on_box, np.eye(4), VIEW_SPEC)
    xy = VIEW_SPEC.cell_centers().reshape(VIEW_SPEC.rows, VIEW_SPEC.cols, 2)
    inner = (np.abs(xy[..., 0] - 0.10) < 0.045) & (np.abs(xy[..., 1]) < 0.045)
    print(f"box cells {inner.sum()}: heights {h[inner].min():.3f}..{h[inner].max():.3f} m; elsewhere max "
          f"{h[~inner].max():.3f} m in {(h[~inner] > 0).sum()} cells")
    assert np.all(np.abs(h[inner] - 0.20) < 0.005)
    # the box's faces lie on cell edges: the ring of cells around it may hold them, nothing beyond
    ring = (np.abs(xy[..., 0] - 0.10) < 0.06) & (np.abs(xy[..., 1]) < 0.06)
    assert not h[~ring].any() and h[ring].max() <= 0.2 + 1e-9
    assert not view_heights(view, None, np.eye(4), VIEW_SPEC).any()
    # only the segmented points: the same view with no figure pixels gives no heights
    assert not view_heights(view, np.zeros_like(on_box), np.eye(4), VIEW_SPEC).any()

    coarse = GridSpec((20, 30), 0.02, VIEW_SPEC.origin)
    sys = GridProjection(coarse, 2, np.eye(4), INTR)
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("stereo_view").FixValue(ctx, view)
    sys.GetInputPort("label_image").FixValue(ctx, np.where(on_box, seg.FIGURE, seg.UNSEEN).astype(np.int8))
    force_update(sys, ctx)
    out = np.asarray(sys.GetOutputPort("object_heights").Eval(ctx)).reshape(VIEW_SPEC.shape)
    assert np.allclose(out, h)
    moved, _ = _ray_cast_view(box=(0.05, 0.15, -0.05, 0.05, 0.0, 0.0))  # the box gone: table there
    sys.GetInputPort("stereo_view").FixValue(ctx, moved)
    sys.GetInputPort("label_image").FixValue(ctx, np.full(on_box.shape, seg.UNSEEN, np.int8))
    force_update(sys, ctx)
    out = np.asarray(sys.GetOutputPort("object_heights").Eval(ctx)).reshape(VIEW_SPEC.shape)
    assert not out[inner].any()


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
        force_update(sys, ctx)
    n = sys.GetOutputPort("point_count").Eval(ctx)[0]
    assert 1800 < n <= 2001  # at most one point per 1 cm voxel of each 10 cm cube, plus the outlier
    merged = sys.GetOutputPort("merged_points").Eval(ctx)
    assert len(merged) < n and not np.any(merged[:, 0] > 1.0)
    assert set(np.unique(merged[:, 7])) == {0.0, 1.0}
    many = np.column_stack([rng.uniform(0, 1.0, (9000, 3)), np.zeros((9000, 4)), np.ones(9000)])
    sys.GetInputPort("labelled_points").FixValue(ctx, many)
    with pytest.raises(ScenexError, match="capacity"):
        force_update(sys, ctx)


@pytest.fixture(scope="module")
def rendered_grid():
    objects = DEFAULT_OBJECTS + (HIDDEN,)
    scene = build_scene(default_views(), objects=objects)
    spec = GridSpec((90, 100), 0.01, (0.1, -0.45))  # the whole table top
    grid = OccupancyGrid(spec)
    for k, v in enumerate(scene.views):
        hidden = v.label == scene.labels[HIDDEN.name]  # rendered (it occludes), excluded from evidence
        r = process_view(v.left, v.right, scene.intrinsics, scene.baseline, v.X_WC, v.target, k, k, excluded=hidden)
        project_view(grid, r.stereo, r.segmentation.labels == seg.FIGURE, np.eye(4), scene.intrinsics)
    return scene, grid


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


def test_the_table_under_an_excluded_objects_overhang_is_not_seen_empty():
    """A hidden slab 3-8 cm over the table (the overhang of a lying ellipsoid, in a box): from
    the camera the table under its near edge is in plain view, 0.03 * 0.55 / 0.47 = 3.5 cm
    deep, and counted free without the slab's surface points; with them its footprint stays
    unknown and the table in front of it is still seen empty."""
    slab = (0.05, 0.15, -0.05, 0.05, 0.03, 0.08)
    view, on_slab = _ray_cast_view(slab)
    surface = view.p_W[on_slab].copy()
    view.excluded = on_slab
    view.disparity[on_slab] = np.nan
    view.p_W[on_slab] = np.nan
    xy = VIEW_SPEC.cell_centers().reshape(VIEW_SPEC.rows, VIEW_SPEC.cols, 2)
    foot = (np.abs(xy[..., 0] - 0.10) < 0.05) & (np.abs(xy[..., 1]) < 0.05)
    _, emp_before = view_evidence(view, None, np.eye(4), VIEW_SPEC, INTR)
    assert emp_before[_cell(0.055, 0.0)] and emp_before[_cell(0.065, 0.0)]  # under the near edge
    print(f"footprint cells seen empty without the surface points: {emp_before[foot].sum()} of {foot.sum()}")
    view.excluded_p_W = surface
    occ, emp = view_evidence(view, None, np.eye(4), VIEW_SPEC, INTR)
    assert not occ.any() and not emp[foot].any()
    assert emp[_cell(-0.1, 0.0)] and emp[_cell(0.0, 0.15)]
    assert (emp_before & ~emp & ~foot).sum() <= 12  # only cells the slab's edge points fall in


def test_depth_points_are_the_rendered_surface_in_world():
    X_WC = look_at(EYE, [0.1, 0.0, 0.0]).GetAsMatrix4()
    view, on_box = _ray_cast_view()
    # the depth along the optical axis of the ray-cast points, as the renderer gives it
    p_C = (view.p_W - X_WC[:3, 3]) @ X_WC[:3, :3]
    depth = np.where(np.isfinite(p_C[..., 2]), p_C[..., 2], np.inf)
    pts = depth_points_W(depth, on_box, INTR, X_WC)
    assert pts.shape == (on_box.sum(), 3)
    assert np.allclose(pts, view.p_W[on_box], atol=1e-9)
    assert depth_points_W(np.full(depth.shape, np.inf), on_box, INTR, X_WC).shape == (0, 3)


def test_a_hidden_lying_ellipsoid_leaves_its_footprint_unknown_in_rendered_views():
    """The case of random seed 15, rendered: the table under a hidden ellipsoid's rim is in plain
    view from the head; its cells were counted empty until the view kept the hidden object's
    surface points (the renderer's depth at its pixels)."""
    egg = SceneObject("hidden_egg", "ellipsoid", (0.05, 0.045, 0.03), (0.40, -0.02), (0.9, 0.8, 0.1, 1.0),
                      visible=False)
    scene = build_scene(default_views(), objects=DEFAULT_OBJECTS + (egg,))
    spec = GridSpec((90, 100), 0.01, (0.1, -0.45))
    xy = spec.cell_centers()
    foot = egg.footprint(xy[:, 0], xy[:, 1]).reshape(spec.shape)
    grids = {}
    for with_depth in (False, True):
        grid = OccupancyGrid(spec)
        for k, v in enumerate(scene.views):
            hidden = v.label == scene.labels[egg.name]
            r = process_view(v.left, v.right, scene.intrinsics, scene.baseline, v.X_WC, v.target, k, k,
                             excluded=hidden, excluded_depth=v.depth if with_depth else None)
            project_view(grid, r.stereo, r.segmentation.labels == seg.FIGURE, np.eye(4), scene.intrinsics)
        grids[with_depth] = grid
    seen_free = {k: int((g.observed & (g.prob() < 0.5))[foot].sum()) for k, g in grids.items()}
    print(f"hidden ellipsoid: {foot.sum()} footprint cells; seen free without its points {seen_free[False]}, "
          f"with {seen_free[True]}")
    assert seen_free[False] >= 4  # 5 here
    assert seen_free[True] == 0
    # the table in front of it is still seen: the veto is the footprint's, not a halo
    r0, c0, _ = spec.cell_of([[0.40 - 0.08, -0.02]])
    assert grids[True].observed[r0[0], c0[0]] and grids[True].prob()[r0[0], c0[0]] < 0.5
