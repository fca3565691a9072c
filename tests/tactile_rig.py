"""A tiny plant for the touch tests: a finger block on a vertical prismatic
joint above a box, with a compliant 'distal' pad on its underside (13 x 6
taxels) and a 'proximal' pad on its +x side (14 x 6). No gravity: the finger
stays where it is put until the actuation force (N, +z up) moves it."""

from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import PrismaticJoint, SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from scenex_drake.systems.contact_detector import ContactDetector
from scenex_drake.systems.tactile_array import PadSpec, TactileArray

PAD_HALF_THICKNESS = 0.002
PADS = (PadSpec("proximal", "f1_proximal_pad", 14, 6), PadSpec("distal", "f1_distal_pad", 13, 6))


def _props(modulus=None):
    p = ProximityProperties()
    if modulus is None:
        AddRigidHydroelasticProperties(0.005, p)
    else:
        AddCompliantHydroelasticProperties(0.002, modulus, p)
    AddContactMaterial(dissipation=2.0, friction=CoulombFriction(0.5, 0.5), properties=p)
    return p


def build_rig(period=0.01, noise_std=50.0, seed=0, n_calibration=50, representation="polygon",
              compliant=True, obstacle="box", detector=True, long_along_x=False, rigid_obstacle=False):
    """Returns (diagram, plant, tactile_array, detector or None, joint)."""
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=1e-3, contact_surface_representation=representation), builder)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    # compliant pads on a compliant or rigid-hydroelastic obstacle give a contact surface;
    # compliant=False (no hydroelastic properties at all) gives point contact
    obst_props = ProximityProperties() if not compliant else _props(None if rigid_obstacle else 1e6)
    if not compliant:
        AddContactMaterial(dissipation=2.0, point_stiffness=2e4, friction=CoulombFriction(0.5, 0.5),
                           properties=obst_props)
    if obstacle == "box":
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.02]), Box(0.06, 0.08, 0.04),
                                        "obstacle", obst_props)
    else:  # a small sphere under the finger, off-centre: x = +15 mm, y = -5 mm
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0.015, -0.005, -0.005]), Sphere(0.005),
                                        "obstacle", obst_props)
    finger = plant.AddRigidBody("finger", SpatialInertia.SolidBoxWithMass(0.05, 0.024, 0.05, 0.02))
    pad_props = _props(2e5) if compliant else obst_props
    X_distal = RigidTransform([0, 0, PAD_HALF_THICKNESS])
    # long_along_x: the pad's long edge along body x, so its pad frame is not the geometry frame
    distal_box = Box(0.0442, 0.0204, 0.004) if long_along_x else Box(0.0204, 0.0442, 0.004)
    plant.RegisterCollisionGeometry(finger, X_distal, distal_box, "f1_distal_pad", pad_props)
    plant.RegisterCollisionGeometry(finger, RigidTransform([0.014, 0, 0.03]), Box(0.004, 0.0204, 0.0476),
                                    "f1_proximal_pad", pad_props)
    joint = plant.AddJoint(PrismaticJoint("z", plant.world_frame(), finger.body_frame(), [0, 0, 1], damping=2.0))
    plant.AddJointActuator("z_force", joint)
    plant.Finalize()
    ta = builder.AddSystem(TactileArray(plant, sg.model_inspector(), PADS, period=period, noise_std=noise_std,
                                        seed=seed))
    builder.Connect(plant.get_contact_results_output_port(), ta.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_poses_output_port(), ta.GetInputPort("body_poses"))
    det = None
    if detector:
        det = builder.AddSystem(ContactDetector({p.name: p.rows * p.cols for p in PADS}, period=period,
                                                n_calibration=n_calibration))
        for p in PADS:
            builder.Connect(ta.GetOutputPort(f"{p.name}_pressure"), det.GetInputPort(f"{p.name}_pressure"))
    return builder, plant, ta, det, joint
