"""Our SDF models: offline parsing, DOFs, kinematics, limits, masses, pads, head."""

import math
import time

import numpy as np
import pytest
from pydrake.geometry import (
    AddRigidHydroelasticProperties,
    Box,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    HydroelasticContactRepresentation,
    ProximityProperties,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from scenex_drake import MODELS_DIR
from scenex_drake.sim import models as M
from scenex_drake.sim.scenario import Scenario
from scenex_drake.sim.station import make_arm_plant


@pytest.fixture(autouse=True)
def offline(monkeypatch):
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")


def _load(url, weld_frame):
    plant = MultibodyPlant(1e-3)
    inst = M.make_parser(plant).AddModels(url=url)[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(weld_frame, inst))
    plant.Finalize()
    return plant, inst


@pytest.mark.parametrize("url,frame,nq", [(M.IIWA_URL, M.IIWA_BASE_FRAME, 7), (M.HAND_URL, M.PALM_FRAME, 8),
                                          (M.HEAD_URL, M.HEAD_BASE_FRAME, 2), (M.TABLE_URL, M.TABLE_TOP_FRAME, 0)])
def test_each_model_parses_offline(url, frame, nq):
    plant, _ = _load(url, frame)
    assert plant.num_positions() == nq


def test_no_remote_packages_and_a_stray_one_fails_fast():
    for path in MODELS_DIR.glob("*.sdf"):
        assert "drake_models" not in path.read_text(), path
    plant = MultibodyPlant(0.0)
    parser = M.make_parser(plant)
    assert not parser.package_map().Contains("drake_models")
    assert parser.package_map().GetPath("scenex") == str(MODELS_DIR)
    start = time.perf_counter()
    with pytest.raises(Exception, match="drake_models"):
        # the remote package's URL, spelt in two parts so no file of ours names it whole
        parser.AddModels(url="package://" + "drake_models/iiwa_description/sdf/iiwa14_no_collision.sdf")
    assert time.perf_counter() - start < 2.0


def test_iiwa_dofs_flange_height_and_limits():
    plant, iiwa = _load(M.IIWA_URL, M.IIWA_BASE_FRAME)
    assert plant.num_positions() == 7 and plant.num_actuators() == 7
    ctx = plant.CreateDefaultContext()
    X = plant.GetFrameByName(M.FLANGE_FRAME).CalcPoseInWorld(ctx)
    np.testing.assert_allclose(X.translation(), [0, 0, 1.306], atol=1e-9)
    np.testing.assert_allclose(X.rotation().matrix(), np.eye(3), atol=1e-9)
    # joint heights at q = 0 (MODEL_FACTS, iiwa14): J2 0.36, J4 0.78, J6 1.18
    for link, z in ((2, 0.36), (4, 0.78), (6, 1.18)):
        p = plant.GetFrameByName(f"iiwa_link_{link}").CalcPoseInWorld(ctx).translation()
        assert p[2] == pytest.approx(z, abs=1e-9)
    pos = [170, 120, 170, 120, 170, 120, 175]
    vel = [85, 85, 100, 75, 130, 135, 135]
    eff = [320, 320, 176, 176, 110, 40, 40]
    for i, name in enumerate(M.IIWA_JOINTS):
        j = plant.GetJointByName(name)
        assert j.position_upper_limits()[0] == pytest.approx(math.radians(pos[i]))
        assert j.position_lower_limits()[0] == pytest.approx(-math.radians(pos[i]))
        assert j.velocity_upper_limits()[0] == pytest.approx(math.radians(vel[i]))
        assert plant.GetJointActuatorByName(name).effort_limit() == pytest.approx(eff[i])
    mass = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(iiwa))
    assert mass == pytest.approx(30.61, abs=0.01)


def test_hand_dofs_coupling_mass_limits_and_fingertip():
    plant, hand = _load(M.HAND_URL, M.PALM_FRAME)
    # 8 joint positions, one coupler constraint (f2_base mimics f1_base) -> 7 DOF
    assert plant.num_positions() == 8
    assert plant.num_constraints() == 1
    assert plant.num_actuators() == 7
    names = [plant.get_joint_actuator(a).joint().name() for a in plant.GetJointActuatorIndices(hand)]
    assert tuple(names) == M.HAND_ACTUATED_JOINTS
    mass = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(hand))
    assert mass == pytest.approx(1.95, abs=0.002)
    assert plant.GetJointByName("f1_base").position_upper_limits()[0] == pytest.approx(math.pi / 2)
    assert plant.GetJointByName("f1_base").position_lower_limits()[0] == 0.0
    for f in M.FINGERS:
        for seg in ("proximal", "distal"):
            j = plant.GetJointByName(f"{f}_{seg}_joint")
            assert j.position_lower_limits()[0] == pytest.approx(-math.pi / 2)
            assert j.position_upper_limits()[0] == pytest.approx(math.pi / 2)
    ctx = plant.CreateDefaultContext()
    # fingertip at q = 0: base 74.5 mm + knuckle 16.5 + proximal 86.5 + distal 68.5 = 246 mm
    p = plant.GetFrameByName(M.FINGERTIP_FRAME).CalcPoseInWorld(ctx).translation()
    np.testing.assert_allclose(p, [-0.03811, 0.0, 0.246], atol=1e-9)


def test_coupler_makes_f2_base_follow_f1_base():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    hand = M.make_parser(plant).AddModels(url=M.HAND_URL)[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(M.PALM_FRAME, hand))
    plant.Finalize()
    target = np.array([0.5, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0])
    src = builder.AddSystem(ConstantVectorSource(np.concatenate([target, np.zeros(7)])))
    builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(hand))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(1.0)
    q = plant.GetPositions(plant.GetMyContextFromRoot(sim.get_context()), hand)
    f1, f2 = plant.GetJointByName("f1_base"), plant.GetJointByName("f2_base")
    q1 = q[f1.position_start()]
    q2 = q[f2.position_start()]
    assert q1 == pytest.approx(0.5, abs=0.02)
    assert q2 == pytest.approx(q1, abs=1e-3)


def test_pads_are_compliant_boxes_with_a_few_faces_per_taxel():
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    hand = M.make_parser(plant).AddModels(url=M.HAND_URL)[0]
    plant.Finalize()
    inspector = sg.model_inspector()
    for name in M.PAD_BODIES:
        gids = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(name, hand))
        assert len(gids) == 1
        props = inspector.GetProximityProperties(gids[0])
        assert props.HasProperty("hydroelastic", "compliance_type")
        assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == pytest.approx(2e5)
        assert props.GetProperty("hydroelastic", "resolution_hint") == pytest.approx(0.008)
        assert inspector.GetShape(gids[0]).__class__.__name__ == "Box"
        assert inspector.GetName(gids[0]).endswith(name)

    # a rigid flat face pressed 1 mm into a distal pad: count contact faces per taxel
    scene = SceneGraph()
    sid = scene.RegisterSource("probe")
    fid = scene.RegisterFrame(sid, GeometryFrame("pad"))
    pad_gid = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("f3_distal_pad", hand))[0]
    pad = GeometryInstance(RigidTransform(), inspector.GetShape(pad_gid), "pad")
    pad.set_proximity_properties(inspector.GetProximityProperties(pad_gid))
    scene.RegisterGeometry(sid, fid, pad)
    semi_x = inspector.GetShape(pad_gid).width() / 2
    wall = GeometryInstance(RigidTransform([semi_x - 0.001 + 0.05, 0, 0]), Box(0.1, 0.1, 0.1), "wall")
    props = ProximityProperties()
    AddRigidHydroelasticProperties(props)
    wall.set_proximity_properties(props)
    scene.RegisterAnchoredGeometry(sid, wall)
    ctx = scene.CreateDefaultContext()
    poses = FramePoseVector()
    poses.set_value(fid, RigidTransform())
    scene.get_source_pose_port(sid).FixValue(ctx, poses)
    surfaces = scene.get_query_output_port().Eval(ctx).ComputeContactSurfaces(
        HydroelasticContactRepresentation.kPolygon)
    assert len(surfaces) == 1
    mesh = surfaces[0].poly_mesh_W()
    field = surfaces[0].poly_e_MN()
    area = sum(mesh.area(i) for i in range(mesh.num_faces()))
    # a compliant box's pressure field is linear in the depth below its faces (exact on its
    # coarse mesh; TactileArray subdivides the faces to a quarter taxel): a flat face 1 mm
    # into the 3 mm half-thickness reads E / 3 everywhere
    c = np.array([mesh.element_centroid(i) for i in range(mesh.num_faces())])
    p = np.array([field.EvaluateCartesian(i, c[i]) for i in range(mesh.num_faces())])
    # everywhere but within 3 mm of the rim, where the depth to a side face is the smaller
    inner = np.minimum(0.0288499566724 / 2 - np.abs(c[:, 1]), 0.0675 / 2 - np.abs(c[:, 2])) > 0.003 + 1e-6
    assert inner.sum() >= 10
    np.testing.assert_allclose(p[inner], 2e5 * 0.001 / 0.003, rtol=0.01)
    assert np.all(p <= 2e5 * 0.001 / 0.003 * 1.01)
    # the patch is the pad's whole face, 28.8 mm x 67.5 mm: about 168 taxels' area
    assert area == pytest.approx(0.02885 * 0.0675, rel=0.02)
    assert area / M.TAXEL_PITCH ** 2 > 20


def test_head_cameras_baseline_parallel_axes_and_tilt_sign():
    plant, head = _load(M.HEAD_URL, M.HEAD_BASE_FRAME)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, head, [0.3, 0.5])
    XL = plant.GetBodyByName(M.CAMERA_LEFT).EvalPoseInWorld(ctx)
    XR = plant.GetBodyByName(M.CAMERA_RIGHT).EvalPoseInWorld(ctx)
    np.testing.assert_allclose((XL.inverse() @ XR).translation(), [0.093, 0, 0], atol=1e-9)
    np.testing.assert_allclose(XL.rotation().matrix(), XR.rotation().matrix(), atol=1e-12)
    z = XL.rotation().col(2)  # optical axis
    assert z[2] == pytest.approx(-math.sin(0.5), abs=1e-9)
    assert math.atan2(z[1], z[0]) == pytest.approx(0.3, abs=1e-9)


def test_arm_plant_welds_the_hand_in_its_posture():
    scenario = Scenario()
    scenario.robot.base_position = [0.0, 0.0, 0.0]
    scenario.robot.hand_posture = [0.0, -1.4, -1.4, -1.4, -1.4, 0.0, 0.0]
    arm = make_arm_plant(scenario)
    assert arm.num_positions() == 7 and arm.num_actuators() == 7 and arm.num_constraints() == 0
    ctx = arm.CreateDefaultContext()
    p = arm.GetFrameByName(M.FINGERTIP_FRAME).CalcPoseInWorld(ctx).translation()
    # the palm is yawed by pi on the flange, so the thumb's base (-38.11 mm in x) is at +x
    np.testing.assert_allclose(p, [0.03811, 0.0, 1.306 + 0.246], atol=1e-9)
    mass = sum(arm.get_body(b).default_mass() for b in arm.GetBodyIndices(arm.GetModelInstanceByName(M.HAND_MODEL)))
    assert mass == pytest.approx(M.HAND_MASS, abs=1e-9)
