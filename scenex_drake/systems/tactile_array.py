"""TactileArray: taxel pressure images of a finger's pads from hydroelastic contact."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Ellipsoid, Role, SceneGraphInspector
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.systems.framework import LeafSystem

from scenex_drake.core.tactile import TaxelGrid, bin_faces, fan_triangulate, pressure_image
from scenex_drake.errors import ScenexError

#: SDH-2 / Weiss DSA pads (MODEL_FACTS sec. 2): 6 taxels across, 14 (proximal)
#: or 13 (distal) along, 3.4 mm pitch.
PAD_PITCH = 3.4e-3
PROXIMAL_SHAPE = (14, 6)
DISTAL_SHAPE = (13, 6)
#: the distal pad of ``models/sdh2_hand.sdf`` is 67.5 mm long and its taxel area
#: (44.2 mm) lies towards the fingertip, ending this far before the pad's tip end:
#: a sweep meets low objects with the lowest part of the finger
DISTAL_PAD_LENGTH = 0.0675
DISTAL_TIP_MARGIN = 1e-3


@dataclass(frozen=True)
class PadSpec:
    """One tactile pad.

    Attributes:
        name: port prefix (output ``<name>_pressure``), e.g. ``"proximal"``.
        geometry: name of the pad's collision geometry (an exact name or the
            last ``::`` part of a scoped one), e.g. ``"f1_proximal_pad"``.
        rows: taxels along the pad.
        cols: taxels across the pad.
        pitch: taxel pitch (m).
        origin: corner (x, y) of taxel (0, 0) in P (m); None centres the
            taxel area on P.
        X_GP: pad frame P in the geometry frame G (P: x across, y along, z
            normal). ``None``: for a Box or an Ellipsoid, P sits at its centre
            with z along its thinnest and y along its longest axis (for
            ``models/sdh2_hand.sdf`` this is its pad frame with axes renamed:
            x across, y along the finger, z = outward normal); identity for
            other shapes.
    """

    name: str
    geometry: str
    rows: int
    cols: int
    pitch: float = PAD_PITCH
    X_GP: RigidTransform | None = None
    origin: tuple | None = None

    @property
    def grid(self) -> TaxelGrid:
        return TaxelGrid(self.rows, self.cols, self.pitch, self.origin)


def finger_pads(finger: str = "f3") -> tuple[PadSpec, PadSpec]:
    """The proximal and distal pads of one SDH-2 finger (geometry names
    ``<finger>_proximal_pad`` and ``<finger>_distal_pad``); ``f3`` (the thumb)
    is the exploring finger of ``models/sdh2_hand.sdf``."""
    return (
        PadSpec("proximal", f"{finger}_proximal_pad", *PROXIMAL_SHAPE),
        PadSpec("distal", f"{finger}_distal_pad", *DISTAL_SHAPE,
                origin=(-0.5 * DISTAL_SHAPE[1] * PAD_PITCH,
                        0.5 * DISTAL_PAD_LENGTH - DISTAL_TIP_MARGIN - DISTAL_SHAPE[0] * PAD_PITCH)),
    )


def _shape_pad_frame(shape) -> RigidTransform:
    """X_GP for a Box or Ellipsoid pad: z along the thinnest axis, y along the
    longest, x = y cross z; identity for any other shape."""
    if isinstance(shape, Box):
        dims = np.array([shape.width(), shape.depth(), shape.height()])
    elif isinstance(shape, Ellipsoid):
        dims = np.array([shape.a(), shape.b(), shape.c()])
    else:
        return RigidTransform()
    order = np.argsort(dims)  # thin, middle, long
    R = np.zeros((3, 3))
    R[:, 0] = np.eye(3)[order[1]]
    R[:, 1] = np.eye(3)[order[2]]
    R[:, 2] = np.cross(R[:, 0], R[:, 1])
    return RigidTransform(RotationMatrix(R), np.zeros(3))


def _find_geometry(inspector: SceneGraphInspector, name: str):
    hits = [g for g in inspector.GetAllGeometryIds(Role.kProximity)
            if inspector.GetName(g) == name or inspector.GetName(g).split("::")[-1] == name]
    if len(hits) != 1:
        raise ScenexError(
            f"tactile pad geometry {name!r}: expected exactly one collision geometry of that name, found {len(hits)}")
    return hits[0]


class TactileArray(LeafSystem):
    """Samples taxel pressure images of tactile pads from contact results.

    Each pad's image is the pressure (Pa) averaged over each taxel of the
    hydroelastic contact surfaces that involve the pad's geometry (triangle or
    polygon representation), plus seeded Gaussian sensor noise, held in
    discrete state and refreshed every ``period`` seconds. A point contact on
    the pad (hydroelastic fallback: the pad or the other geometry is rigid,
    no surface) puts its normal force into the taxel under the contact point.

    Input ports:
        contact_results: AbstractValue[ContactResults], the plant's.
        body_poses: AbstractValue[list[RigidTransform]], X_WB per BodyIndex.

    Output ports:
        <pad.name>_pressure: BasicVector(rows*cols), the pad's image in Pa,
            flattened row-major (row along the pad, column across).
        sample_index: BasicVector(1), k of the frame held (sample time k * period).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        inspector: SceneGraphInspector,
        pads=None,
        period: float = 0.01,
        noise_std: float = 200.0,
        seed: int = 0,
        max_edge: float | None = None,
    ):
        """
        Args:
            plant: the finalized plant whose contact results are read.
            inspector: its SceneGraph's model inspector (pad geometries).
            pads: PadSpecs; default ``finger_pads("f3")``.
            period: sampling period (s).
            noise_std: std of the additive Gaussian noise per taxel (Pa); the
                default, 200 Pa, is about 3 counts of a Weiss DSA pad (250 kPa
                over ~3500 counts, MODEL_FACTS sec. 2). 0 gives noise-free images.
            seed: noise seed; the noise of sample k is drawn from
                ``default_rng((seed, k))``, so a run is reproducible and
                independent of how often outputs are evaluated.
            max_edge: sub-triangle edge for binning (m); default pitch / 4.
        """
        super().__init__()
        self.set_name("tactile_array")
        if not period > 0:
            raise ScenexError(f"tactile period must be positive seconds, got {period!r}")
        if not noise_std >= 0:
            raise ScenexError(f"tactile noise_std must be >= 0 Pa, got {noise_std!r}")
        self._pads = tuple(pads) if pads is not None else finger_pads("f3")
        self._period = float(period)
        self._noise_std = float(noise_std)
        self._seed = int(seed)
        self._max_edge = max_edge
        # geometry id -> (pad index, BodyIndex, X_BP)
        self._by_geometry = {}
        for i, pad in enumerate(self._pads):
            gid = _find_geometry(inspector, pad.geometry)
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            if body is None:
                raise ScenexError(f"tactile pad geometry {pad.geometry!r} is not attached to a plant body")
            X_GP = pad.X_GP if pad.X_GP is not None else _shape_pad_frame(inspector.GetShape(gid))
            X_BP = inspector.GetPoseInFrame(gid) @ X_GP
            self._by_geometry[gid] = (i, body.index(), X_BP)

        self._contact_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._poses_port = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._state = []
        for pad in self._pads:
            idx = self.DeclareDiscreteState(pad.rows * pad.cols)
            self._state.append(idx)
            self.DeclareStateOutputPort(f"{pad.name}_pressure", idx)
        self._index = self.DeclareDiscreteState([-1.0])
        self.DeclareStateOutputPort("sample_index", self._index)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._sample)
        # the state is a valid sample (with noise) from t = 0 on
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)

    @property
    def pads(self):
        return self._pads

    def pad_frames(self) -> list:
        """(BodyIndex, X_BP) of each pad's frame P on its body, in ``pads`` order."""
        out = [None] * len(self._pads)
        for i, body_index, X_BP in self._by_geometry.values():
            out[i] = (body_index, X_BP)
        return out

    def images(self, contact_results: ContactResults, body_poses) -> list[np.ndarray]:
        """Noise-free pressure images (rows, cols) of every pad, in Pa.

        ``body_poses`` is the list X_WB per BodyIndex, or a callable returning
        it (called only if a contact involves a pad: converting the plant's
        poses to Python costs about 0.4 ms).
        """
        images = [np.zeros(p.grid.shape) for p in self._pads]
        poses = None

        def pose_of(body_index):
            nonlocal poses
            if poses is None:
                poses = body_poses() if callable(body_poses) else body_poses
            return poses[int(body_index)]

        for k in range(contact_results.num_hydroelastic_contacts()):
            surface = contact_results.hydroelastic_contact_info(k).contact_surface()
            for gid in (surface.id_M(), surface.id_N()):
                hit = self._by_geometry.get(gid)
                if hit is None:
                    continue
                i, body_index, X_BP = hit
                X_PW = (pose_of(body_index) @ X_BP).inverse()
                tris, prs = _surface_triangles(surface)
                if tris.shape[0] == 0:
                    continue
                tris_P = tris @ X_PW.rotation().matrix().T + X_PW.translation()
                images[i] += pressure_image(tris_P, prs, self._pads[i].grid, self._max_edge)
        for k in range(contact_results.num_point_pair_contacts()):
            info = contact_results.point_pair_contact_info(k)
            pair = info.point_pair()
            for gid in (pair.id_A, pair.id_B):
                hit = self._by_geometry.get(gid)
                if hit is None:
                    continue
                i, body_index, X_BP = hit
                X_PW = (pose_of(body_index) @ X_BP).inverse()
                p_P = X_PW @ np.asarray(info.contact_point())
                f_n = abs(float(np.dot(info.contact_force(), pair.nhat_BA_W)))
                images[i] += bin_faces(p_P[None, :], [1.0], [f_n], self._pads[i].grid)
        return images

    def _sample(self, context, discrete_state):
        cr = self._contact_port.Eval(context)
        images = self.images(cr, lambda: self._poses_port.Eval(context))
        k = int(round(context.get_time() / self._period))
        discrete_state.set_value(self._index, [float(k)])
        if self._noise_std > 0:
            rng = np.random.default_rng((self._seed, k))
        for idx, img in zip(self._state, images):
            h = img.ravel()
            if self._noise_std > 0:
                h = h + rng.normal(0.0, self._noise_std, h.size)
            discrete_state.set_value(idx, h)


def _surface_triangles(surface):
    """(triangles (T,3,3), corner pressures (T,3)) of a ContactSurface in W."""
    if surface.is_triangle():
        mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
        nv = mesh.num_vertices()
        verts = np.array([mesh.vertex(v) for v in range(nv)]).reshape(nv, 3)
        pv = np.array([field.EvaluateAtVertex(v) for v in range(nv)])
        idx = np.array([[t.vertex(0), t.vertex(1), t.vertex(2)] for t in mesh.triangles()], dtype=np.int64)
        idx = idx.reshape(-1, 3)
        return verts[idx], pv[idx]
    mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
    nv, nf = mesh.num_vertices(), mesh.num_faces()
    verts = np.array([mesh.vertex(v) for v in range(nv)]).reshape(nv, 3)
    pv = np.array([field.EvaluateAtVertex(v) for v in range(nv)])
    data = mesh.face_data()
    faces, pos = [], 0
    while pos < len(data):
        n = data[pos]
        faces.append(data[pos + 1 : pos + 1 + n])
        pos += n + 1
    centroids = np.array([mesh.element_centroid(f) for f in range(nf)]).reshape(nf, 3)
    pc = np.array([field.EvaluateCartesian(f, centroids[f]) for f in range(nf)])
    return fan_triangulate(verts, pv, faces, centroids, pc)
