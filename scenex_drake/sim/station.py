"""The station: a scenario turned into one Drake Diagram (plant, controllers, cameras).

:func:`make_station` returns the Diagram; :func:`build_station` returns a
:class:`Station` holding it with the plant and the model instances.

Subsystems (names): ``plant``, ``scene_graph``, ``iiwa_controller``
(InverseDynamicsController on the arm-only plant of :func:`make_arm_plant`),
``iiwa_desired_state`` (position -> state by discrete derivative, when the
arm is commanded by position alone),
``hand_controller`` (the held hand posture, fed to the plant's own implicit PD on
the hand actuators), ``head_command`` (pan/tilt -> desired head state, plant PD),
``camera_left`` / ``camera_right`` (RgbdSensors sharing one RenderEngineVtk named
``vtk``, on the head's camera bodies), and with a Meshcat ``meshcat_visualizer``
(and ``contact_visualizer``).

Exported ports:
    inputs:
        iiwa_position: (7,) commanded iiwa joint angles (rad), or with
            ``arm_command="state_and_acceleration"`` instead
            iiwa_state_desired: (14,) reference [q (rad), v (rad/s)] and
            iiwa_acceleration_desired: (7,) reference acceleration (rad/s^2).
        head_position: (2,) commanded head (pan, tilt) (rad).
    outputs:
        iiwa_state: (14,) iiwa [q (rad), v (rad/s)].
        iiwa_generalized_contact_forces: (7,) contact forces at the iiwa's
            joints (N m), from contact anywhere on the arm or the hand.
        head_state: (4,) head [pan, tilt, pan rate, tilt rate].
        left_color_image / right_color_image: ImageRgba8U (height x width x 4).
        left_depth_image / right_depth_image: ImageDepth32F (m; inf out of range).
        left_label_image / right_label_image: ImageLabel16I (body index per pixel,
            background RenderLabel.kEmpty = 32766).
        X_WC_left / X_WC_right: RigidTransform, camera body pose = camera pose.
        contact_results: ContactResults of the plant.
        body_poses: list of RigidTransform, X_WB per BodyIndex.
        query_object: SceneGraph QueryObject.
        plant_state: the whole plant state vector.

The images render whenever they are evaluated with a changed context: sample them
in periodic updates, never from a path evaluated every plant step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    Box,
    ClippingRange,
    CollisionFilterDeclaration,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    ProximityProperties,
    RenderCameraCore,
    RenderEngineVtkParams,
    Role,
    RoleAssign,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import JointActuatorIndex
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain, StateInterpolatorWithDiscreteDerivative
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from scenex_drake.errors import ScenexError
from scenex_drake.sim import models as M
from scenex_drake.sim.objects import object_sdf
from scenex_drake.sim.scenario import Scenario

RENDERER = "vtk"
OBJECT_DROP = 0.0005  # m, objects start this far above the table and settle
# palm yawed by pi on the flange: with the arm bent forward in its plane (q1 = q3 =
# q5 = q7 = 0) the pads then face away from the robot, so facing any direction of
# motion keeps joint 7 near the middle of its +/-175 deg range
X_FLANGE_PALM = RigidTransform(RotationMatrix.MakeZRotation(np.pi))
#: frame rate of a recorded replay (frames/s). Drake's visualizer keyframes every
#: body at every frame, moving or not, so a replay grows with fps x simulated time
#: (about 17 kB per simulated second at 1 frame/s here): at the live view's 25 Hz
#: the demo's replay was 42 MB. The browser interpolates between keyframes, so the
#: arm still moves smoothly; a 3 cm sweep (0.375 s) spans two frames
RECORD_FPS = 5.0


@dataclass
class Station:
    """The built station and handles into it.

    Attributes:
        diagram: the Diagram (exported ports in the module docstring).
        plant, scene_graph: the subsystems ``plant`` and ``scene_graph``.
        scenario: the Scenario it was built from.
        iiwa, hand, head, table: model instances.
        objects: name -> model instance of each object, in scenario order.
        object_configs: the objects (listed + generated) that were placed.
        arm_plant: the controller's arm-only plant (see :func:`make_arm_plant`).
    """

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: object
    scenario: Scenario
    iiwa: object
    hand: object
    head: object
    table: object
    objects: dict = field(default_factory=dict)
    object_configs: list = field(default_factory=list)
    arm_plant: MultibodyPlant | None = None

    def object_body(self, name: str):
        """The free body of object ``name``."""
        return self.plant.GetBodyByName(f"{name}_body", self.objects[name])

    def fix_default_inputs(self, context) -> None:
        """Holds the arm at q0 and points the head at its first pose."""
        q0 = np.asarray(self.scenario.robot.iiwa_q0, dtype=float)
        if self.diagram.HasInputPort("iiwa_position"):
            self.diagram.GetInputPort("iiwa_position").FixValue(context, q0)
        else:
            self.diagram.GetInputPort("iiwa_state_desired").FixValue(context, np.concatenate([q0, np.zeros(7)]))
            self.diagram.GetInputPort("iiwa_acceleration_desired").FixValue(context, np.zeros(7))
        self.diagram.GetInputPort("head_position").FixValue(context, self.scenario.home_pan_tilt())

    def hidden_labels(self) -> list:
        """Render labels (body indices) of the objects excluded from visual observation."""
        return [int(self.object_body(o.name).index()) for o in self.object_configs if not o.visible]

    def robot_labels(self) -> list:
        """Render labels (body indices) of the iiwa's and the hand's bodies: the robot's own
        pixels, which the vision chain masks (self-filtering, as a real robot does from its
        kinematic model and the joint encoders)."""
        return [int(b) for inst in (self.iiwa, self.hand) for b in self.plant.GetBodyIndices(inst)]


def X_W_base(position, yaw: float) -> RigidTransform:
    """A pose from a position (3,) and a yaw about +z."""
    return RigidTransform(RollPitchYaw(0.0, 0.0, yaw), np.asarray(position, dtype=float))


def hand_positions(posture) -> np.ndarray:
    """The hand's 8 joint positions (plant order) from the 7 actuated posture values.

    Plant order of the hand model: f1_base, f1_proximal, f1_distal, f2_base,
    f2_proximal, f2_distal, f3_proximal, f3_distal; f2_base = f1_base (coupler).
    """
    p = [float(v) for v in posture]
    return np.array([p[0], p[1], p[2], p[0], p[3], p[4], p[5], p[6]])


def _plant_config(scenario: Scenario) -> MultibodyPlantConfig:
    return scenario.plant


def _add_robot(plant: MultibodyPlant, parser, scenario: Scenario):
    iiwa = parser.AddModels(url=M.IIWA_URL)[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(M.IIWA_BASE_FRAME, iiwa),
                     X_W_base(scenario.robot.base_position, scenario.robot.base_yaw))
    hand = parser.AddModels(url=M.HAND_URL)[0]
    plant.WeldFrames(plant.GetFrameByName(M.FLANGE_FRAME, iiwa), plant.GetFrameByName(M.PALM_FRAME, hand),
                     X_FLANGE_PALM)
    return iiwa, hand


def make_arm_plant(scenario: Scenario) -> MultibodyPlant:
    """The controller plant: the iiwa with the hand welded rigid in its posture.

    Same base pose as in the station, so world frames agree; frames ``flange``,
    ``palm`` and ``fingertip`` exist. 7 positions; for IK, DiffIK and the
    inverse-dynamics controller. Finalized.
    """
    # hand body poses in the palm frame at the scenario posture, from a hand-only plant
    hand_only = MultibodyPlant(0.0)
    h = M.make_parser(hand_only).AddModels(url=M.HAND_URL)[0]
    hand_only.WeldFrames(hand_only.world_frame(), hand_only.GetFrameByName(M.PALM_FRAME, h))
    hand_only.Finalize()
    ctx = hand_only.CreateDefaultContext()
    hand_only.SetPositions(ctx, h, hand_positions(scenario.robot.hand_posture))
    palm = hand_only.GetBodyByName("sdh_palm", h)
    X_PB = {hand_only.get_body(b).name(): hand_only.CalcRelativeTransform(
        ctx, palm.body_frame(), hand_only.get_body(b).body_frame()) for b in hand_only.GetBodyIndices(h)}

    plant = MultibodyPlant(scenario.plant.time_step)
    parser = M.make_parser(plant)
    _, hand = _add_robot(plant, parser, scenario)
    for cid in list(plant.GetConstraintIds()):
        plant.RemoveConstraint(cid)
    # GetJointActuatorIndices(instance) is empty before Finalize: scan them all
    actuator_of = {}
    for a in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(a))
        actuator_of[int(actuator.joint().index())] = actuator
    for j in list(plant.GetJointIndices(hand)):
        joint = plant.get_joint(j)
        if joint.num_positions() == 0:
            continue
        child = joint.child_body()
        if int(j) in actuator_of:
            plant.RemoveJointActuator(actuator_of[int(j)])
        plant.RemoveJoint(joint)
        plant.WeldFrames(plant.GetBodyByName("sdh_palm", hand).body_frame(), child.body_frame(),
                         X_PB[child.name()])
    plant.set_name("arm_plant")
    plant.Finalize()
    return plant


def _assign_pad_properties(plant, scene_graph, hand, scenario: Scenario) -> None:
    p = scenario.contact
    for name in M.PAD_BODIES:
        body = plant.GetBodyByName(name, hand)
        for gid in plant.GetCollisionGeometriesForBody(body):
            props = ProximityProperties()
            AddCompliantHydroelasticProperties(p.pad_resolution_hint, p.pad_hydroelastic_modulus, props)
            AddContactMaterial(p.hunt_crossley_dissipation, None, CoulombFriction(0.5, 0.5), props)
            scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)


def _head_sdf(baseline: float) -> str:
    text = M.model_path("stereo_head.sdf").read_text()
    if abs(baseline - M.MODEL_BASELINE) < 1e-12:
        return text
    old = '0.03 -0.0465 0 -1.57079632679 0 -1.57079632679'
    if old not in text:
        raise ScenexError("models/stereo_head.sdf: camera_right pose not found; cannot set stereo.baseline")
    return text.replace(old, f'0.03 {0.0465 - baseline:.9g} 0 -1.57079632679 0 -1.57079632679')


def _add_cameras(builder, plant, scene_graph, head, scenario: Scenario) -> dict:
    c = scenario.stereo
    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    info = CameraInfo(c.width, c.height, c.vertical_fov())
    core = RenderCameraCore(RENDERER, info, ClippingRange(c.near, c.far), RigidTransform())
    color = ColorRenderCamera(core, False)
    depth = DepthRenderCamera(core, DepthRange(c.near, c.far))
    sensors = {}
    for side, body_name in (("left", M.CAMERA_LEFT), ("right", M.CAMERA_RIGHT)):
        body = plant.GetBodyByName(body_name, head)
        sensor = builder.AddSystem(RgbdSensor(plant.GetBodyFrameIdOrThrow(body.index()),
                                              RigidTransform(), color, depth))
        sensor.set_name(f"camera_{side}")
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        builder.ExportOutput(sensor.color_image_output_port(), f"{side}_color_image")
        builder.ExportOutput(sensor.depth_image_32F_output_port(), f"{side}_depth_image")
        builder.ExportOutput(sensor.label_image_output_port(), f"{side}_label_image")
        builder.ExportOutput(sensor.body_pose_in_world_output_port(), f"X_WC_{side}")
        sensors[side] = sensor
    return sensors


def build_station(scenario: Scenario, meshcat: Meshcat | None = None,
                  arm_command: str = "position") -> Station:
    """Builds the station Diagram for ``scenario``; adds Meshcat visualizers if given.

    ``arm_command`` is how the iiwa is commanded: ``"position"`` (input
    ``iiwa_position``) or ``"state_and_acceleration"`` (inputs
    ``iiwa_state_desired`` and ``iiwa_acceleration_desired``, for a planned
    trajectory).
    """
    if arm_command not in ("position", "state_and_acceleration"):
        raise ScenexError(f"arm_command must be 'position' or 'state_and_acceleration', got {arm_command!r}")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(_plant_config(scenario), builder)
    parser = M.make_parser(plant, scene_graph)

    iiwa, hand = _add_robot(plant, parser, scenario)
    head = parser.AddModelsFromString(_head_sdf(scenario.stereo.baseline), "sdf")[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(M.HEAD_BASE_FRAME, head),
                     X_W_base(scenario.head.base_position, scenario.head.base_yaw))
    t = scenario.table
    table = parser.AddModelsFromString(M.table_sdf(t.length, t.width, t.thickness,
                                                   max(t.height - t.thickness, 0.01)), "sdf")[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(M.TABLE_TOP_FRAME, table),
                     RigidTransform(scenario.X_WT()))
    base_z = scenario.robot.base_position[2]
    if base_z > 0.01:  # a pedestal under the arm, for the eye only
        plant.RegisterVisualGeometry(
            plant.world_body(), RigidTransform([scenario.robot.base_position[0] - 0.015,
                                                scenario.robot.base_position[1], base_z / 2]),
            Box(0.3, 0.3, base_z), "pedestal", np.array([0.35, 0.35, 0.38, 1.0]))

    p = scenario.contact
    object_configs = scenario.all_objects()
    objects = {}
    for obj in object_configs:
        inst = parser.AddModelsFromString(
            object_sdf(obj, p.object_hydroelastic_modulus, p.object_resolution_hint,
                       p.hunt_crossley_dissipation, p.friction, p.object_compliance), "sdf")[0]
        objects[obj.name] = inst
        z = t.height + obj.height() / 2 + OBJECT_DROP
        plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName(f"{obj.name}_body", inst),
                                     RigidTransform(RollPitchYaw(0, 0, obj.yaw),
                                                    [obj.position[0], obj.position[1], z]))

    plant.Finalize()
    plant.SetDefaultPositions(iiwa, np.asarray(scenario.robot.iiwa_q0, dtype=float))
    plant.SetDefaultPositions(hand, hand_positions(scenario.robot.hand_posture))
    plant.SetDefaultPositions(head, scenario.home_pan_tilt())

    # the robot never collides with itself (primitive shapes overlap at the joints)
    robot_bodies = [plant.get_body(b) for inst in (iiwa, hand) for b in plant.GetBodyIndices(inst)]
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(plant.CollectRegisteredGeometries(robot_bodies)))
    _assign_pad_properties(plant, scene_graph, hand, scenario)
    # objects with visible = false stay rendered (they occlude what is behind them);
    # the vision chain masks their pixels by label (Station.hidden_labels)

    # iiwa: inverse dynamics on the arm-only plant, position command -> desired state
    arm_plant = make_arm_plant(scenario)
    r = scenario.robot
    with_reference = arm_command == "state_and_acceleration"
    controller = builder.AddSystem(InverseDynamicsController(
        arm_plant, np.full(7, r.kp), np.full(7, r.ki), np.full(7, r.kd), with_reference))
    controller.set_name("iiwa_controller")
    builder.Connect(plant.get_state_output_port(iiwa), controller.get_input_port_estimated_state())
    builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(iiwa))
    if with_reference:  # a planned trajectory: its own velocity and acceleration
        builder.ExportInput(controller.get_input_port_desired_state(), "iiwa_state_desired")
        builder.ExportInput(controller.get_input_port_desired_acceleration(), "iiwa_acceleration_desired")
    else:  # positions only: the velocity by a discrete derivative
        desired = builder.AddSystem(StateInterpolatorWithDiscreteDerivative(7, scenario.plant.time_step, True))
        desired.set_name("iiwa_desired_state")
        builder.Connect(desired.get_output_port(), controller.get_input_port_desired_state())
        builder.ExportInput(desired.get_input_port(), "iiwa_position")

    # hand: the plant's implicit PD (drake:controller_gains) holds the posture
    n_hand = plant.num_actuated_dofs(hand)
    hand_src = builder.AddSystem(ConstantVectorSource(
        np.concatenate([np.asarray(r.hand_posture, dtype=float), np.zeros(n_hand)])))
    hand_src.set_name("hand_controller")
    builder.Connect(hand_src.get_output_port(), plant.get_desired_state_input_port(hand))

    # head: pan/tilt -> [pan, tilt, 0, 0] desired state of the plant's PD
    head_cmd = builder.AddSystem(MatrixGain(np.vstack([np.eye(2), np.zeros((2, 2))])))
    head_cmd.set_name("head_command")
    builder.Connect(head_cmd.get_output_port(), plant.get_desired_state_input_port(head))
    builder.ExportInput(head_cmd.get_input_port(), "head_position")

    _add_cameras(builder, plant, scene_graph, head, scenario)

    builder.ExportOutput(plant.get_state_output_port(iiwa), "iiwa_state")
    builder.ExportOutput(plant.get_generalized_contact_forces_output_port(iiwa), "iiwa_generalized_contact_forces")
    builder.ExportOutput(plant.get_state_output_port(head), "head_state")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")

    if meshcat is not None:
        m = scenario.meshcat
        vis = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat,
            MeshcatVisualizerParams(publish_period=m.publish_period, role=Role.kIllustration))
        vis.set_name("meshcat_visualizer")
        if m.show_contacts:
            cv = ContactVisualizer.AddToBuilder(builder, plant, meshcat,
                                                ContactVisualizerParams(publish_period=m.publish_period))
            cv.set_name("contact_visualizer")

    diagram = builder.Build()
    diagram.set_name("station")
    return Station(diagram=diagram, plant=plant, scene_graph=scene_graph, scenario=scenario,
                   iiwa=iiwa, hand=hand, head=head, table=table, objects=objects,
                   object_configs=object_configs, arm_plant=arm_plant)


def start_recording(meshcat: Meshcat, live: bool = False, fps: float = RECORD_FPS) -> None:
    """Starts recording everything published with a time into ``meshcat``
    (robot, contact forces, overlay) at ``fps`` frames/s, independently of the
    visualizers' publish period; ``live`` keeps a connected browser updating
    too. Finish with ``meshcat.StopRecording(); meshcat.PublishRecording()``."""
    meshcat.StartRecording(frames_per_second=fps, set_visualizations_while_recording=live)


def make_station(scenario: Scenario, meshcat: Meshcat | None = None) -> Diagram:
    """The station Diagram for ``scenario`` (see the module docstring for its ports)."""
    return build_station(scenario, meshcat).diagram
