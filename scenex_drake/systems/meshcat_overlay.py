"""Meshcat overlay of the exploration state: grid, GP layers, path, contacts.

Meshcat recordings replay transforms and properties, but neither objects
added after the recording started nor animated colours (DRAKE_NOTES pitfall
4). So every piece of geometry is created once, in the constructor, and later
only its ``visible`` flag, pose or ``scale`` is keyframed:

* ``grid``: one blue plate under the whole grid (an unknown cell shows it, as
  the blue "unseen" cells of the paper's Fig. 2) and, per cell, ``levels``
  pre-coloured grey boxes (near white = free ... near black = occupied); a
  known cell shows exactly one of them.
* ``gp_mean`` / ``gp_variance``: one bar per cell whose height (``scale``)
  is the GP occupancy probability / the predictive variance; hidden at start,
  toggled from Meshcat's scene tree or :meth:`MeshcatOverlay.set_layer_visible`.
* ``path``: a small marker on each cell still on the planned path, a larger
  marker on the next target and bars joining its first ``max_segments`` steps.
* ``contacts``: a red sphere on each cell where the finger felt contact.

Only what changed since the last publish is sent, so a recording grows with
the number of changes, not with the simulated time.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Box, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem

from scenex_drake.core.grid import GridSpec
from scenex_drake.errors import ScenexError
from scenex_drake.systems.messages import GpPrediction, GridBelief, HapticMeasurement, PlannedPath, abstract_port_model

#: colour of a cell no sensor has seen (Fig. 2: "blue labels are unseen cells")
UNKNOWN_RGBA = (0.15, 0.35, 0.95, 1.0)
GP_MEAN_RGBA = (0.2, 0.75, 0.35, 0.9)
GP_VARIANCE_RGBA = (0.65, 0.3, 0.85, 0.9)
PATH_RGBA = (1.0, 0.55, 0.0, 1.0)
TARGET_RGBA = (0.0, 0.85, 0.3, 1.0)
CONTACT_RGBA = (0.95, 0.1, 0.1, 1.0)

LAYERS = ("grid", "gp_mean", "gp_variance", "path", "contacts")


# ----------------------------------------------------------------- pure logic
def quantize(values, levels: int, vmin: float = 0.0, vmax: float = 1.0) -> np.ndarray:
    """Bin index in ``0..levels-1`` of each value, ``[vmin, vmax]`` split into
    ``levels`` equal bins; values outside are clipped, NaN goes to bin 0."""
    if levels < 1:
        raise ScenexError(f"overlay levels must be >= 1, got {levels}")
    v = np.asarray(values, dtype=float)
    span = vmax - vmin
    if not span > 0:
        raise ScenexError(f"overlay value range must have vmax > vmin, got [{vmin}, {vmax}]")
    u = np.nan_to_num((v - vmin) / span, nan=0.0)
    return np.clip(np.floor(u * levels), 0, levels - 1).astype(np.int64)


def grey_rgba(level: int, levels: int) -> tuple[float, float, float, float]:
    """Grey of occupancy bin ``level``: bin 0 (free) light, the top bin
    (occupied) dark; kept off pure white/black so cells stand out from the
    background and from shadows."""
    g = 1.0 - (level + 0.5) / levels
    g = 0.08 + 0.87 * g
    return (g, g, g, 1.0)


def grid_visibility(p_occ, known, levels: int) -> np.ndarray:
    """Which grey box of each cell is visible.

    Args:
        p_occ: (n,) occupancy probabilities.
        known: (n,) > 0.5 where the cell has been measured (the set P_k).
        levels: number of grey levels.

    Returns:
        (n, levels) bool; a known cell has one True (its probability's bin),
        an unknown cell none (the blue plate shows through).
    """
    p = np.asarray(p_occ, dtype=float).ravel()
    k = np.asarray(known, dtype=float).ravel() > 0.5
    vis = np.zeros((p.size, levels), dtype=bool)
    rows = np.flatnonzero(k)
    vis[rows, quantize(p[rows], levels)] = True
    return vis


def bar_steps(values, vmax: float, steps: int) -> np.ndarray:
    """Bar height of each value as an integer ``1..steps`` (value/vmax
    quantised so tiny changes send nothing; never 0, a zero scale is singular)."""
    return 1 + quantize(values, steps, 0.0, vmax)


def path_cells(cells, shape) -> np.ndarray:
    """Flat indices of the path's (row, col) cells (K x 2); the first cell
    outside the grid (or not finite) ends the path."""
    rc = np.asarray(cells, dtype=float).reshape(-1, 2)
    rows, cols = shape
    bad = ~np.all(np.isfinite(rc), axis=1) | (rc[:, 0] < 0) | (rc[:, 0] >= rows) | (rc[:, 1] < 0) | (rc[:, 1] >= cols)
    if bad.any():
        rc = rc[: int(np.argmax(bad))]
    rc = rc.astype(np.int64)
    return rc[:, 0] * cols + rc[:, 1]


def segment_pose(a, b) -> tuple[RigidTransform, float]:
    """Pose of a bar from ``a`` to ``b`` (its x axis along b - a, origin at the
    midpoint) and its length (m)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    d = b - a
    yaw = math.atan2(d[1], d[0])
    pitch = -math.atan2(d[2], math.hypot(d[0], d[1]))
    R = RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeYRotation(pitch)
    return RigidTransform(R, 0.5 * (a + b)), float(np.linalg.norm(d))


def new_contact(measurement: HapticMeasurement, last_seq: float) -> bool:
    """True if the measurement is newer than ``last_seq`` and a contact."""
    return bool(measurement.seq > last_seq and measurement.contact)


# --------------------------------------------------------------- the system
class MeshcatOverlay(LeafSystem):
    """Draws the planning grid, GP layers, planned path and contacts in Meshcat.

    All geometry is created in the constructor under ``/{prefix}/<layer>``. A
    periodic publish (and one at initialisation) keyframes what changed with
    ``time_in_recording`` = simulation time, so ``Meshcat.StartRecording``
    (or ``MeshcatVisualizer.StartRecording``) before the simulation replays the
    overlay in ``Meshcat.StaticHtml()``. Port layouts follow GridEstimator,
    GpPredictor and ExplorationPlanner; cells are row-major ``[row, col]``,
    rows along world +y, columns along +x; ``n`` = rows * cols.

    Input ports (all optional; an unconnected one draws nothing):
        coarse_grid: GridBelief of the planning grid (grey boxes on known cells).
        gp_prediction: GpPrediction; bars of P(occ) = Phi(f) and of the
            predictive variance (full height at ``variance_max``).
        path: PlannedPath, first cell = next target.
        measurement: HapticMeasurement; each new seq with a contact adds a
            contact marker.

    State: discrete (1 + 1 + 3 * max_contacts): last seen measurement seq,
    number of contacts, their points in world (m), for the contact markers.
    No output ports.
    """

    def __init__(self, meshcat: Meshcat, grid_spec: GridSpec, z_table: float, *,
                 levels: int = 4, variance_max: float = 1.0, bar_height: float = 0.06,
                 max_segments: int = 24, max_contacts: int = 64,
                 publish_period: float = 0.25, update_period: float = 0.02, contact_z: float = 0.03,
                 prefix: str = "overlay", visible_layers=("grid", "path", "contacts"),
                 layers=LAYERS):
        """
        Args:
            meshcat: the Meshcat instance to draw into.
            grid_spec: planning grid; its origin is in world xy (m).
            z_table: world z of the table surface (m).
            levels: grey levels of the grid.
            variance_max: GP variance drawn as a full-height bar.
            bar_height: full height of the GP bars (m).
            max_segments: path steps joined by bars (markers show the rest).
            max_contacts: contact markers (later contacts are not drawn).
            publish_period: seconds between publishes (low keeps recordings small).
            update_period: seconds between reads of ``measurement`` (at most
                the planner's period, so no contact is missed).
            contact_z: height of the contact markers over the table (m).
            prefix: Meshcat path under which everything is drawn.
            visible_layers: layers shown at start; the others are hidden.
            layers: layers to create at all (fewer = lighter recordings).
        """
        super().__init__()
        for name in tuple(visible_layers) + tuple(layers):
            if name not in LAYERS:
                raise ScenexError(f"overlay layer {name!r} unknown, expected one of {LAYERS}")
        for name, value in (("publish_period", publish_period), ("update_period", update_period),
                            ("variance_max", variance_max), ("bar_height", bar_height)):
            if not value > 0:
                raise ScenexError(f"overlay {name} must be > 0, got {value}")
        self.set_name("meshcat_overlay")
        self._meshcat = meshcat
        self._spec = grid_spec
        self._z = float(z_table)
        self._levels = int(levels)
        self._variance_max = float(variance_max)
        self._bar_height = float(bar_height)
        self._bar_steps = 20
        self._max_segments = int(max_segments)
        self._max_contacts = int(max_contacts)
        self._contact_z = float(contact_z)
        self._prefix = "/" + prefix.strip("/")
        self._layers = tuple(layers)
        n = self._n = grid_spec.size
        xy = grid_spec.cell_centers()
        self._p_WC = np.column_stack([xy, np.full(n, self._z)])

        self._grid_in = self.DeclareAbstractInputPort("coarse_grid", abstract_port_model(GridBelief()))
        self._gp_in = self.DeclareAbstractInputPort("gp_prediction", abstract_port_model(GpPrediction()))
        self._path_in = self.DeclareAbstractInputPort("path", abstract_port_model(PlannedPath()))
        self._meas_in = self.DeclareAbstractInputPort("measurement", abstract_port_model(HapticMeasurement()))
        init = np.concatenate([[-np.inf, 0.0], np.full(3 * self._max_contacts, np.nan)])
        self._state = self.DeclareDiscreteState(init)
        self.DeclarePeriodicDiscreteUpdateEvent(update_period, 0.0, self._update_contacts)
        self.DeclareForcedDiscreteUpdateEvent(self._update_contacts)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)
        self.DeclareInitializationPublishEvent(self._publish_initial)

        self._create_geometry(visible_layers)
        self._last = None

    # -- paths
    def layer_path(self, layer: str) -> str:
        """Meshcat path of a layer (toggle its ``visible`` property)."""
        if layer not in LAYERS:
            raise ScenexError(f"overlay layer {layer!r} unknown, expected one of {LAYERS}")
        return f"{self._prefix}/{layer}"

    def grid_box_path(self, cell: int, level: int) -> str:
        """Meshcat path of the grey box of ``cell`` (flat index) at ``level``."""
        return f"{self._prefix}/grid/{cell}/{level}"

    def set_layer_visible(self, layer: str, visible: bool, time_in_recording: float | None = None):
        """Show or hide a whole layer (live, and in the recording if a time is given)."""
        self._meshcat.SetProperty(self.layer_path(layer), "visible", bool(visible), time_in_recording)

    def frame_camera(self, direction=(-0.6, -0.75, 0.7), distance: float | None = None):
        """Points Meshcat's camera at the grid's centre from ``direction``
        (world, from the target towards the camera), ``distance`` away (m;
        default ~2.2x the grid's diagonal) so the grid and an arm beside it
        fill the view. Call before ``StaticHtml`` (the camera pose is saved)."""
        w, d = self._spec.extent
        x0, y0 = self._spec.origin
        target = np.array([x0 + 0.5 * w, y0 + 0.5 * d, self._z])
        u = np.asarray(direction, dtype=float)
        u = u / np.linalg.norm(u)
        dist = float(distance) if distance is not None else 2.2 * math.hypot(w, d)
        self._meshcat.SetCameraPose(target + dist * u, target)

    def contact_points(self, context) -> np.ndarray:
        """(k, 3) contact marker points (world, m) held in ``context``."""
        x = context.get_discrete_state(self._state).get_value()
        k = int(x[1])
        return x[2:2 + 3 * k].reshape(-1, 3).copy()

    # -- construction
    def _create_geometry(self, visible_layers):
        m, L, res, n = self._meshcat, self._levels, self._spec.resolution, self._n
        side = 0.92 * res  # the gaps draw the cell borders
        if "grid" in self._layers:
            w, d = self._spec.extent
            x0, y0 = self._spec.origin
            m.SetObject(f"{self._prefix}/grid/unknown", Box(w, d, 0.001), Rgba(*UNKNOWN_RGBA))
            m.SetTransform(f"{self._prefix}/grid/unknown",
                           RigidTransform([x0 + 0.5 * w, y0 + 0.5 * d, self._z + 0.0005]))
            box = Box(side, side, 0.002)
            rgbas = [Rgba(*grey_rgba(k, L)) for k in range(L)]
            for i in range(n):
                m.SetTransform(f"{self._prefix}/grid/{i}", RigidTransform(self._p_WC[i] + [0, 0, 0.002]))
                for k in range(L):
                    m.SetObject(self.grid_box_path(i, k), box, rgbas[k])
                    # hidden until the first publish, also for a live viewer
                    # while a recording keeps the keyframes to itself
                    m.SetProperty(self.grid_box_path(i, k), "visible", False)
        for layer, rgba, dz in (("gp_mean", GP_MEAN_RGBA, 0.003), ("gp_variance", GP_VARIANCE_RGBA, 0.003)):
            if layer not in self._layers:
                continue
            bar = Box(0.6 * res, 0.6 * res, self._bar_height / self._bar_steps)
            for i in range(n):
                # unit-step bar whose base sits on the table; "scale" on the
                # parent stretches it upwards
                m.SetTransform(f"{self._prefix}/{layer}/{i}", RigidTransform(self._p_WC[i] + [0, 0, dz]))
                m.SetObject(f"{self._prefix}/{layer}/{i}/bar", bar, Rgba(*rgba))
                m.SetTransform(f"{self._prefix}/{layer}/{i}/bar",
                               RigidTransform([0, 0, 0.5 * self._bar_height / self._bar_steps]))
        if "path" in self._layers:
            marker = Sphere(0.18 * res)
            for i in range(n):
                p = f"{self._prefix}/path/cell/{i}"
                m.SetObject(p, marker, Rgba(*PATH_RGBA))
                m.SetProperty(p, "visible", False)
                m.SetTransform(p, RigidTransform(self._p_WC[i] + [0, 0, 0.02]))
            m.SetObject(f"{self._prefix}/path/target", Sphere(0.4 * res), Rgba(*TARGET_RGBA))
            m.SetProperty(f"{self._prefix}/path/target", "visible", False)
            bar = Box(1.0, 0.08 * res, 0.08 * res)  # unit length, stretched along x by "scale"
            for s in range(self._max_segments):
                m.SetObject(f"{self._prefix}/path/segment/{s}", bar, Rgba(*PATH_RGBA))
                m.SetProperty(f"{self._prefix}/path/segment/{s}", "visible", False)
        if "contacts" in self._layers:
            for c in range(self._max_contacts):
                m.SetObject(f"{self._prefix}/contacts/{c}", Sphere(0.3 * res), Rgba(*CONTACT_RGBA))
                m.SetProperty(f"{self._prefix}/contacts/{c}", "visible", False)
        for layer in self._layers:
            m.SetProperty(self.layer_path(layer), "visible", layer in visible_layers)

    # -- contact book-keeping (state, so replays and re-runs agree)
    def _update_contacts(self, context, discrete_state):
        if not self._meas_in.HasValue(context):
            return EventStatus.DidNothing()
        x = context.get_discrete_state(self._state).get_value()
        meas: HapticMeasurement = self._meas_in.Eval(context)
        if not meas.seq > x[0]:
            return EventStatus.DidNothing()
        x = x.copy()
        x[0] = meas.seq
        k = int(x[1])
        if new_contact(meas, -np.inf) and k < self._max_contacts:
            px, py = self._spec.cell_center(*meas.cell)
            x[2 + 3 * k: 5 + 3 * k] = [float(px), float(py), self._z + self._contact_z]
            x[1] = k + 1
        discrete_state.set_value(self._state, x)
        return EventStatus.Succeeded()

    # -- publishing
    def _publish_initial(self, context):
        self._last = None
        return self._publish(context)

    def _publish(self, context):
        t = context.get_time()
        last = self._last or {}
        now = {}
        n, L = self._n, self._levels
        if "grid" in self._layers:
            if self._grid_in.HasValue(context):
                g: GridBelief = self._grid_in.Eval(context)
                vis = grid_visibility(g.prob, g.known, L)
            else:
                vis = np.zeros((n, L), dtype=bool)
            self._send_visibility(vis, last.get("grid"), lambda i, k: self.grid_box_path(i, k), t)
            now["grid"] = vis
        gp = self._gp_in.Eval(context) if self._gp_in.HasValue(context) else None
        for layer, field, vmax in (("gp_mean", "probability", 1.0), ("gp_variance", "variance", self._variance_max)):
            if layer not in self._layers:
                continue
            vals = np.ravel(getattr(gp, field)) if gp is not None and gp.version >= 0 else np.zeros(n)
            steps = bar_steps(vals, vmax, self._bar_steps)
            prev = last.get(layer)
            for i in (np.flatnonzero(steps != prev) if prev is not None else range(n)):
                self._meshcat.SetProperty(f"{self._prefix}/{layer}/{i}", "scale", [1.0, 1.0, float(steps[i])], t)
            now[layer] = steps
        if "path" in self._layers:
            cells = (path_cells(self._path_in.Eval(context).cells, self._spec.shape) if self._path_in.HasValue(context)
                     else np.zeros(0, dtype=np.int64))
            on_path = np.zeros((n, 1), dtype=bool)
            on_path[cells, 0] = True
            self._send_visibility(on_path, last.get("path"), lambda i, k: f"{self._prefix}/path/cell/{i}", t)
            self._send_segments(cells, last.get("cells"), t)
            now["path"], now["cells"] = on_path, cells
        if "contacts" in self._layers:
            pts = self.contact_points(context)
            k_prev = last.get("contacts")
            first = 0 if k_prev is None else min(k_prev, len(pts))
            for c in range(first, len(pts)):
                self._meshcat.SetTransform(f"{self._prefix}/contacts/{c}", RigidTransform(pts[c]), t)
            stop = self._max_contacts if k_prev is None else max(k_prev, len(pts))
            for c in range(first, stop):
                self._meshcat.SetProperty(f"{self._prefix}/contacts/{c}", "visible", c < len(pts), t)
            now["contacts"] = len(pts)
        self._last = now
        return EventStatus.Succeeded()

    def _send_visibility(self, vis, prev, path_of, t):
        changed = np.argwhere(vis != prev) if prev is not None else np.argwhere(np.ones_like(vis))
        for i, k in changed:
            self._meshcat.SetProperty(path_of(int(i), int(k)), "visible", bool(vis[i, k]), t)

    def _send_segments(self, cells, prev_cells, t):
        head = cells[: self._max_segments + 1]
        if prev_cells is not None and np.array_equal(head, prev_cells[: self._max_segments + 1]):
            return
        m, lift = self._meshcat, np.array([0.0, 0.0, 0.02])
        target = f"{self._prefix}/path/target"
        if cells.size:
            m.SetTransform(target, RigidTransform(self._p_WC[cells[0]] + lift), t)
        m.SetProperty(target, "visible", bool(cells.size), t)
        n_now = max(0, head.size - 1)
        n_prev = self._max_segments if prev_cells is None else max(0, min(self._max_segments, prev_cells.size - 1))
        for s in range(max(n_now, n_prev)):
            path = f"{self._prefix}/path/segment/{s}"
            if s < n_now:
                X, length = segment_pose(self._p_WC[head[s]] + lift, self._p_WC[head[s + 1]] + lift)
                m.SetTransform(path, X, t)
                m.SetProperty(path, "scale", [max(length, 1e-4), 1.0, 1.0], t)
            m.SetProperty(path, "visible", s < n_now, t)
