"""Tabletop objects: seeded random placement and their SDF text.

Objects stand upright on the table (cylinder axes and ellipsoid c axes vertical),
yawed about the vertical, and are free compliant-hydroelastic bodies, so the finger
can touch and push them. Placement is rejection sampling on footprint circles:
no two footprints closer than ``gap``, every footprint on the table (``gap`` from
the edge), clear of the robot base and within the reach radius.
"""

from __future__ import annotations

import colorsys
import math
from typing import List

import numpy as np

from scenex_drake.errors import ScenexError
from scenex_drake.sim.models import SPECKLE_URI

ROBOT_BASE_CLEARANCE = 0.2  # m, the iiwa base cylinder (r = 0.139) plus margin
MAX_TRIES = 2000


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


def object_sdf(obj, modulus: float = 1e6, resolution_hint: float = 0.02,
               dissipation: float = 5.0, friction: float = 0.6, compliance: str = "compliant") -> str:
    """SDF text of one object: body ``<name>_body`` with origin at the shape centre.

    ``compliance`` 'compliant' (default) or 'rigid' hydroelastic; 'rigid' makes the
    object-table contact a cheap point contact (rigid vs rigid falls back to
    points) while the compliant pads still get a hydroelastic surface.
    """
    ixx, iyy, izz = shape_inertia(obj.shape, obj.size, obj.mass)
    shape = _shape_xml(obj.shape, obj.size)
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


def _draw_shape(rng: np.random.Generator, shape: str, footprint, height) -> List[float]:
    lo, hi = footprint
    h = rng.uniform(*height)
    if shape == "box":
        return [rng.uniform(lo, hi), rng.uniform(lo, hi), h]
    if shape == "cylinder":
        return [rng.uniform(lo, hi) / 2, h]
    a, b = rng.uniform(lo, hi) / 2, rng.uniform(lo, hi) / 2
    # c <= min(a, b) keeps the ellipsoid stable on its pole
    return [a, b, min(h / 2, a, b)]


def generate_objects(scenario, spec, existing) -> list:
    """Draws ``spec.count`` objects from ``spec.seed`` around the ``existing`` ones.

    Args:
        scenario: the Scenario (table, grid, robot base, reach radius).
        spec: a RandomObjectsConfig.
        existing: already placed ObjectConfigs to keep clear of.

    Returns:
        A list of named ObjectConfigs (``random_<i>``); the last ``spec.hidden``
        are invisible to the cameras.
    """
    from scenex_drake.sim.scenario import ObjectConfig

    rng = np.random.default_rng(spec.seed)
    table = scenario.table
    if spec.region:
        x0, y0, x1, y1 = spec.region
    else:
        g = scenario.grid
        corners_T = np.array([[g.origin[0], g.origin[1]], [g.origin[0] + g.extent[0], g.origin[1]],
                              [g.origin[0], g.origin[1] + g.extent[1]],
                              [g.origin[0] + g.extent[0], g.origin[1] + g.extent[1]]])
        corners_W = scenario.to_world(corners_T)
        (x0, y0), (x1, y1) = corners_W.min(axis=0), corners_W.max(axis=0)
    base = np.asarray(scenario.robot.base_position[:2], dtype=float)
    reach = scenario.exploration.reach_radius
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
                    np.linalg.norm(xy - base) + rad > reach:
                continue
            p_T = scenario.to_table(obj.footprint_points())
            if np.any(np.abs(p_T[:, 0]) > table.length / 2 - spec.gap) or \
                    np.any(np.abs(p_T[:, 1]) > table.width / 2 - spec.gap):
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
