"""The scenario schema: the shipped scenarios, seeded objects, bad input."""

import dataclasses
import math

import numpy as np
import pytest

from scenex_drake import DIAGRAMS_DIR
from scenex_drake.cli import main as scenex_main
from scenex_drake.errors import ScenexError
from scenex_drake.sim.objects import ObjectConfig, footprints_overlap
from scenex_drake.sim.scenario import Fixation, HeadConfig, Scenario, derived_seed, load_scenario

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
    ("objects:\n  - {name: a, shape: box, size: [0.1, 0.1, 0.1], position: [0.5, 0.0]}\n"
     "  - {name: b, shape: cylinder, size: [0.04, 0.1], position: [0.58, 0.0]}\n",
     "objects[1] (b) at [0.58, 0.0] overlaps objects[0] (a)"),
    ("exploration:\n  strategy: greedy\n",
     "exploration.strategy must be one of stc, u1, u2, u3, random, ig, got 'greedy'"),
    ("plant:\n  discrete_contact_approximation: tamsi\n", "plant.discrete_contact_approximation"),
    ("stereo: {width: 100000, height: 100000}\n", "stereo.width and stereo.height must be in"),
    ("grid: {origin: [5.0, 5.0]}\n", "must lie on the"),
    ("robot:\n  iiwa_q0: [0, 2.5, 0, 0, 0, 0, 0]\n", "robot.iiwa_q0[1] is outside the joint limit"),
    ("random_objects: {count: 2, hidden: 3}\n", "random_objects.hidden must be in [0, count]"),
    ("random_objects: {count: 40, footprint: [0.1, 0.12]}\n", "could not place object"),
    ("exploration: {block_distance: 0.002}\n", "exploration.block_distance must be 0 (off) or >= 0.005 m"),
    ("table: [1, 2\n", "not valid YAML at line 2"),
    ("- 1\n", "expected a mapping"),
    # yaml_load_typed's own refusals, re-located to the dotted field
    ("table: 3\n", "table: expected a mapping (TableConfig), got 3"),
    ("objects: {a: 1}\n", "objects: expected a list (each a mapping (ObjectConfig))"),
    ("head: {fixations: [{point: [1, x]}]}\n", "head.fixations[0].point: expected a list (each a number)"),
    ("touch: {seed: 1.5}\n", "touch.seed: expected an integer"),
    # Drake's own config types are checked the same way
    ("plant: {time_step: x}\n", "plant.time_step: expected a number, got 'x'"),
    ("plant: {foo: 1}\n", "plant.foo: unknown key; expected one of time_step,"),
    ("simulator: {integration_scheme: rk9}\n", "simulator.integration_scheme must be one of"),
    ("simulator: {max_step_size: 0}\n", "simulator.max_step_size must be > 0"),
    # renamed sections say where they went
    ("camera: {fx: 500.0}\n", "camera: unknown key (camera is now stereo)"),
    ("plant: {friction: 0.3}\n", "(plant.friction is now contact.friction)"),
    ("random_seed: -3\n", "random_seed must be an integer >= 0"),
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


def test_drake_config_types_are_embedded_and_merge_field_by_field():
    from pydrake.multibody.plant import MultibodyPlantConfig
    from pydrake.systems.analysis import SimulatorConfig

    sc = load_scenario("plant: {time_step: 0.002}\nsimulator: {integration_scheme: runge_kutta2}\n")
    assert isinstance(sc.plant, MultibodyPlantConfig) and isinstance(sc.simulator, SimulatorConfig)
    assert sc.plant.time_step == 0.002
    assert sc.plant.discrete_contact_approximation == "lagged"  # the rest keeps our defaults
    assert sc.simulator.integration_scheme == "runge_kutta2" and sc.simulator.accuracy == 1e-4
    assert sc.contact.pad_resolution_hint == 0.008


def test_layers_defaults_then_file_then_text_then_set():
    path = DIAGRAMS_DIR / "tabletop_random.yaml"
    sc = load_scenario(path, data="touch: {noise_std: 5.0, calibration_frames: 40}\n",
                       overrides=["touch.noise_std=0", "random_objects.seed=23", "meshcat.record=true"])
    assert sc.touch.noise_std == 0.0 and sc.touch.calibration_frames == 40   # text, then --set
    assert sc.random_objects.seed == 23 and sc.random_objects.count == 5       # --set over the file
    assert sc.exploration.strategy == "u3" and sc.touch.sample_rate == 100.0   # file, defaults
    assert sc.meshcat.record is True
    base = load_scenario(path, defaults=Scenario(duration=7.0))
    assert base.duration == 2.0 and base.random_objects.seed == 7              # the file wins over defaults
    assert load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml", defaults=Scenario(description="x"),
                         overrides=["name=demo"]).name == "demo"


@pytest.mark.parametrize("item,expected", [
    ("touch.nosie_std=0", "--set touch.nosie_std=0: touch.nosie_std: unknown key; expected one of"),
    ("touch.noise_std=abc", "--set touch.noise_std=abc: touch.noise_std: expected a number, got 'abc'"),
    ("random_objects.seed=x", "random_objects.seed: expected an integer"),
    ("exploration.strategy=greedy", "with --set exploration.strategy=greedy: exploration.strategy must be one of"),
    ("touch.noise_std", "--set touch.noise_std: expected KEY=VALUE"),
    ("objects[0].mass=1", "no list index"),
    ("robot.iiwa_q0=[1, 2", "VALUE is not valid YAML"),
])
def test_bad_set_items_name_the_field(item, expected):
    with pytest.raises(ScenexError) as info:
        load_scenario(DIAGRAMS_DIR / "tabletop_random.yaml", overrides=[item])
    assert expected in str(info.value) and "\n" not in str(info.value)


def test_set_on_the_command_line_exits_2_with_one_line(capsys, tmp_path):
    path = str(DIAGRAMS_DIR / "tabletop_paper_demo.yaml")
    assert scenex_main(["view", path, "--no-wait", "--set", "touch.noise_std=0", "--set", "touch.nosie=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--set touch.nosie=1: touch.nosie: unknown key" in err
    assert scenex_main(["simulate", path, "--set", "exploration.budget=-1", "--out", str(tmp_path / "o")]) == 2
    assert "exploration.budget must be >= 0" in capsys.readouterr().err


def test_one_random_seed_derives_every_unset_seed():
    a = load_scenario("random_seed: 5\nrandom_objects: {count: 2}\n")
    b = load_scenario("random_seed: 5\nrandom_objects: {count: 2}\n")
    c = load_scenario("random_seed: 6\nrandom_objects: {count: 2}\n")
    seeds = (a.random_objects.seed, a.touch.seed, a.exploration.seed)
    assert seeds == (derived_seed(5, "random_objects"), derived_seed(5, "touch"), derived_seed(5, "exploration"))
    assert len(set(seeds)) == 3                                   # independent streams
    assert seeds == (b.random_objects.seed, b.touch.seed, b.exploration.seed)
    assert [o.position for o in a.all_objects()] == [o.position for o in b.all_objects()]
    assert [o.position for o in a.all_objects()] != [o.position for o in c.all_objects()]
    assert c.touch.seed != a.touch.seed
    # a seed set explicitly (file or --set) is kept; the rest still follow random_seed
    d = load_scenario("random_seed: 5\ntouch: {seed: 11}\n", overrides=["exploration.seed=12"])
    assert (d.touch.seed, d.exploration.seed) == (11, 12)
    # a Scenario made in code gets the same seeds as one loaded with the defaults
    assert Scenario().touch.seed == load_scenario("name: x\n").touch.seed == derived_seed(0, "touch")


def test_objects_module_does_not_import_the_scenario():
    import subprocess
    import sys

    code = ("import sys, scenex_drake.sim.objects; "
            "sys.exit(int('scenex_drake.sim.scenario' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_set_reaches_the_built_station(tmp_path):
    out = tmp_path / "station.dot"
    item = "objects=[{name: lone_box, shape: box, size: [0.05, 0.05, 0.05], position: [0.6, 0.0]}]"
    assert scenex_main(["diagram", str(DIAGRAMS_DIR / "tabletop_paper_demo.yaml"), "--set", item,
                        "--out", str(out)]) == 0
    dot = out.read_text()
    assert "lone_box" in dot and "red_box" not in dot


def test_ig_plans_with_the_gp_the_loop_runs():
    from scenex_drake.sim.params import gp_config, planner_config

    sc = load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml",
                       overrides=["exploration.gp_length_scale=0.09", "exploration.gp_noise_std=0.2"])
    pc = planner_config(sc, "ig")
    assert pc.strategy == "ig"
    # 9 cm on 3 cm cells; noise 0.2^2 (+ the GP's jitter); every measured cell joins the GP
    assert pc.ig_length_scale == pytest.approx(3.0) and gp_config(sc).length_scale == pytest.approx(3.0)
    assert pc.ig_noise_var == pytest.approx(0.04, abs=1e-6)
    assert pc.ig_min_var == 0.0


def test_ig_knobs_come_from_the_scenario_and_default_to_the_planners():
    from scenex_drake.core.planners import PlannerConfig
    from scenex_drake.sim.params import planner_config

    default = planner_config(load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml"), "ig")
    ref = PlannerConfig(strategy="ig")
    for name in ("ig_n_samples", "ig_sweep_length", "ig_plan_cost", "ig_prior_occ", "ig_node_floor",
                 "ig_route_below"):
        assert getattr(default, name) == getattr(ref, name), name
    sc = load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml",
                       overrides=["exploration.ig_n_samples=120", "exploration.ig_sweep_length=0.3",
                                  "exploration.ig_plan_cost=1.5", "exploration.ig_route_below=0.5"])
    pc = planner_config(sc, "ig")
    # 0.3 m on 3 cm cells
    assert (pc.ig_n_samples, pc.ig_sweep_length, pc.ig_plan_cost, pc.ig_route_below) == (120, 10, 1.5, 0.5)


@pytest.mark.parametrize("override, field", [
    ("exploration.ig_n_samples=0", "exploration.ig_n_samples"),
    ("exploration.ig_sweep_length=0.01", "exploration.ig_sweep_length"),
    ("exploration.ig_prior_occ=1.0", "exploration.ig_prior_occ"),
    ("exploration.ig_route_below=0", "exploration.ig_route_below"),
    ("exploration.ig_plan_cost=-1", "exploration.ig_plan_cost"),
    ("exploration.transit_timing=trapezoid", "exploration.transit_timing"),
    ("touch.p_misplaced=1", "touch.p_misplaced"),
    ("touch.p_misplaced=-0.1", "touch.p_misplaced"),
    ("touch.p_misplaced=.nan", "touch.p_misplaced"),
    ("exploration.speed_near_objects=0", "exploration.speed_near_objects"),
    ("exploration.speed_near_objects=1.5", "exploration.speed_near_objects"),
])
def test_bad_ig_knob_names_its_field(override, field):
    with pytest.raises(ScenexError, match=field.replace(".", r"\.")):
        load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml", overrides=[override])


def test_object_cover_holds_every_cell_an_object_reaches_into():
    from scenex_drake.core.grid import GridSpec
    from scenex_drake.sim.vision import object_cover, object_footprints

    sc = load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml")
    spec = GridSpec((10, 10), 0.03, (0.0, 0.0))  # table frame
    box = dataclasses.replace(sc.objects[0], shape="box", size=[0.03, 0.03, 0.1], yaw=0.0)
    c = sc.to_world(np.array([[0.16, 0.16]]))[0]  # table frame -> world
    box = dataclasses.replace(box, position=[float(c[0]), float(c[1])] + list(box.position[2:]))
    centre = object_footprints(sc, spec, [box])[box.name]
    cover = object_cover(sc, spec, [box])
    # the box spans 0.145..0.175 m: cell 4 (0.12-0.15) holds a 5 mm sliver of it, cell 5
    # (0.15-0.18) the rest and its centre (0.165): 1 centre cell, 2 x 2 covered cells
    assert centre.sum() == 1 and centre[5, 5]
    assert cover.sum() == 4 and cover[4:6, 4:6].all()
    assert (cover | ~centre).all()  # every centre cell is covered
    with pytest.raises(ScenexError, match="samples"):
        object_cover(sc, spec, [box], samples=0)


def test_debug_log_writes_the_named_loggers_debug_records_to_the_file_and_rejects_other_names(tmp_path, capsys):
    import logging

    from scenex_drake.sim.simulate_cli import DebugLog, check_debug_loggers

    with pytest.raises(ScenexError, match="--debug 'tracking'"):
        check_debug_loggers(["tracking"])
    assert check_debug_loggers(["scenex_drake.tracking", "drake", "scenex_drake.tracking"]) == [
        "scenex_drake.tracking", "drake"]
    tracking = logging.getLogger("scenex_drake.tracking")
    level, propagate = tracking.level, tracking.propagate
    log = DebugLog(tmp_path / "debug.log", ["scenex_drake.tracking"])
    tracking.debug("match at (%.3f, %.3f): static", 0.1, 0.2)
    logging.getLogger("scenex_drake.vision").debug("not asked for")
    tracking.warning("a warning")
    log.close()
    tracking.debug("after close")
    lines = (tmp_path / "debug.log").read_text().splitlines()
    assert len(lines) == 2
    assert lines[0].endswith("scenex_drake.tracking DEBUG: match at (0.100, 0.200): static")
    assert lines[1].endswith("WARNING: a warning")
    err = capsys.readouterr().err
    assert "a warning" in err and "match at" not in err
    assert (tracking.level, tracking.propagate) == (level, propagate)
    # the command checks the names before it builds anything
    assert scenex_main(["simulate", "--debug", "bogus", "--out", str(tmp_path / "o")]) == 2
    assert "expected a logger named scenex_drake" in capsys.readouterr().err


@pytest.mark.parametrize("other,overlap", [
    (dict(shape="box", size=[0.1, 0.1, 0.1], position=[0.59, 0.0]), True),    # 1 cm into the side
    (dict(shape="box", size=[0.1, 0.1, 0.1], position=[0.61, 0.0]), False),   # 1 cm gap
    (dict(shape="box", size=[0.1, 0.1, 0.1], position=[0.60, 0.0]), False),   # flush: touching only
    # turned 45 deg, its corner reaches 0.61 - 0.0707 = 0.539 < 0.55; at x 0.63 it stops at 0.559
    (dict(shape="box", size=[0.1, 0.1, 0.1], position=[0.61, 0.0], yaw=math.pi / 4), True),
    (dict(shape="box", size=[0.1, 0.1, 0.1], position=[0.63, 0.0], yaw=math.pi / 4), False),
    # beside the corner (0.55, 0.05): 4.2 cm from it against a 5 cm radius
    (dict(shape="cylinder", size=[0.05, 0.1], position=[0.58, 0.08]), True),
    # a flat ellipsoid above the box: its near side at y 0.045 (in), then at 0.055 (clear)
    (dict(shape="ellipsoid", size=[0.06, 0.02, 0.02], position=[0.5, 0.065]), True),
    (dict(shape="ellipsoid", size=[0.06, 0.02, 0.02], position=[0.5, 0.075]), False),
])
def test_footprints_overlap_only_where_the_outlines_meet(other, overlap):
    box = ObjectConfig(shape="box", size=[0.1, 0.1, 0.1], position=[0.5, 0.0])
    assert footprints_overlap(box, ObjectConfig(**other)) is overlap
    assert footprints_overlap(ObjectConfig(**other), box) is overlap


def test_an_object_off_the_planning_grid_is_named_in_a_warning(caplog):
    text = ("objects:\n  - {name: inside, shape: box, size: [0.06, 0.06, 0.1], position: [0.6, 0.0]}\n"
            "  - {name: outside, shape: box, size: [0.06, 0.06, 0.1], position: [0.25, 0.0]}\n")
    with caplog.at_level("WARNING", logger="scenex_drake.scenario"):
        load_scenario(text)
    lines = [r.getMessage() for r in caplog.records if "off the planning grid" in r.getMessage()]
    assert len(lines) == 1 and lines[0].startswith("objects[1] (outside) at [0.25, 0.0]")


@pytest.mark.parametrize("path", sorted(DIAGRAMS_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_scenario_loads_with_its_objects_on_the_grid(path, caplog):
    with caplog.at_level("WARNING", logger="scenex_drake.scenario"):
        sc = load_scenario(path)
    assert sc.name == path.stem and sc.all_objects()
    assert not [r for r in caplog.records if "off the planning grid" in r.getMessage()]
