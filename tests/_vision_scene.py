"""A small rendered test scene for the vision tests (not a station).

A textured table box and a few textured coloured primitives, seen by fixed
stereo pairs (two RgbdSensors per view sharing one RenderEngineVtk, right
camera at +B along the left camera's x axis). Used until/besides the real
station so the vision stages can be tested on their own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    Cylinder,
    DepthRange,
    DepthRenderCamera,
    Ellipsoid,
    GeometryInstance,
    IllustrationProperties,
    MakeRenderEngineVtk,
    PerceptionProperties,
    RenderCameraCore,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from scenex_drake.vision.stereo import CameraIntrinsics
from scenex_drake.vision.textures import SPECKLE_PNG, write_speckle

BASELINE = 0.093
WIDTH, HEIGHT, FOV_Y = 640, 480, np.pi / 4
TABLE_TOP = 0.0


def look_at(eye, target) -> RigidTransform:
    """Drake camera pose (z forward, x right, y down) at ``eye`` looking at ``target``."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), eye)


@dataclass
class SceneObject:
    name: str
    shape: str  # "box" (size = lx, ly, lz) | "cylinder" (size = r, length) | "ellipsoid" (semi-axes a, b, c)
    size: tuple
    xy: tuple
    rgba: tuple
    visible: bool = True

    def footprint(self, x, y) -> np.ndarray:
        """True where (x, y) lies inside the object's footprint on the table."""
        dx, dy = x - self.xy[0], y - self.xy[1]
        if self.shape == "box":
            return (np.abs(dx) <= self.size[0] / 2) & (np.abs(dy) <= self.size[1] / 2)
        if self.shape == "ellipsoid":
            return (dx / self.size[0]) ** 2 + (dy / self.size[1]) ** 2 <= 1.0
        return dx**2 + dy**2 <= self.size[0] ** 2

    @property
    def height(self) -> float:
        if self.shape == "cylinder":
            return self.size[1]
        return self.size[2] * (2 if self.shape == "ellipsoid" else 1)


DEFAULT_OBJECTS = (
    SceneObject("red_box", "box", (0.07, 0.07, 0.14), (0.55, 0.10), (0.85, 0.15, 0.15, 1.0)),
    SceneObject("green_can", "cylinder", (0.04, 0.12), (0.60, -0.12), (0.15, 0.7, 0.2, 1.0)),
    SceneObject("blue_box", "box", (0.10, 0.06, 0.08), (0.75, 0.02), (0.15, 0.25, 0.85, 1.0)),
)


@dataclass
class RenderedView:
    left: np.ndarray
    right: np.ndarray
    depth: np.ndarray  # left depth (H, W) float32, inf out of range
    label: np.ndarray  # left label (H, W) int
    X_WC: np.ndarray  # 4x4 left camera pose
    target: np.ndarray  # fixation point in world


@dataclass
class Scene:
    views: list
    objects: tuple
    labels: dict  # object name -> render label value
    intrinsics: CameraIntrinsics = field(default_factory=lambda: CameraIntrinsics.from_fov_y(WIDTH, HEIGHT, FOV_Y))
    baseline: float = BASELINE
    table_label: int = -1


def _add(plant, name, shape, X_WB, rgba, texture, label=True):
    body = plant.AddRigidBody(name, SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WB)
    gi = GeometryInstance(RigidTransform(), shape, name)
    ill = IllustrationProperties()
    ill.AddProperty("phong", "diffuse", Rgba(*rgba))
    gi.set_illustration_properties(ill)
    if label:
        pp = PerceptionProperties()
        pp.AddProperty("phong", "diffuse", Rgba(*rgba))
        pp.AddProperty("phong", "diffuse_map", str(texture))
        pp.AddProperty("label", "id", RenderLabel(int(body.index())))
        gi.set_perception_properties(pp)
    plant.RegisterVisualGeometry(body, gi)
    return int(body.index())


def build_scene(view_specs, objects=DEFAULT_OBJECTS, table_size=(1.0, 0.9)) -> Scene:
    """Render each view in ``view_specs`` = [(eye, target), ...] of the scene."""
    if not SPECKLE_PNG.exists():
        write_speckle()
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    sg.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    table_label = _add(plant, "table", Box(table_size[0], table_size[1], 0.04),
                       RigidTransform([0.6, 0.0, TABLE_TOP - 0.02]), (0.75, 0.72, 0.65, 1.0), SPECKLE_PNG)
    labels = {}
    for o in objects:
        shape = {"box": Box, "ellipsoid": Ellipsoid}.get(o.shape, Cylinder)(*o.size)
        # an invisible object is rendered too (it occludes); users mask its pixels by its label
        labels[o.name] = _add(plant, o.name, shape, RigidTransform([o.xy[0], o.xy[1], TABLE_TOP + o.height / 2]),
                              o.rgba, SPECKLE_PNG)
    plant.Finalize()
    core = RenderCameraCore("vtk", CameraInfo(WIDTH, HEIGHT, FOV_Y), ClippingRange(0.05, 5.0), RigidTransform())
    pairs = []
    for eye, target in view_specs:
        X_WL = look_at(eye, target)
        cams = []
        for X in (X_WL, X_WL @ RigidTransform([BASELINE, 0.0, 0.0])):
            s = builder.AddSystem(RgbdSensor(SceneGraph.world_frame_id(), X, ColorRenderCamera(core, False),
                                             DepthRenderCamera(core, DepthRange(0.1, 4.0))))
            builder.Connect(sg.get_query_output_port(), s.query_object_input_port())
            cams.append(s)
        pairs.append((cams, X_WL, np.asarray(target, float)))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    views = []
    for (lcam, rcam), X_WL, target in pairs:
        lc, rc = lcam.GetMyContextFromRoot(ctx), rcam.GetMyContextFromRoot(ctx)
        views.append(RenderedView(
            left=lcam.color_image_output_port().Eval(lc).data[:, :, :3].copy(),
            right=rcam.color_image_output_port().Eval(rc).data[:, :, :3].copy(),
            depth=lcam.depth_image_32F_output_port().Eval(lc).data[:, :, 0].copy(),
            label=lcam.label_image_output_port().Eval(lc).data[:, :, 0].astype(np.int32),
            X_WC=X_WL.GetAsMatrix4(), target=target))
    return Scene(views, tuple(objects), labels, table_label=table_label)


def default_views():
    """Three views from the robot's side (-x), each fixating one object, ~1 m away."""
    eye = np.array([-0.2, 0.0, 0.7])
    return [(eye + [0.0, 0.05 * k, 0.0], (o.xy[0], o.xy[1], o.height / 2)) for k, o in enumerate(DEFAULT_OBJECTS)]
