"""Clearance of the arm's links from what the head has seen above the table.

The fingertip may touch (that is the measurement, and the pads or the joint
torques stop the arm within a tick), but the rest of the arm and the hand must
not sweep through the objects the camera saw: a tall light box toppled by the
wrist while the fingertip was 13 cm away (``diagrams/tabletop_hard.yaml``) is
evidence thrown away, and the map is no longer the scene.

* The robot: every collision shape of the arm's and the hand's bodies, except
  the exploring finger's distal link and pad, covered by spheres in its body
  frame (:func:`sphere_cover`, :func:`link_spheres`).
* The obstacles: the head's height map (``GridProjection``'s
  ``object_heights``: per fine cell, the top of what the views saw above the
  table), as columns of points one cell apart, every ``step`` m up to the
  cell's height (:func:`column_points`). Cells the finger found by touch alone
  have no height; they are low (the camera did not see them) and the reflex
  handles them.
* The test (:class:`Clearance`): a waypoint of a planned move collides when a
  sphere comes within ``margin`` of an obstacle point (less the half-diagonal
  of a column's cell, so the test covers the whole column), unless that sphere
  was already that close at the move's start and gets no closer than it was
  there, less ``leeway`` (an arm that stopped next to a box after a contact
  must still be able to leave). The obstacle is a lattice of points 1 cm
  apart, so a sphere moving along a wall of columns at a constant distance
  sees its nearest point come and go: about 0.5 mm closer or farther at every
  few mm up (tabletop_hard: the hand stopped beside the tall box could not rise
  from it, and each cell after was given up as unreachable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from scenex_drake.core.motion import wrap_angle
from scenex_drake.errors import ScenexError


def sphere_cover(shape, X_BG: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spheres (centres (k, 3) in the body frame, radii (k,)) that cover one collision shape.

    ``shape`` is a pydrake geometry shape (Sphere, Cylinder, Capsule, Box,
    Ellipsoid), ``X_BG`` its pose in the body frame (4x4). A cylinder, a box
    and a capsule's shaft are cut along their axis (a box's longest edge) into
    ``n`` slabs no longer than the cross-section's circumradius ``rho``; each
    slab is covered by the sphere at its centre of radius ``sqrt(rho^2 + (s /
    2)^2)`` (its farthest point, a rim corner), at most 1.12 rho. A capsule's
    caps are its end spheres; an ellipsoid's cover is its bounding sphere.
    """
    name = type(shape).__name__
    caps = 0.0
    if name in ("Sphere", "Ellipsoid"):
        r = shape.radius() if name == "Sphere" else max(shape.a(), shape.b(), shape.c())
        p_G, radii = np.zeros((1, 3)), np.array([float(r)])
    elif name in ("Cylinder", "Capsule", "Box"):
        if name == "Box":
            size = np.array([shape.width(), shape.depth(), shape.height()])
            k = int(np.argmax(size))
            axis, length, rho = np.eye(3)[k], float(size[k]), 0.5 * float(np.hypot(*np.delete(size, k)))
        else:
            axis, length, rho = np.array([0.0, 0.0, 1.0]), float(shape.length()), float(shape.radius())
            caps = rho if name == "Capsule" else 0.0
        n = max(1, int(math.ceil(length / rho)))
        s = length / n
        t = -0.5 * length + s * (np.arange(n) + 0.5)
        if caps:
            t = np.r_[t, -0.5 * length, 0.5 * length]
        p_G = t[:, None] * axis[None, :]
        radii = np.r_[np.full(n, math.hypot(rho, 0.5 * s)), np.full(len(t) - n, caps)]
    else:
        raise ScenexError(f"clearance: no sphere cover for a collision shape of type {name}")
    X = np.asarray(X_BG, float)
    return p_G @ X[:3, :3].T + X[:3, 3], radii


@dataclass(frozen=True)
class LinkSpheres:
    """Spheres per body: ``bodies[i]`` (a body name) carries ``centers[i]`` (k_i, 3) in its frame and ``radii[i]``."""

    bodies: tuple
    centers: tuple
    radii: tuple

    @property
    def count(self) -> int:
        return int(sum(len(r) for r in self.radii))


def link_spheres(plant, inspector, instances, exclude=()) -> LinkSpheres:
    """Sphere covers of the collision shapes of every body of ``instances`` but those named in ``exclude``.

    ``plant`` is registered with a SceneGraph whose ``inspector`` is given.
    """
    bodies, centers, radii = [], [], []
    for inst in instances:
        for b in plant.GetBodyIndices(inst):
            body = plant.get_body(b)
            if body.name() in exclude:
                continue
            cs, rs = [], []
            for gid in plant.GetCollisionGeometriesForBody(body):
                c, r = sphere_cover(inspector.GetShape(gid), inspector.GetPoseInFrame(gid).GetAsMatrix4())
                cs.append(c)
                rs.append(r)
            if cs:
                bodies.append(body.name())
                centers.append(np.vstack(cs))
                radii.append(np.concatenate(rs))
    return LinkSpheres(tuple(bodies), tuple(centers), tuple(radii))


def column_points(heights: np.ndarray, origin, resolution: float, X_WT: np.ndarray, step: float = 0.01,
                  min_height: float = 0.01) -> np.ndarray:
    """World points (N, 3) filling the columns of a height map (table frame: cell (r, c) at
    ``origin + ((c + 0.5) res, (r + 0.5) res)``, heights in m above the table top), every
    ``step`` m from ``step / 2`` up to each height; cells under ``min_height`` give none."""
    h = np.asarray(heights, float)
    if h.ndim != 2:
        raise ScenexError(f"clearance: the height map must be 2-D, got shape {h.shape}")
    rows, cols = np.nonzero(h >= min_height)
    if rows.size == 0:
        return np.zeros((0, 3))
    n = np.maximum(1, np.ceil(h[rows, cols] / step).astype(int))
    k = np.concatenate([np.arange(m) for m in n])
    r, c = np.repeat(rows, n), np.repeat(cols, n)
    z = np.minimum((k + 0.5) * step, np.repeat(h[rows, cols], n))
    p_T = np.column_stack([origin[0] + (c + 0.5) * resolution, origin[1] + (r + 0.5) * resolution, z])
    X = np.asarray(X_WT, float)
    return p_T @ X[:3, :3].T + X[:3, 3]


class Clearance:
    """The collision test of planned joint waypoints against obstacle points (module docstring).

    Args:
        spheres: the robot's :class:`LinkSpheres`.
        margin: the clearance kept (m) between a sphere and a point.
        slack: what a point stands for beyond itself (m): the half-diagonal of
            a column's cell and half a step.
        leeway: how much closer (m) than at the move's start a sphere already
            within ``margin`` there may come: the lattice's ripple, not an approach.
    """

    def __init__(self, spheres: LinkSpheres, margin: float = 0.01, slack: float = 0.0, leeway: float = 0.0015):
        if not margin >= 0 or not slack >= 0 or not 0 <= leeway < 0.01:
            raise ScenexError(f"clearance margin and slack must be >= 0 m and leeway in [0, 0.01) m, "
                              f"got {margin}, {slack}, {leeway}")
        self.spheres, self.margin, self.slack, self.leeway = spheres, float(margin), float(slack), float(leeway)
        self._radii = np.concatenate(spheres.radii) if spheres.bodies else np.zeros(0)
        self._owner = np.concatenate([np.full(len(r), i) for i, r in enumerate(spheres.radii)]) \
            if spheres.bodies else np.zeros(0, int)
        self._tree: cKDTree | None = None
        self._key = None
        self.points = np.zeros((0, 3))

    def set_points(self, points: np.ndarray, key=None) -> None:
        """The obstacle points (N, 3) in world; ``key`` (any hashable): skip the rebuild when unchanged."""
        if key is not None and key == self._key:
            return
        p = np.asarray(points, float).reshape(-1, 3)
        self.points = p
        self._tree = cKDTree(p) if len(p) else None
        self._key = key

    def gaps(self, centers_W: np.ndarray) -> np.ndarray:
        """Per sphere: distance (m) from its surface to the nearest obstacle, less ``slack`` (inf: none near).

        ``centers_W``: (..., k, 3), the k spheres' centres in world, for any number of postures.
        """
        c = np.asarray(centers_W, float)
        if self._tree is None or c.size == 0:
            return np.full(c.shape[:-1], np.inf)
        reach = self._radii.max() + self.slack + self.margin + 1e-6
        d, _ = self._tree.query(c.reshape(-1, 3), distance_upper_bound=reach)
        return d.reshape(c.shape[:-1]) - self._radii - self.slack

    def clear_of(self, points: np.ndarray, distance: float) -> bool:
        """True when every point (k, 3; world, m) is farther than ``distance`` (m) plus the
        slack from every obstacle point."""
        if self._tree is None or len(points) == 0:
            return True
        d, _ = self._tree.query(np.asarray(points, float).reshape(-1, 3))
        return bool(np.all(d > distance + self.slack))

    def first_hit(self, centers_per_waypoint: list, rising: int = 0) -> tuple[int, int, float] | None:
        """(waypoint, body index, gap) of the first waypoint closer than ``margin`` (module docstring), or None.

        ``centers_per_waypoint[0]`` is the move's start. The first ``rising``
        waypoints lift the hand straight up from there, unturned: a sphere
        already within ``margin`` at the start is not checked on them (a
        hand stopped with its fingers in a column's halo leaves upwards,
        along the column); the others may not come within it.
        """
        if self._tree is None or not centers_per_waypoint:
            return None
        gaps = self.gaps(np.stack(centers_per_waypoint))
        start = gaps[0]
        inside = start < self.margin
        floor = np.where(inside, start - self.leeway, np.inf)[None, :].repeat(len(gaps), axis=0)
        floor[:rising, inside] = -np.inf
        bad = (gaps < self.margin) & (gaps < floor)
        hit = np.flatnonzero(bad.any(axis=1))
        if hit.size == 0:
            return None
        w = int(hit[0])
        s = int(np.argmin(np.where(bad[w], gaps[w], np.inf)))
        return w, int(self._owner[s]), float(gaps[w, s])


#: height and distance changes (m) below which a fingertip waypoint has not moved (IK accuracy)
STILL = 1e-3


def rising_count(tips: np.ndarray, yaws=None) -> int:
    """How many waypoints of a fingertip path (m x 3, world, m; the first is the start) lift it
    straight up: within ``STILL`` of the start sideways, never down, and, with ``yaws`` (rad,
    one per waypoint), the pads within 1 degree of the start's yaw. ``Clearance.first_hit``'s
    ``rising``."""
    tips = np.asarray(tips, dtype=float).reshape(-1, 3)
    for k in range(1, len(tips)):
        if (math.hypot(*(tips[k, :2] - tips[0, :2])) > STILL or tips[k, 2] < tips[k - 1, 2] - STILL
                or (yaws is not None and abs(wrap_angle(float(yaws[k]) - float(yaws[0]))) > math.radians(1.0))):
            return k
    return len(tips)


@dataclass(frozen=True)
class FeltObstacles:
    """Where the reflex stopped the finger above the sweep height: something the head did not
    see stands there (a hidden object's top, a side met on the way down), at least as high as
    the fingertip was. Above ``floor``, no waypoint of a move may go down, or level toward a
    felt point, within ``radius`` (m, horizontal) of it below its height plus ``above`` (m): the
    next descent would meet the same object again. Rising, standing still and moving level away
    are free, and so is everything at or below ``floor`` (world z, m; the sweep height and a
    little): the haptic sweep, which is to meet objects.

    ``points``: (k, 3) world points (m): horizontal places of a stop (the fingertip's, and the
    contact's when the joint torques placed it), at the height of the fingertip at the stop.
    """

    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radius: float = 0.035
    above: float = 0.03
    floor: float = -math.inf

    def first_hit(self, tips: np.ndarray) -> int | None:
        """Index of the first waypoint of the tip path ``tips`` (m x 3, world) that comes down
        or crosses onto a felt point, or None. Height changes under ``STILL`` (m) count as
        level: the IK places each waypoint within a fraction of a millimetre."""
        tips = np.asarray(tips, dtype=float).reshape(-1, 3)
        if self.points.shape[0] == 0 or tips.shape[0] < 2:
            return None
        a, p = tips[:-1], tips[1:]
        dz = p[:, 2] - a[:, 2]

        def horizontal(q):
            return np.hypot(q[:, None, 0] - self.points[None, :, 0], q[:, None, 1] - self.points[None, :, 1])

        near_a, near_p = horizontal(a), horizontal(p)
        toward = (np.abs(dz) <= STILL)[:, None] & (near_p < near_a - STILL)
        moving = (dz < -STILL)[:, None] | toward
        low = p[:, None, 2] < self.points[None, :, 2] + self.above
        bad = moving & (near_p < self.radius) & low & (p[:, 2] > self.floor)[:, None]
        hits = np.flatnonzero(np.any(bad, axis=1))
        return int(hits[0]) + 1 if hits.size else None

    def over(self, p_W) -> bool:
        """Is the fingertip at ``p_W`` up beside a felt point (where a way straight down is refused)?"""
        p = np.asarray(p_W, dtype=float)
        return self.first_hit(np.vstack([p, p - [0.0, 0.0, 2.0 * STILL]])) is not None


#: a reflex stop with the tip this far (m) above the sweep height (a descent, a lift) is a felt
#: obstacle: no later move comes down within FELT_RADIUS (m, horizontal) of it below its height
#: plus the controller's approach clearance (FeltObstacles); the latest FELT_KEPT are kept
FELT_MIN_RISE = 0.02
FELT_RADIUS = 0.035
FELT_KEPT = 16


def with_stop(felt: tuple, tip, p_WC, sweep_z: float, min_rise: float = FELT_MIN_RISE, kept: int = FELT_KEPT) -> tuple:
    """``felt`` (((x, y, z), ...), W, m) with a reflex stop added when the fingertip (at ``tip``)
    was more than ``min_rise`` above ``sweep_z``: at the tip's horizontal place and, when the
    joint torques placed the contact (``p_WC`` finite), at that one too (2 cm off, in a
    direction that is poor for a push from above); at the tip's height. A point already kept
    is not added again. The latest ``kept``."""
    if not tip[2] > sweep_z + min_rise:
        return felt
    places = [tip[:2]] + ([np.asarray(p_WC[:2])] if all(math.isfinite(v) for v in p_WC) else [])
    new = [(float(xy[0]), float(xy[1]), float(tip[2])) for xy in places]
    return (*felt, *[p for p in new if p not in felt])[-kept:]
