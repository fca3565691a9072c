"""Synthetic scene generator and user map loading."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg
import numpy as np
import pytest

from scenex_drake.core.metrics import auc
from scenex_drake.core.scenes import SceneConfig, draw_objects, load_maps, make_scene
from scenex_drake.errors import ScenexError


def test_same_seed_same_scene_and_paper_protocol():
    a, b, c = make_scene(7), make_scene(7), make_scene(8)
    np.testing.assert_array_equal(a.truth, b.truth)
    np.testing.assert_array_equal(a.camera_grid.logodds, b.camera_grid.logodds)
    assert not np.array_equal(a.truth, c.truth)
    assert a.truth.shape == (70, 70)
    assert len(a.poses) == 3
    # one fixed position left of the map, three different directions into it
    assert len({p.position for p in a.poses}) == 1
    assert a.poses[0].position[1] < 0
    assert len({p.direction for p in a.poses}) == 3
    assert all(abs(p.direction) <= np.deg2rad(30) for p in a.poses)
    # the camera saw part of the map, not all, and saw some object surface
    known = a.camera_grid.known_mask()
    assert 0.1 < known.mean() < 0.9
    assert (a.camera_grid.prob()[known & a.truth] > 0.5).any()
    # camera evidence agrees with the truth better than chance
    assert auc(a.camera_grid.prob(), a.truth) > 0.6


def test_objects_are_ten_shapes_of_plausible_size():
    rng = np.random.default_rng(0)
    cfg = SceneConfig(n_objects=1)
    areas = [draw_objects(rng, (70, 70), cfg).sum() for _ in range(200)]
    # one object: area between a thin rectangle's and the largest circle's
    lo, hi = 2 * 3 * 2 * 3 * 0.3, 4 * 9 * 9 + 10
    assert min(areas) > 0 and max(areas) <= hi
    assert np.median(areas) > lo
    full = draw_objects(np.random.default_rng(1), (70, 70), SceneConfig())
    assert 0.05 < full.mean() < 0.5
    # non-square maps work
    truth = np.eye(30, 50, dtype=bool) | np.eye(30, 50, 5, dtype=bool)
    assert make_scene(3, truth=truth).camera_grid.spec.shape == (30, 50)


def test_load_maps_png_and_npy(tmp_path):
    a = np.zeros((12, 20), dtype=bool)
    a[3:6, 4:9] = True
    np.save(tmp_path / "b.npy", a)
    img = np.zeros((9, 5, 3), dtype=np.uint8)
    img[2, 3] = (0, 0, 200)
    mpimg.imsave(tmp_path / "a.png", img)
    (tmp_path / "notes.txt").write_text("ignored")
    maps = load_maps(tmp_path)
    assert [name for name, _ in maps] == ["a.png", "b.npy"]
    png = maps[0][1]
    assert png.shape == (9, 5) and png.sum() == 1 and png[2, 3]
    np.testing.assert_array_equal(maps[1][1], a)


@pytest.mark.parametrize("case", ["missing", "empty", "unreadable", "three_d", "all_occupied", "all_free"])
def test_load_maps_errors_name_the_problem(tmp_path, case):
    folder = tmp_path / "maps"
    if case != "missing":
        folder.mkdir()
    if case == "unreadable":
        (folder / "bad.png").write_bytes(b"not a png")
    elif case == "three_d":
        np.save(folder / "cube.npy", np.zeros((2, 3, 4), bool))
    elif case == "all_occupied":
        np.save(folder / "full.npy", np.ones((4, 4), bool))
    elif case == "all_free":
        np.save(folder / "free.npy", np.zeros((4, 4), bool))
    with pytest.raises(ScenexError) as err:
        load_maps(folder)
    msg = str(err.value)
    assert "\n" not in msg
    expected = {"missing": "does not exist", "empty": "no .png or .npy", "unreadable": "bad.png",
                "three_d": "2-D", "all_occupied": "no free cell", "all_free": "no occupied cell"}[case]
    assert expected in msg


def test_random_cylinders_keep_their_height_off_their_diameter():
    """Drake's compliant cylinder mesh degenerates when height = diameter (seed 17
    of tabletop_random threw in the contact engine); random draws keep clear."""
    import numpy as np

    from scenex_drake.sim.objects import CYLINDER_DEGENERATE_GAP, _draw_shape

    rng = np.random.default_rng(0)
    gaps = []
    for _ in range(3000):
        r, h = _draw_shape(rng, "cylinder", (0.04, 0.09), (0.03, 0.12))
        gaps.append(abs(h - 2 * r))
        assert 0.03 - 1e-12 <= h <= 0.12 + CYLINDER_DEGENERATE_GAP
    assert min(gaps) >= CYLINDER_DEGENERATE_GAP - 1e-12


def test_random_ellipsoids_rest_stably_and_round_objects_get_a_fine_mesh():
    from scenex_drake.sim.objects import ELLIPSOID_POLE_RATIO, ObjectConfig, _draw_shape, mesh_resolution

    rng = np.random.default_rng(1)
    for _ in range(500):
        a, b, c = _draw_shape(rng, "ellipsoid", (0.05, 0.10), (0.05, 0.14))
        assert c <= ELLIPSOID_POLE_RATIO * min(a, b) + 1e-12  # the pole is the lowest point: no rolling
    ell = ObjectConfig(name="e", shape="ellipsoid", size=[0.026, 0.025, 0.02], position=[0.5, 0.0])
    cyl = ObjectConfig(name="c", shape="cylinder", size=[0.025, 0.1], position=[0.5, 0.0])
    box = ObjectConfig(name="b", shape="box", size=[0.05, 0.05, 0.05], position=[0.5, 0.0])
    assert mesh_resolution(ell, 0.02) == pytest.approx(0.01)
    assert mesh_resolution(cyl, 0.02) == pytest.approx(0.0125)
    assert mesh_resolution(box, 0.02) == 0.02 and mesh_resolution(cyl, 0.005) == 0.005


def _roll_on_table(obj, compliance: str, seconds: float) -> float:
    """Largest horizontal drift (m) of ``obj``, tipped 0.02 rad about x, left alone on the table
    where the hard table (diagrams/tabletop_hard.yaml) puts its spheroid."""
    from pydrake.math import RigidTransform, RollPitchYaw
    from pydrake.multibody.plant import AddMultibodyPlant
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from scenex_drake.sim import models as M
    from scenex_drake.sim.objects import object_sdf
    from scenex_drake.sim.scenario import _plant_defaults

    x0, y0 = 0.58, -0.16
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(_plant_defaults(), builder)
    parser = M.make_parser(plant)
    table = parser.AddModelsFromString(M.table_sdf(0.8, 0.9, 0.04, 0.71), "sdf")[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(M.TABLE_TOP_FRAME, table),
                     RigidTransform([0.55, 0, 0.75]))
    inst = parser.AddModelsFromString(object_sdf(obj, compliance=compliance), "sdf")[0]
    body = plant.GetBodyByName(f"{obj.name}_body", inst)
    plant.SetDefaultFloatingBaseBodyPose(
        body, RigidTransform(RollPitchYaw(0.02, 0, 0), [x0, y0, 0.75 + obj.size[2] + 5e-4]))
    plant.Finalize()
    simulator = Simulator(builder.Build())
    ctx = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    drift = 0.0
    for t in np.arange(0.25, seconds + 1e-9, 0.25):
        simulator.AdvanceTo(t)
        p = body.EvalPoseInWorld(ctx).translation()
        drift = max(drift, float(np.hypot(p[0] - x0, p[1] - y0)))
    return drift


def test_a_spheroid_on_its_round_side_stays_where_it_was_put_and_is_made_rigid(monkeypatch):
    from scenex_drake.sim.objects import ObjectConfig, can_roll, object_sdf

    spheroid = ObjectConfig(name="s", shape="ellipsoid", size=[0.045, 0.03, 0.03], position=[0, 0], mass=0.08)
    flat = ObjectConfig(name="f", shape="ellipsoid", size=[0.045, 0.03, 0.024], position=[0, 0], mass=0.08)
    assert can_roll(spheroid) and not can_roll(flat)
    assert "<drake:rigid_hydroelastic/>" in object_sdf(spheroid)  # whatever the scenario's compliance
    assert "<drake:compliant_hydroelastic/>" in object_sdf(flat)
    assert _roll_on_table(spheroid, "compliant", 2.0) < 1e-3
    # why: as a compliant ellipsoid it rocks some 30 mm there, with nothing touching it
    from scenex_drake.sim import objects

    monkeypatch.setattr(objects, "can_roll", lambda obj: False)
    assert _roll_on_table(spheroid, "compliant", 2.0) > 0.01
