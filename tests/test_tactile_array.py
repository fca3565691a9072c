"""TactileArray LeafSystem: fixed inputs, and a pad pressed on a box in a tiny plant."""

import numpy as np
import pytest
from pydrake.geometry import Box, Ellipsoid
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from tactile_rig import PADS, build_rig

from scenex_drake.errors import ScenexError
from scenex_drake.systems.tactile_array import TactileArray, _shape_pad_frame, finger_pads

PITCH = 3.4e-3


def _isolated(noise_std, seed):
    builder, plant, ta, _, _ = build_rig(noise_std=noise_std, seed=seed, detector=False)
    ctx = ta.CreateDefaultContext()
    ta.GetInputPort("contact_results").FixValue(ctx, ContactResults())
    ta.GetInputPort("body_poses").FixValue(ctx, [RigidTransform()] * plant.num_bodies())
    return ta, ctx


def test_ports_and_names():
    _, _, ta, _, _ = build_rig(detector=False)
    assert ta.get_name() == "tactile_array"
    assert [ta.get_output_port(i).get_name() for i in range(ta.num_output_ports())] == [
        "proximal_pressure", "distal_pressure", "sample_index"]
    assert ta.GetOutputPort("proximal_pressure").size() == 84
    assert ta.GetOutputPort("distal_pressure").size() == 78
    assert [(p.geometry, p.rows, p.cols) for p in finger_pads("f3")] == [
        ("f3_proximal_pad", 14, 6), ("f3_distal_pad", 13, 6)]


def test_no_contact_frames_are_seeded_noise():
    ta, ctx = _isolated(noise_std=20.0, seed=3)
    values = ta.EvalUniquePeriodicDiscreteUpdate(ctx)
    expect = np.random.default_rng((3, 0)).normal(0.0, 20.0, 84 + 78)
    np.testing.assert_array_equal(values.get_vector(0).get_value(), expect[:84])
    np.testing.assert_array_equal(values.get_vector(1).get_value(), expect[84:])
    ctx.SetTime(0.05)  # sample k = 5 draws new noise
    later = ta.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(1).get_value()
    np.testing.assert_array_equal(later, np.random.default_rng((3, 5)).normal(0.0, 20.0, 162)[84:])
    other = _isolated(noise_std=20.0, seed=4)
    assert not np.allclose(other[0].EvalUniquePeriodicDiscreteUpdate(other[1]).get_vector(0).get_value(),
                           expect[:84])
    quiet, qctx = _isolated(noise_std=0.0, seed=3)
    assert np.all(quiet.EvalUniquePeriodicDiscreteUpdate(qctx).get_vector(0).get_value() == 0.0)


def test_shape_pad_frame_puts_rows_along_the_longest_edge():
    R = _shape_pad_frame(Box(0.0442, 0.0204, 0.004)).rotation().matrix()
    np.testing.assert_array_equal(R[:, 0], [0, 1, 0])  # across = geometry y
    np.testing.assert_array_equal(R[:, 1], [1, 0, 0])  # along = geometry x
    np.testing.assert_array_equal(R[:, 2], [0, 0, -1])
    # sdh2_hand.sdf pads: x = normal (thin), y across, z along the finger
    R = _shape_pad_frame(Ellipsoid(0.003, 0.0144, 0.0337)).rotation().matrix()
    np.testing.assert_array_equal(R, [[0, 0, 1], [1, 0, 0], [0, 1, 0]])


def _press(builder, plant, joint, force=0.5, seconds=0.4):
    """Presses the rig's pad onto its obstacle with ``force`` (N) for ``seconds``;
    returns the root and plant contexts."""
    sim = Simulator(builder.Build())
    ctx = sim.get_mutable_context()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    joint.set_translation(pctx, 1e-4)
    plant.get_actuation_input_port().FixValue(pctx, [-force])
    sim.AdvanceTo(seconds)
    return ctx, pctx


@pytest.mark.parametrize("representation, rigid_obstacle", [("polygon", False), ("triangle", False),
                                                             ("polygon", True)])
def test_pad_pressed_on_box_reads_the_applied_force(representation, rigid_obstacle):
    builder, plant, ta, _, joint = build_rig(noise_std=0.0, detector=False, representation=representation,
                                             rigid_obstacle=rigid_obstacle)
    ctx, pctx = _press(builder, plant, joint)
    tctx = ta.GetMyContextFromRoot(ctx)
    distal = ta.GetOutputPort("distal_pressure").Eval(tctx).reshape(13, 6)
    proximal = ta.GetOutputPort("proximal_pressure").Eval(tctx)
    assert distal.sum() * PITCH**2 == pytest.approx(0.5, rel=0.02)
    assert np.all(proximal == 0.0)
    # flat pad on a flat box: every taxel near the mean of 0.5 N / (20.4 x 44.2 mm) = 554.5 Pa
    assert distal.mean() == pytest.approx(0.5 / (0.0204 * 0.0442), rel=0.02)
    assert distal.min() > 0.85 * distal.mean() and distal.max() < 1.15 * distal.mean()
    np.testing.assert_allclose(distal, distal[::-1, ::-1], rtol=0.1)  # symmetric about the centre


def test_point_contact_lands_under_the_contact_point():
    # rigid pad on a rigid sphere: no hydroelastic surface, point-pair fallback
    builder, plant, ta, _, joint = build_rig(noise_std=0.0, detector=False, compliant=False, obstacle="sphere",
                                             long_along_x=True)
    ctx, pctx = _press(builder, plant, joint)
    cr = plant.get_contact_results_output_port().Eval(pctx)
    assert cr.num_hydroelastic_contacts() == 0 and cr.num_point_pair_contacts() == 1
    distal = ta.GetOutputPort("distal_pressure").Eval(ta.GetMyContextFromRoot(ctx)).reshape(13, 6)
    # pad frame: y (rows) = body x, x (cols) = body y; the sphere touches at body (15, -5) mm:
    # row floor((15 + 22.1) / 3.4) = 10, col floor((-5 + 10.2) / 3.4) = 1
    r, c = np.unravel_index(np.argmax(distal), distal.shape)
    assert np.count_nonzero(distal) == 1
    assert r == 10
    assert c == 1
    assert distal[r, c] * PITCH**2 == pytest.approx(0.5, rel=0.02)


def test_unknown_pad_geometry_is_reported():
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    b2 = DiagramBuilder()
    p2, sg2 = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), b2)
    p2.Finalize()
    with pytest.raises(ScenexError, match="f1_proximal_pad"):
        TactileArray(p2, sg2.model_inspector(), PADS)
    with pytest.raises(ScenexError, match="period"):
        TactileArray(p2, sg2.model_inspector(), PADS, period=0.0)


def test_sdh2_hand_pad_frame_rows_along_the_finger_cols_across():
    """The real hand model: a box pressed 1 mm into the tip end, +y half of f3's
    distal pad lights only the rows nearest the tip and cols >= 3; the taxel area
    reaches to within 1 mm of the pad's tip end, 1.5 mm from the fingertip."""
    from pydrake.geometry import AddCompliantHydroelasticProperties, AddContactMaterial, ProximityProperties
    from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant, MultibodyPlantConfig

    from scenex_drake.sim.models import HAND_URL, make_parser
    from scenex_drake.systems.tactile_array import finger_pads

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    make_parser(plant, sg).AddModelsFromUrl(HAND_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("palm"))
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    props = ProximityProperties()
    AddCompliantHydroelasticProperties(0.01, 1e6, props)
    AddContactMaterial(dissipation=1.0, friction=CoulombFriction(0.5, 0.5), properties=props)
    probe = MultibodyPlant(1e-3)
    make_parser(probe).AddModelsFromUrl(HAND_URL)
    probe.WeldFrames(probe.world_frame(), probe.GetFrameByName("palm"))
    probe.Finalize()
    pctx0 = probe.CreateDefaultContext()
    X_WPad = probe.GetFrameByName("f3_distal_pad").CalcPoseInWorld(pctx0)
    p_pad = X_WPad.translation()
    # the hand's default posture: the distal pad faces world +x, the finger runs along world +z
    np.testing.assert_allclose(X_WPad.rotation().matrix()[:, 0], [1, 0, 0], atol=1e-9)
    tip = probe.GetFrameByName("fingertip").CalcPoseInWorld(pctx0).translation()
    grid = finger_pads("f3")[1].grid
    # taxel row 12 (the last along the finger) ends 1 mm before the pad's tip end, 1.5 mm before the tip
    top = grid.origin[1] + grid.rows * grid.pitch
    assert p_pad[2] + top == pytest.approx(tip[2] - 0.0015, abs=1e-9)
    surface_x = p_pad[0] + 0.003  # pad half-thickness along the outward normal +x
    # a 20 mm (along) x 10 mm (across) face, its near edge 5 mm from the pad's tip end
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform([surface_x - 0.001 + 0.01, p_pad[1] + 0.005, tip[2] - 0.0155]),
        Box(0.02, 0.01, 0.02), "object", props)
    plant.Finalize()
    ta = builder.AddSystem(TactileArray(plant, sg.model_inspector(), noise_std=0.0))  # default: finger f3
    builder.Connect(plant.get_contact_results_output_port(), ta.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), ta.GetInputPort("body_poses"))
    sim = Simulator(builder.Build())
    sim.AdvanceTo(0.003)  # a discrete plant reports contact results from its first step on
    pctx = plant.GetMyContextFromRoot(sim.get_context())
    results = plant.get_contact_results_output_port().Eval(pctx)
    proximal, distal = ta.images(results, plant.get_body_poses_output_port().Eval(pctx))
    assert np.all(proximal == 0.0)
    # the face spans 4.5-24.5 mm from the taxel area's tip end: rows 5..11 of 13 (row 12 is the tip)
    assert np.all(distal[:5] == 0.0) and np.all(distal[12] == 0.0) and np.all(distal[:, :3] == 0.0)
    assert np.all(distal[6:11, 3:5] > 5e3)  # pressed area reads kPa
    surface = results.hydroelastic_contact_info(0).contact_surface()
    mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
    pa = sum(field.EvaluateCartesian(f, mesh.element_centroid(f)) * mesh.area(f) for f in range(mesh.num_faces()))
    # the face lies inside the taxel area, so the taxels carry the whole surface force (sum p*A)
    assert distal.sum() * PITCH**2 == pytest.approx(pa, rel=0.02)
