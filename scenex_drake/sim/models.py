"""Our own Drake models (package ``scenex`` under ``models/``) and the names in them.

Everything resolves offline: :func:`make_parser` builds a Parser whose package map
knows ``scenex`` and has ``drake_models`` (Drake's only remote package) removed, so
a stray URL into the remote ``drake_models`` package fails at once instead of trying to download.

Model files (``package://scenex/<file>``):

* ``iiwa14.sdf`` (model ``iiwa14``): links ``iiwa_link_0`` … ``iiwa_link_7``,
  revolute joints ``iiwa_joint_1`` … ``iiwa_joint_7`` (URDF convention, each about
  its child link's +z), frame ``flange`` on ``iiwa_link_7``, 1.306 m above
  ``iiwa_link_0`` at q = 0 and with the same orientation as the base.
* ``sdh2_hand.sdf`` (model ``sdh2_hand``), welded by the station with frame
  ``palm`` on ``flange``, yawed by pi about the flange's +z (``station.X_FLANGE_PALM``).
  Bodies: ``sdh_palm``; per finger ``fN``
  (N = 1, 2, 3): ``fN_knuckle``, ``fN_proximal``, ``fN_distal`` and the tactile pad
  bodies ``fN_proximal_pad`` (6 x 14 taxels) and ``fN_distal_pad`` (6 x 13 taxels),
  3.4 mm pitch; each pad body carries one compliant-hydroelastic box collision
  geometry with the pad's name, 3 mm proud of the phalanx (the distal ones 67.5 mm
  long, to within 0.5 mm of the fingertip). Pad frame: origin at the pad's centre,
  +x = outward pad normal, +y across the finger (6 taxels), +z along the finger
  towards the tip; the distal taxel area lies towards the tip
  (``systems.tactile_array.finger_pads``). Joints: ``f1_base`` (actuated) and ``f2_base`` (a
  ``drake:mimic`` of ``f1_base``, i.e. a coupler constraint, unactuated), and per
  finger ``fN_proximal_joint``, ``fN_distal_joint``: 8 joint positions, 7 degrees of
  freedom, 7 actuators with plant-side PD gains. ``f3`` is the thumb (fixed base)
  and the exploring finger; frame ``fingertip`` sits at the tip of ``f3_distal``,
  +z out of the tip, +x = the pad normal (the direction the pads face).
* ``stereo_head.sdf`` (model ``stereo_head``): ``head_base`` (welded by the
  station), joints ``head_pan`` (+z) and ``head_tilt`` (+y, positive looks down),
  camera bodies ``camera_left`` and ``camera_right`` (Drake camera convention:
  +z optical axis, +x right, +y down), 93 mm apart along +x of the camera frame.
* ``table.sdf`` (model ``table``): body ``table_link``, frame ``table_top`` at the
  centre of the top surface; the default size. The station builds the scenario's table from
  :func:`table_sdf` so its size follows the scenario.
"""

from __future__ import annotations

import os
from pathlib import Path

from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from scenex_drake import MODELS_DIR

PACKAGE_NAME = "scenex"
IIWA_URL = "package://scenex/iiwa14.sdf"
HAND_URL = "package://scenex/sdh2_hand.sdf"
HEAD_URL = "package://scenex/stereo_head.sdf"
TABLE_URL = "package://scenex/table.sdf"

IIWA_MODEL = "iiwa14"
HAND_MODEL = "sdh2_hand"
HEAD_MODEL = "stereo_head"
TABLE_MODEL = "table"

IIWA_BASE_FRAME = "iiwa_link_0"
IIWA_JOINTS = tuple(f"iiwa_joint_{i}" for i in range(1, 8))
FLANGE_FRAME = "flange"
PALM_FRAME = "palm"
FINGERTIP_FRAME = "fingertip"
EXPLORING_FINGER = "f3"
FINGERS = ("f1", "f2", "f3")
# hand joints in the order of the hand's actuators (= the scenario's hand posture);
# f2_base is absent: it follows f1_base through the coupler constraint
HAND_ACTUATED_JOINTS = ("f1_base", "f1_proximal_joint", "f1_distal_joint",
                        "f2_proximal_joint", "f2_distal_joint",
                        "f3_proximal_joint", "f3_distal_joint")
PAD_BODIES = tuple(f"{f}_{seg}_pad" for f in FINGERS for seg in ("proximal", "distal"))
#: the exploring finger's distal link and pad: they measure by touching, so the links'
#: clearance from seen objects (planning.clearance) leaves them out
SENSING_BODIES = (f"{EXPLORING_FINGER}_distal", f"{EXPLORING_FINGER}_distal_pad")
TAXEL_PITCH = 0.0034  # m
HEAD_BASE_FRAME = "head_base"
HEAD_JOINTS = ("head_pan", "head_tilt")
CAMERA_LEFT = "camera_left"
CAMERA_RIGHT = "camera_right"
MODEL_BASELINE = 0.093  # m, camera_left -> camera_right along the camera +x
TABLE_TOP_FRAME = "table_top"

IIWA_FLANGE_HEIGHT = 1.306  # m above the base at q = 0 (MODEL_FACTS, iiwa14)
HAND_MASS = 1.9495  # kg, the SDH-2's 1.95 kg


def pad_body_name(finger: str, segment: str) -> str:
    """Name of the pad body on ``finger`` ('f1'..'f3'), ``segment`` 'proximal'|'distal'."""
    return f"{finger}_{segment}_pad"


def add_package_paths(parser: Parser) -> Parser:
    """Registers ``package://scenex`` and drops the remote ``drake_models`` package."""
    package_map = parser.package_map()
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")
    if not package_map.Contains(PACKAGE_NAME):
        package_map.Add(PACKAGE_NAME, str(MODELS_DIR))
    return parser


def make_parser(plant: MultibodyPlant, scene_graph=None) -> Parser:
    """Builds a Parser for ``plant`` that resolves our models offline.

    Drake 1.51's default PackageMap registers the remote ``drake_models`` package
    while it is constructed, and that throws when ``DRAKE_ALLOW_NETWORK=none``
    (as our test scripts set). The variable is relaxed only while the Parser is
    constructed; the remote package is removed right after, so nothing can download.
    """
    saved = os.environ.get("DRAKE_ALLOW_NETWORK")
    if saved is not None and "package_map" not in saved.split(":"):
        os.environ["DRAKE_ALLOW_NETWORK"] = "package_map"
    try:
        parser = Parser(plant, scene_graph) if scene_graph is not None else Parser(plant)
    finally:
        if saved is not None:
            os.environ["DRAKE_ALLOW_NETWORK"] = saved
    return add_package_paths(parser)


def model_path(filename: str) -> Path:
    """Absolute path of a file in ``models/``."""
    return MODELS_DIR / filename


#: grey speckle texture (scenex_drake.vision.textures) multiplied into the table
#: top's colour so that stereo matching finds texture on it.
SPECKLE_URI = "package://scenex/textures/speckle.png"


def table_sdf(length: float = 1.0, width: float = 0.8, thickness: float = 0.04,
              leg_height: float = 0.71, color=(0.72, 0.6, 0.45, 1.0)) -> str:
    """SDF text of the table: a rigid-hydroelastic top on four legs.

    One body ``table_link`` (the station welds its frame ``table_top`` to the world);
    its origin is the centre of the top surface (+z up);
    ``length`` runs along the table's x, ``width`` along its y (m).
    """
    r, g, b, a = color
    leg_x, leg_y = length / 2 - 0.04, width / 2 - 0.04
    legs = "\n".join(
        f'      <visual name="leg_{i}"><pose>{sx * leg_x:.6g} {sy * leg_y:.6g} '
        f'{-thickness - leg_height / 2:.6g} 0 0 0</pose><geometry><cylinder><radius>0.02</radius>'
        f'<length>{leg_height:.6g}</length></cylinder></geometry>'
        f'<material><diffuse>0.3 0.3 0.3 1</diffuse></material></visual>'
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))))
    return f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{TABLE_MODEL}">
    <link name="table_link">
      <inertial><mass>20</mass><inertia><ixx>1</ixx><ixy>0</ixy><ixz>0</ixz><iyy>1</iyy><iyz>0</iyz><izz>1</izz></inertia></inertial>
      <visual name="top_visual"><pose>0 0 {-thickness / 2:.6g} 0 0 0</pose>
        <geometry><box><size>{length:.6g} {width:.6g} {thickness:.6g}</size></box></geometry>
        <material><diffuse>{r} {g} {b} {a}</diffuse>
          <drake:diffuse_map>{SPECKLE_URI}</drake:diffuse_map></material></visual>
      <collision name="top_collision"><pose>0 0 {-thickness / 2:.6g} 0 0 0</pose>
        <geometry><box><size>{length:.6g} {width:.6g} {thickness:.6g}</size></box></geometry>
        <drake:proximity_properties><drake:rigid_hydroelastic/>
          <drake:mu_dynamic>0.6</drake:mu_dynamic><drake:mu_static>0.6</drake:mu_static>
          <drake:hunt_crossley_dissipation>5</drake:hunt_crossley_dissipation>
        </drake:proximity_properties></collision>
{legs}
    </link>
    <frame name="{TABLE_TOP_FRAME}" attached_to="table_link"/>
  </model>
</sdf>
"""
