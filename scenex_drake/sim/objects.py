"""Tabletop objects: their schema, geometry, seeded random placement and SDF text.

Objects stand upright on the table (cylinder axes and ellipsoid c axes vertical),
yawed about the vertical, and are free hydroelastic bodies, compliant (but an
ellipsoid that can roll: :func:`can_roll`), so the finger can touch and push them.
Placement is rejection sampling on footprint circles:
no two footprints closer than ``gap``, every footprint on the table (``gap`` from
the edge), clear of the robot base and within the reach radius.

This module knows nothing of the whole scenario: :func:`generate_objects` takes
the placement limits it needs as a :class:`PlacementArea`.
"""

import colorsys
import math
from dataclasses import dataclass, field, replace
from typing import Callable, List, Optional

import numpy as np

from scenex_drake.errors import ScenexError
from scenex_drake.sim.models import SPECKLE_URI

SHAPES = ("box", "cylinder", "ellipsoid")
ROBOT_BASE_CLEARANCE = 0.2  # m, the iiwa base cylinder (r = 0.139) plus margin
MAX_TRIES = 2000


@dataclass
class ObjectConfig:
    """One object resting on the table (hydroelastic free body; see :func:`object_sdf`).

    Attributes:
        name: model name (unique); empty = ``object_<i>``.
        shape: 'box' | 'cylinder' | 'ellipsoid'.
        size: box [lx, ly, lz]; cylinder [radius, height]; ellipsoid [a, b, c]
            semi-axes with c vertical (m).
        position: footprint centre (x, y) in W (m).
        yaw: rotation about the vertical (rad).
        color: RGBA in [0, 1].
        mass: kg.
        visible: False = no perception role: in the plant and in Meshcat, absent
            from the camera images (the paper's object hidden from vision).
    """

    name: str = ""
    shape: str = "box"
    size: List[float] = field(default_factory=lambda: [0.06, 0.06, 0.1])
    position: List[float] = field(default_factory=lambda: [0.5, 0.0])
    yaw: float = 0.0
    color: List[float] = field(default_factory=lambda: [0.8, 0.2, 0.2, 1.0])
    mass: float = 0.5
    visible: bool = True

    def height(self) -> float:
        """Vertical extent (m)."""
        return {"box": lambda s: s[2], "cylinder": lambda s: s[1],
                "ellipsoid": lambda s: 2 * s[2]}[self.shape](self.size)

    def footprint_radius(self) -> float:
        """Radius of the smallest vertical cylinder about the centre holding it (m)."""
        s = self.size
        return {"box": lambda: 0.5 * math.hypot(s[0], s[1]), "cylinder": lambda: s[0],
                "ellipsoid": lambda: max(s[0], s[1])}[self.shape]()

    def footprint_points(self, n: int = 32) -> np.ndarray:
        """Points (n, 2) going round the footprint outline in W, counter-clockwise (box corners are exact)."""
        s, c, sn = self.size, math.cos(self.yaw), math.sin(self.yaw)
        if self.shape == "box":
            local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [s[0] / 2, s[1] / 2]
        else:
            a, b = (s[0], s[0]) if self.shape == "cylinder" else (s[0], s[1])
            t = np.linspace(0, 2 * np.pi, n, endpoint=False)
            local = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
        R = np.array([[c, -sn], [sn, c]])
        return local @ R.T + np.asarray(self.position, dtype=float)


@dataclass
class RandomObjectsConfig:
    """Objects drawn from a seed (added after the listed ones, avoiding them).

    Attributes:
        seed: RNG seed; same seed, same objects. None (the default) = derived
            from the scenario's ``random_seed`` (see ``scenario.derived_seed``).
        count: how many objects.
        shapes: shapes to draw from.
        footprint: [min, max] box side / cylinder diameter / ellipsoid axis (m).
        height: [min, max] vertical extent (m).
        region: [xmin, ymin, xmax, ymax] in W where centres may go; empty = the
            grid's area.
        gap: minimum clearance between footprints and to the table edge (m).
        density: kg/m^3, gives each object's mass from its volume.
        hidden: how many of them are invisible to the cameras (the last ones).
    """

    seed: Optional[int] = None
    count: int = 3
    shapes: List[str] = field(default_factory=lambda: ["box", "cylinder", "ellipsoid"])
    footprint: List[float] = field(default_factory=lambda: [0.05, 0.11])
    height: List[float] = field(default_factory=lambda: [0.05, 0.14])
    region: List[float] = field(default_factory=list)
    gap: float = 0.03
    density: float = 400.0
    hidden: int = 0


@dataclass
class PlacementArea:
    """Where random objects may go.

    Attributes:
        region: [xmin, ymin, xmax, ymax] in W for the footprint centres (m).
        table_half_extent: (half length, half width) of the table top (m).
        to_table: maps (n, 2) world xy to table-frame xy (m).
        robot_base: (x, y) of the arm base in W (m).
        reach_radius: horizontal reach from the base (m).
    """

    region: tuple
    table_half_extent: tuple
    to_table: Callable[[np.ndarray], np.ndarray]
    robot_base: tuple
    reach_radius: float


def footprints_overlap(a: ObjectConfig, b: ObjectConfig) -> bool:
    """True when the footprints of two objects standing on the table intersect (they would interpenetrate).

    Both footprints are convex polygons (``footprint_points``; round ones as
    their inscribed 32-gon), so they are apart exactly when one edge normal of
    either separates them. Footprints that only touch do not overlap.
    """
    pa, pb = a.footprint_points(), b.footprint_points()
    if np.linalg.norm(np.mean(pa, 0) - np.mean(pb, 0)) > a.footprint_radius() + b.footprint_radius():
        return False
    for outline in (pa, pb):
        edges = np.roll(outline, -1, axis=0) - outline
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        sa, sb = pa @ normals.T, pb @ normals.T
        if np.any((sa.max(0) <= sb.min(0) + 1e-9) | (sb.max(0) <= sa.min(0) + 1e-9)):
            return False
    return True


def named(obj: ObjectConfig, i: int) -> ObjectConfig:
    """``obj``, or a copy named ``object_<i>`` when its name is empty."""
    return obj if obj.name else replace(obj, name=f"object_{i}")


def shape_volume(shape: str, size) -> float:
    """Volume (m^3) of a box [lx, ly, lz], cylinder [r, h] or ellipsoid [a, b, c]."""
    s = size
    if shape == "box":
        return s[0] * s[1] * s[2]
    if shape == "cylinder":
        return math.pi * s[0] ** 2 * s[1]
    return 4.0 / 3.0 * math.pi * s[0] * s[1] * s[2]


def shape_inertia(shape: str, size, mass: float) -> tuple:
    """Principal moments (Ixx, Iyy, Izz) about the centroid of a solid shape (kg m^2)."""
    s, m = size, mass
    if shape == "box":
        return (m * (s[1] ** 2 + s[2] ** 2) / 12, m * (s[0] ** 2 + s[2] ** 2) / 12,
                m * (s[0] ** 2 + s[1] ** 2) / 12)
    if shape == "cylinder":
        ixx = m * (3 * s[0] ** 2 + s[1] ** 2) / 12
        return (ixx, ixx, m * s[0] ** 2 / 2)
    return (m * (s[1] ** 2 + s[2] ** 2) / 5, m * (s[0] ** 2 + s[2] ** 2) / 5,
            m * (s[0] ** 2 + s[1] ** 2) / 5)


def _shape_xml(shape: str, size) -> str:
    if shape == "box":
        return f"<box><size>{size[0]:.6g} {size[1]:.6g} {size[2]:.6g}</size></box>"
    if shape == "cylinder":
        return f"<cylinder><radius>{size[0]:.6g}</radius><length>{size[1]:.6g}</length></cylinder>"
    return f"<ellipsoid><radii>{size[0]:.6g} {size[1]:.6g} {size[2]:.6g}</radii></ellipsoid>"


#: a round object's compliant mesh is at least this fine relative to its smallest radius
MESH_RADIUS_FRACTION = 0.5


def mesh_resolution(obj: ObjectConfig, hint: float) -> float:
    """The mesh resolution hint (m) for ``obj``: ``hint``, but at most half the
    smallest radius of an ellipsoid or a cylinder. A coarser mesh makes a
    small round object a crude polyhedron, and a 5 cm ellipsoid of 50 g meshed
    at 2 cm starts to wander on the table after 2 s, untouched (seed 0 of
    tabletop_random: 10 mm; 1 mm with the finer mesh). Boxes ignore the hint."""
    if obj.shape == "ellipsoid":
        return min(hint, MESH_RADIUS_FRACTION * min(obj.size))
    if obj.shape == "cylinder":
        return min(hint, MESH_RADIUS_FRACTION * obj.size[0])
    return hint


#: an ellipsoid resting on its pole can roll when its vertical semi-axis is at least this times its
#: shorter horizontal one (its cross-section in that vertical plane is about a circle, or taller)
ROLLING_POLE_RATIO = 0.9


def can_roll(obj) -> bool:
    """A ball, or an ellipsoid lying on a round side: a rest on the table that is neutral,
    unstable, or (ratio 0.9-1) only weakly stable."""
    return obj.shape == "ellipsoid" and obj.size[2] >= ROLLING_POLE_RATIO * min(obj.size[0], obj.size[1])


def object_sdf(obj, modulus: float = 1e6, resolution_hint: float = 0.02,
               dissipation: float = 5.0, friction: float = 0.6, compliance: str = "compliant") -> str:
    """SDF text of one object: body ``<name>_body`` with origin at the shape centre
    (``resolution_hint`` capped by :func:`mesh_resolution`).

    ``compliance`` 'compliant' (default) or 'rigid' hydroelastic; 'rigid' makes the
    object-table contact a cheap point contact (rigid vs rigid falls back to
    points) while the compliant pads still get a hydroelastic surface.
    An object that can roll (:func:`can_roll`) is always rigid: on Drake's
    compliant ellipsoid the table's contact force does not pass through the
    centre for every roll angle, whatever the mesh resolution, so a spheroid
    lying on its round side, tipped 0.02 rad, rocks to and fro about 0.8 rad
    and 5-36 mm (by where it lies on the table), untouched (meshed at 1.5,
    0.75 or 0.3 cm alike); rigid, it
    stays where it was put (``tests/test_scenes.py``).
    """
    if can_roll(obj):
        compliance = "rigid"
    ixx, iyy, izz = shape_inertia(obj.shape, obj.size, obj.mass)
    shape = _shape_xml(obj.shape, obj.size)
    resolution_hint = mesh_resolution(obj, resolution_hint)
    r, g, b, a = obj.color
    return f"""<?xml version="1.0"?>
<sdf version="1.9">
  <model name="{obj.name}">
    <link name="{obj.name}_body">
      <inertial><mass>{obj.mass:.6g}</mass>
        <inertia><ixx>{ixx:.6g}</ixx><ixy>0</ixy><ixz>0</ixz><iyy>{iyy:.6g}</iyy><iyz>0</iyz><izz>{izz:.6g}</izz></inertia>
      </inertial>
      <visual name="{obj.name}_visual"><geometry>{shape}</geometry>
        <material><diffuse>{r:.4g} {g:.4g} {b:.4g} {a:.4g}</diffuse>
          <drake:diffuse_map>{SPECKLE_URI}</drake:diffuse_map></material></visual>
      <collision name="{obj.name}_collision"><geometry>{shape}</geometry>
        <drake:proximity_properties><drake:{compliance}_hydroelastic/>
          <drake:hydroelastic_modulus>{modulus:.6g}</drake:hydroelastic_modulus>
          <drake:mesh_resolution_hint>{resolution_hint:.6g}</drake:mesh_resolution_hint>
          <drake:hunt_crossley_dissipation>{dissipation:.6g}</drake:hunt_crossley_dissipation>
          <drake:mu_dynamic>{friction:.6g}</drake:mu_dynamic><drake:mu_static>{friction:.6g}</drake:mu_static>
        </drake:proximity_properties></collision>
    </link>
  </model>
</sdf>
"""


def _random_color(rng: np.random.Generator) -> List[float]:
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.55, 0.9), rng.uniform(0.55, 0.9))
    return [round(r, 4), round(g, 4), round(b, 4), 1.0]


#: random ellipsoids' vertical semi-axis is at most this times the shorter horizontal one
ELLIPSOID_POLE_RATIO = 0.8

#: random cylinders keep at least this (m) between their height and their diameter
CYLINDER_DEGENERATE_GAP = 0.004


def _draw_shape(rng: np.random.Generator, shape: str, footprint, height) -> List[float]:
    lo, hi = footprint
    h = rng.uniform(*height)
    if shape == "box":
        return [rng.uniform(lo, hi), rng.uniform(lo, hi), h]
    if shape == "cylinder":
        r = rng.uniform(lo, hi) / 2
        if abs(h - 2 * r) < CYLINDER_DEGENERATE_GAP:
            # height = diameter: the medial axis of Drake's compliant cylinder mesh degenerates and the
            # contact with the table throws ("Cannot instantiate plane from normal"); move the height off it
            h = 2 * r + CYLINDER_DEGENERATE_GAP if 2 * r + CYLINDER_DEGENERATE_GAP <= height[1] \
                else 2 * r - CYLINDER_DEGENERATE_GAP
        return [r, h]
    a, b = rng.uniform(lo, hi) / 2, rng.uniform(lo, hi) / 2
    # resting on its pole, an ellipsoid is stable only if its vertical semi-axis is the shortest;
    # with c = min(a, b) it is a spheroid rolling on its round side at the least touch
    return [a, b, min(h / 2, ELLIPSOID_POLE_RATIO * min(a, b))]


def generate_objects(spec: RandomObjectsConfig, area: PlacementArea, existing) -> List[ObjectConfig]:
    """Draws ``spec.count`` objects from ``spec.seed`` in ``area`` around the ``existing`` ones.

    Args:
        spec: a RandomObjectsConfig whose seed is set (not None).
        area: the placement limits.
        existing: already placed ObjectConfigs to keep clear of.

    Returns:
        A list of named ObjectConfigs (``random_<i>``); the last ``spec.hidden``
        are invisible to the cameras.
    """
    if spec.seed is None:
        raise ScenexError("random_objects.seed is unset: load the scenario with load_scenario, "
                          "which derives it from random_seed")
    rng = np.random.default_rng(spec.seed)
    x0, y0, x1, y1 = area.region
    half_length, half_width = area.table_half_extent
    base = np.asarray(area.robot_base, dtype=float)
    placed = [(np.asarray(o.position, float), o.footprint_radius()) for o in existing]
    out = []
    for i in range(spec.count):
        for _ in range(MAX_TRIES):
            shape = str(rng.choice(spec.shapes))
            size = _draw_shape(rng, shape, spec.footprint, spec.height)
            xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            obj = ObjectConfig(name=f"random_{i}", shape=shape, size=[float(v) for v in size],
                               position=[float(xy[0]), float(xy[1])], yaw=float(rng.uniform(0, math.pi)),
                               color=_random_color(rng),
                               mass=float(max(0.05, spec.density * shape_volume(shape, size))),
                               visible=i < spec.count - spec.hidden)
            rad = obj.footprint_radius()
            if np.linalg.norm(xy - base) < ROBOT_BASE_CLEARANCE + rad or \
                    np.linalg.norm(xy - base) + rad > area.reach_radius:
                continue
            p_T = area.to_table(obj.footprint_points())
            if np.any(np.abs(p_T[:, 0]) > half_length - spec.gap) or \
                    np.any(np.abs(p_T[:, 1]) > half_width - spec.gap):
                continue
            if any(np.linalg.norm(xy - c) < rad + r + spec.gap for c, r in placed):
                continue
            placed.append((xy, rad))
            out.append(obj)
            break
        else:
            raise ScenexError(f"random_objects: could not place object {i} of {spec.count} without "
                              f"overlap in {MAX_TRIES} tries (seed {spec.seed}); lower count or sizes")
    return out
