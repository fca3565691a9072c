"""The scenario schema: the shipped scenarios, seeded objects, bad input."""

import math

import numpy as np
import pytest

from scenex_drake import DIAGRAMS_DIR
from scenex_drake.cli import main as scenex_main
from scenex_drake.errors import ScenexError
from scenex_drake.sim.scenario import Fixation, HeadConfig, Scenario, load_scenario

RANDOM = """
random_objects:
  seed: {seed}
  count: 6
  hidden: 2
"""


def test_paper_demo_scene():
    sc = load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml")
    objs = sc.all_objects()
    assert [o.name for o in objs] == ["red_box", "green_cylinder", "hidden_cylinder"]
    assert [o.visible for o in objs] == [True, True, False]
    assert sc.grid.coarse_shape() == (18, 10)  # 180 planning cells of 3 cm
    assert sc.grid.resolution() == pytest.approx(0.01)
    spec = sc.grid.coarse_spec()
    assert spec.rows * spec.cols == 180
    # every planning cell centre is in the sweepable band 0.45-0.78 m from the iiwa base
    centres_T = spec.cell_centers().reshape(-1, 2)
    centres_W = sc.to_world(centres_T)
    dist = np.linalg.norm(centres_W - np.asarray(sc.robot.base_position[:2]), axis=1)
    assert dist.max() < 0.78 and dist.min() > 0.45
    # and every object lies inside the grid
    for o in objs:
        p_T = sc.to_table(o.footprint_points())
        assert np.all(p_T >= np.asarray(sc.grid.origin))
        assert np.all(p_T <= np.asarray(sc.grid.origin) + np.asarray(sc.grid.extent))
    assert len(sc.head.fixations) == 2


def test_random_objects_are_seeded_disjoint_on_table_and_in_reach():
    a = load_scenario(RANDOM.format(seed=3)).all_objects()
    b = load_scenario(RANDOM.format(seed=3)).all_objects()
    c = load_scenario(RANDOM.format(seed=4)).all_objects()
    assert [(o.shape, o.size, o.position, o.color) for o in a] == \
           [(o.shape, o.size, o.position, o.color) for o in b]
    assert [o.position for o in a] != [o.position for o in c]
    assert len(a) == 6 and [o.visible for o in a] == [True] * 4 + [False] * 2
    sc = Scenario()
    for i, o in enumerate(a):
        p_T = sc.to_table(o.footprint_points())
        assert np.all(np.abs(p_T[:, 0]) <= sc.table.length / 2 - 0.03 + 1e-9)
        assert np.all(np.abs(p_T[:, 1]) <= sc.table.width / 2 - 0.03 + 1e-9)
        assert np.linalg.norm(o.position) + o.footprint_radius() <= 0.78
        if o.shape == "ellipsoid":
            assert o.size[2] <= min(o.size[:2])  # stable on its pole
        for other in a[i + 1:]:
            gap = np.linalg.norm(np.subtract(o.position, other.position))
            assert gap >= o.footprint_radius() + other.footprint_radius() + 0.03 - 1e-9


def test_random_scenario_file():
    sc = load_scenario(DIAGRAMS_DIR / "tabletop_random.yaml")
    objs = sc.all_objects()
    assert len(objs) == 5 and sum(not o.visible for o in objs) == 1
    assert sc.exploration.strategy == "u3"


def test_pan_tilt_from_a_fixation_point():
    head = HeadConfig(base_position=[1.0, 0.0, 1.0], base_yaw=math.pi, fixations=[])
    # straight ahead (-x in W) at the tilt axis height (0.08 above head_base)
    np.testing.assert_allclose(head.pan_tilt(Fixation(point=[0.0, 0.0, 1.08])), [0.0, 0.0], atol=1e-12)
    # 45 deg down, 30 deg to the head's left (+y of the head = -y of W)
    d = 0.5
    p = [1.0 - d * math.cos(math.radians(30)), -d * math.sin(math.radians(30)), 1.08 - d]
    np.testing.assert_allclose(head.pan_tilt(Fixation(point=p)), [math.radians(30), math.pi / 4], atol=1e-12)
    np.testing.assert_allclose(head.pan_tilt(Fixation(pan=0.2, tilt=0.4)), [0.2, 0.4])


def test_camera_intrinsics():
    sc = load_scenario("stereo: {width: 640, height: 480, fx: 540.0}\n")
    assert sc.stereo.vertical_fov() == pytest.approx(2 * math.atan(240 / 540))
    sc = load_scenario("stereo: {fx: 0.0, fov_y: 0.8}\n")
    assert sc.stereo.focal_length() == pytest.approx(240 / math.tan(0.4))


@pytest.mark.parametrize("text,expected", [
    ("tabel: {}\n", "tabel: unknown key"),
    ("table:\n  lenght: 0.8\n", "table.lenght: unknown key"),
    ("objects:\n  - colour: [1, 0, 0, 1]\n", "objects[0].colour: unknown key"),
    ("table:\n  length: long\n", "table.length: expected a number, got 'long'"),
    ("objects:\n  - visible: maybe\n", "objects[0].visible: expected true/false"),
    ("robot:\n  iiwa_q0: 0.5\n", "robot.iiwa_q0: expected a list"),
    ("objects:\n  - {shape: box, size: [0.05, -0.05, 0.1]}\n", "objects[0].size must be > 0 m"),
    ("table:\n  length: -0.8\n", "table.length must be > 0"),
    ("objects:\n  - {shape: cylinder, size: [0.04, 0.1], position: [1.2, 0.0]}\n", "off the table"),
    ("objects:\n  - {shape: cylinder, size: [0.04, 0.1], position: [0.945, 0.0]}\n", "off the table"),
    ("objects:\n  - {shape: cone}\n", "objects[0].shape must be one of box, cylinder, ellipsoid"),
    ("exploration:\n  strategy: greedy\n", "exploration.strategy must be one of stc, u1, u2, u3, random, got 'greedy'"),
    ("plant:\n  discrete_contact_approximation: tamsi\n", "plant.discrete_contact_approximation"),
    ("stereo: {width: 100000, height: 100000}\n", "stereo.width and stereo.height must be in"),
    ("grid: {origin: [5.0, 5.0]}\n", "must lie on the"),
    ("robot:\n  iiwa_q0: [0, 2.5, 0, 0, 0, 0, 0]\n", "robot.iiwa_q0[1] is outside the joint limit"),
    ("random_objects: {count: 2, hidden: 3}\n", "random_objects.hidden must be in [0, count]"),
    ("random_objects: {count: 40, footprint: [0.1, 0.12]}\n", "could not place object"),
    ("exploration: {block_distance: 0.002}\n", "exploration.block_distance must be 0 (off) or >= 0.005 m"),
    ("table: [1, 2\n", "not valid YAML at line 2"),
    ("- 1\n", "expected a mapping"),
])
def test_bad_input_names_the_field(text, expected):
    with pytest.raises(ScenexError) as info:
        load_scenario(text)
    message = str(info.value)
    assert expected in message
    assert "\n" not in message


def test_object_just_inside_the_table_edge_is_accepted():
    sc = load_scenario("objects:\n  - {shape: cylinder, size: [0.04, 0.1], position: [0.905, 0.0]}\n")
    assert sc.objects[0].position == [0.905, 0.0]


def test_missing_file_and_cli_exit_code(tmp_path, capsys):
    with pytest.raises(ScenexError, match="does not exist"):
        load_scenario(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("exploration:\n  strategy: greedy\n")
    assert scenex_main(["view", str(bad), "--no-wait"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "exploration.strategy" in err and "Traceback" not in err
    assert scenex_main(["diagram", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "d.dot")]) == 2
    assert "does not exist" in capsys.readouterr().err
