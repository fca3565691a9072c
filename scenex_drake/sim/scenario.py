"""The typed scenario: one YAML file describes a whole tabletop experiment.

Read with :func:`load_scenario` (``pydrake.common.yaml.yaml_load_typed`` against the
dataclasses below, then :meth:`Scenario.validate`). Every bad field raises
:class:`~scenex_drake.errors.ScenexError` with one line naming the field.

Frames and units: SI (m, s, rad, kg, Pa). ``W`` is the world (+z up); ``T`` is the
table-top frame (centre of the top surface, +z up, yawed by ``table.yaw``); grids
are table-aligned and given in ``T`` (see ``scenex_drake.core.grid.GridSpec``).
Objects are placed by their footprint centre in world x, y; z follows from resting
on the table.

The vision / touch / exploration sections are small dataclasses so each engineer
can add fields to their own section without touching the others.
"""

import math
import typing
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import List, Optional

import numpy as np

from scenex_drake.errors import ScenexError

STRATEGIES = ("stc", "u1", "u2", "u3", "random")
MAX_IMAGE_SIDE = 4096  # px; a 640 x 480 image is the default
SHAPES = ("box", "cylinder", "ellipsoid")
CONTACT_MODELS = ("hydroelastic", "hydroelastic_with_fallback", "point")
APPROXIMATIONS = ("sap", "similar", "lagged")  # the coupled hand needs a SAP-based solver


@dataclass
class PlantConfig:
    """MultibodyPlant settings.

    Attributes:
        time_step: discrete update period (s).
        contact_model: Drake contact model name.
        discrete_contact_approximation: 'sap', 'similar' or 'lagged' (SAP-based;
            TAMSI is refused because it ignores the hand's coupler constraint).
        contact_surface_representation: 'polygon' or 'triangle'.
        pad_resolution_hint: tactile-pad mesh resolution (m); 0.008 gives about
            2.1 contact faces per 3.4 mm taxel on a flat 1 mm press (0.006 gives
            6.6: the ellipsoid mesh refines in discrete levels).
        pad_hydroelastic_modulus: pad stiffness (Pa).
        object_compliance: 'compliant' (issue 3: touched objects deform) or
            'rigid' hydroelastic objects; rigid makes object-table contact a
            point contact, which is cheaper (scripts/bench_station.py compares
            both); pads stay compliant either way.
        object_hydroelastic_modulus: object stiffness (Pa), compliant objects.
        object_resolution_hint: object mesh resolution (m).
        hunt_crossley_dissipation: for pads and objects (s/m).
        friction: Coulomb coefficient (static = dynamic) of objects.
    """

    time_step: float = 1e-3
    contact_model: str = "hydroelastic_with_fallback"
    discrete_contact_approximation: str = "lagged"
    contact_surface_representation: str = "polygon"
    pad_resolution_hint: float = 0.008
    pad_hydroelastic_modulus: float = 2e5
    object_compliance: str = "compliant"
    object_hydroelastic_modulus: float = 1e6
    object_resolution_hint: float = 0.02
    hunt_crossley_dissipation: float = 5.0
    friction: float = 0.6


@dataclass
class RobotConfig:
    """Arm base, initial configuration, hand posture and the arm's gains.

    Attributes:
        base_position: iiwa_link_0 origin in W (m).
        base_yaw: iiwa base yaw about +z (rad).
        iiwa_q0: the seven iiwa joint angles at t = 0 (rad); the station holds them.
            The default puts the fingertip 10 cm over the grid's top-left cell
            centre (0.465, 0.255) with the finger down and the pads facing +x.
        hand_posture: the seven actuated hand joints in
            ``models.HAND_ACTUATED_JOINTS`` order (rad): f1_base, f1 proximal,
            f1 distal, f2 proximal, f2 distal, f3 proximal, f3 distal. The default
            folds f1 and f2 back and keeps the exploring finger f3 straight.
        kp, ki, kd: InverseDynamicsController gains (1/s^2, 1/s^3, 1/s), per joint.
    """

    base_position: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.75])
    base_yaw: float = 0.0
    iiwa_q0: List[float] = field(default_factory=lambda: [
        0.4467, 0.6059, 0.0315, -1.5878, -0.0219, 0.9483, 0.4853])
    hand_posture: List[float] = field(default_factory=lambda: [
        0.0, -1.4, -1.4, -1.4, -1.4, 0.0, 0.0])
    kp: float = 400.0
    ki: float = 20.0
    kd: float = 40.0


@dataclass
class TableConfig:
    """The table: a rigid-hydroelastic top on four legs.

    Attributes:
        length: along the table's x (m). width: along its y (m).
        thickness: top thickness (m).
        height: top surface height above the floor, z of frame T (m).
        center: (x, y) of the top's centre in W (m).
        yaw: table yaw about +z (rad).
    """

    length: float = 0.8
    width: float = 0.9
    thickness: float = 0.04
    height: float = 0.75
    center: List[float] = field(default_factory=lambda: [0.55, 0.0])
    yaw: float = 0.0


@dataclass
class ObjectConfig:
    """One object resting on the table (compliant-hydroelastic, free body).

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
        """Points (n, 2) on the footprint outline in W (box corners are exact)."""
        s, c, sn = self.size, math.cos(self.yaw), math.sin(self.yaw)
        if self.shape == "box":
            local = np.array([[sx * s[0] / 2, sy * s[1] / 2] for sx in (-1, 1) for sy in (-1, 1)])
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
        seed: RNG seed; same seed, same objects.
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

    seed: int = 0
    count: int = 3
    shapes: List[str] = field(default_factory=lambda: ["box", "cylinder", "ellipsoid"])
    footprint: List[float] = field(default_factory=lambda: [0.05, 0.11])
    height: List[float] = field(default_factory=lambda: [0.05, 0.14])
    region: List[float] = field(default_factory=list)
    gap: float = 0.03
    density: float = 400.0
    hidden: int = 0


@dataclass
class Fixation:
    """One head pose to visit: either pan/tilt, or a point to look at.

    Attributes:
        pan, tilt: joint angles (rad); used when ``point`` is empty.
        point: (x, y, z) in W to centre between the cameras (m).
    """

    pan: float = 0.0
    tilt: float = 0.0
    point: List[float] = field(default_factory=list)


@dataclass
class HeadConfig:
    """The pan-tilt stereo head.

    Attributes:
        base_position: head_base origin in W (m). base_yaw: its yaw (rad).
        fixations: head poses to visit in order; the first is the initial pose.
            Absent from a scenario file (or empty): attention chooses them
            (a wide look at the grid's centre, then up to ``max_fixations``
            object candidates, largest first). The Python default keeps one
            fixed point for code that builds a Scenario() directly.
        max_fixations: most fixations attention makes.
    """

    base_position: List[float] = field(default_factory=lambda: [1.3, 0.0, 1.3])
    base_yaw: float = math.pi
    fixations: List[Fixation] = field(default_factory=lambda: [Fixation(point=[0.5, 0.0, 0.75])])
    max_fixations: int = 4

    def pan_tilt(self, fixation: Fixation) -> np.ndarray:
        """(pan, tilt) in rad that points the head at ``fixation``.

        For a point, pan turns +x of head_base towards it and tilt drops the
        optical axes onto it from the tilt axis (0.08 m above head_base); the 3 cm
        camera offset in front of the axis is neglected.
        """
        if not fixation.point:
            return np.array([fixation.pan, fixation.tilt], dtype=float)
        d = np.asarray(fixation.point, dtype=float) - np.asarray(self.base_position, dtype=float)
        c, s = math.cos(self.base_yaw), math.sin(self.base_yaw)
        x, y = c * d[0] + s * d[1], -s * d[0] + c * d[1]
        return np.array([math.atan2(y, x), math.atan2(0.08 - d[2], math.hypot(x, y))])


@dataclass
class CameraConfig:
    """Intrinsics of both cameras (identical, parallel optical axes).

    Attributes:
        width, height: image size (px).
        fx: focal length (px); 0 = derive it from ``fov_y``.
        fov_y: vertical field of view (rad), used when ``fx`` is 0.
        near, far: clipping and depth range (m); depth outside is inf.
        baseline: left to right camera distance (m).
    """

    width: int = 640
    height: int = 480
    fx: float = 540.0
    fov_y: float = 0.0
    near: float = 0.1
    far: float = 3.0
    baseline: float = 0.093

    def focal_length(self) -> float:
        """fx = fy in px."""
        return self.fx if self.fx > 0 else 0.5 * self.height / math.tan(0.5 * self.fov_y)

    def vertical_fov(self) -> float:
        """fov_y in rad."""
        return self.fov_y if self.fx <= 0 else 2 * math.atan(0.5 * self.height / self.fx)


@dataclass
class GridConfig:
    """The table-aligned occupancy grids (in frame T).

    Attributes:
        origin: (x, y) in T of the outer corner of cell (0, 0) (m).
        extent: (size along x, size along y) (m); rounded down to whole coarse cells.
        coarse_cell: planning cell edge (m): the finger thickness, ~0.03.
        fine_factor: fine (stereo) cells per coarse cell edge.
    """

    origin: List[float] = field(default_factory=lambda: [-0.10, -0.27])
    extent: List[float] = field(default_factory=lambda: [0.30, 0.54])
    coarse_cell: float = 0.03
    fine_factor: int = 3

    def coarse_shape(self) -> tuple:
        """(rows, cols) of the coarse grid; rows along +y, cols along +x."""
        eps = 1e-9
        return (int(math.floor(self.extent[1] / self.coarse_cell + eps)),
                int(math.floor(self.extent[0] / self.coarse_cell + eps)))

    def resolution(self) -> float:
        """Fine cell edge (m)."""
        return self.coarse_cell / self.fine_factor

    def coarse_spec(self):
        """The coarse ``core.grid.GridSpec``."""
        from scenex_drake.core.grid import GridSpec
        return GridSpec(shape=self.coarse_shape(), resolution=self.coarse_cell,
                        origin=(float(self.origin[0]), float(self.origin[1])))

    def fine_spec(self):
        """The fine ``core.grid.GridSpec``."""
        return self.coarse_spec().refined(self.fine_factor)


@dataclass
class VisionConfig:
    """Stereo vision (Sec. IV).

    Attributes:
        num_disparities: SGBM disparity range (px, multiple of 16).
        block_size: SGBM block size (px, odd).
        sample_period: period at which the images are sampled (s).
        fovea_radius: only points within this distance (m) of a fixation
            point are segmented and projected (the foveal window; everything
            else stays unknown).
        figure_init_radius: the figure hypothesis starts from the points
            within this distance (m) of the fixation point.
        potts: smoothness penalty of the segmentation's belief propagation.
        p_occ_object, p_occ_surface: P(occ) written to cells under object
            voxels / where the table was seen.
    """

    num_disparities: int = 128
    block_size: int = 7
    sample_period: float = 0.5
    fovea_radius: float = 0.15
    figure_init_radius: float = 0.05
    potts: float = 1.5
    p_occ_object: float = 0.9
    p_occ_surface: float = 0.2


@dataclass
class TouchConfig:
    """Tactile sensing (Sec. IV-B).

    Attributes:
        sample_rate: tactile frames per second (Hz).
        noise_std: additive Gaussian taxel noise (Pa).
        calibration_frames: no-contact frames for the noise profile.
        phi_quantile: chi-square quantile of the contact threshold phi (per pad
            and frame; 1 - 1e-6 because a cell is ~120 tests, see core.haptic).
        consecutive_frames: frames in a row some pad must exceed phi for a
            contact (2 rejects a lone noise outlier, at 10 ms more latency).
        seed: noise seed.
    """

    sample_rate: float = 100.0
    noise_std: float = 200.0
    calibration_frames: int = 50
    phi_quantile: float = 0.999999
    consecutive_frames: int = 2
    seed: int = 0


@dataclass
class ExplorationConfig:
    """The exploration strategy (Sec. VII) and the haptic sweep.

    Attributes:
        strategy: 'stc' | 'u1' | 'u2' | 'u3'.
        alpha: U2 weight of the predictive variance against the path length
            (Eq. 9), in (0, 1); see core.planners.PlannerConfig.
        delta: discount of U3 in (0, 1].
        n_samples: PRM samples.
        seed: PRM sampling seed.
        gp_length_scale: squared-exponential length scale (m).
        gp_signal_std: kernel signal standard deviation.
        gp_noise_std: observation noise standard deviation.
        budget: haptic measurements allowed.
        fingertip_height: fingertip height over the table top during sweeps (m).
        reach_radius: horizontal reach from the iiwa base (m), Sec. VIII-B.
        reach_inner_radius: nearer than this the fingertip cannot sweep (m):
            with the base at table height, J4's 120 deg limit keeps the wrist
            away from the shoulder. Measured by IK (fingertip 2 cm over the table,
            finger down, pads facing +-x and +-y): all four reachable from 0.46 to
            0.78 m, some at 0.38-0.42, none at 0.34.
        speed: peak fingertip speed along the path (m/s).
        joint_speed_fraction: fraction of the joint velocity limits the arm may use
            (turns of the hand at a path corner are bounded by it), in (0, 1].
        block_distance: the arm counts as blocked when its fingertip lags
            this far (m) behind the commanded one (an object against the
            finger's side or back, which has no pads); it stops and the cell
            is left unmeasured. 0 = never, else >= 5 mm (free motion lags
            up to ~2 mm).
    """

    strategy: str = "stc"
    alpha: float = 0.5
    delta: float = 0.9
    n_samples: int = 100
    seed: int = 0
    gp_length_scale: float = 0.06
    gp_signal_std: float = 1.0
    gp_noise_std: float = 0.1
    budget: int = 300
    fingertip_height: float = 0.02
    reach_radius: float = 0.78
    reach_inner_radius: float = 0.45
    speed: float = 0.15
    joint_speed_fraction: float = 0.5
    block_distance: float = 0.01


@dataclass
class MeshcatConfig:
    """Meshcat and recording.

    Attributes:
        port: localhost port; 0 = the first free one from 7000.
        publish_period: visualizer period (s).
        show_contacts: add Drake's contact visualizer.
        record: record the run for a StaticHtml replay.
        record_file: where the replay goes ('' = none).
    """

    port: int = 0
    publish_period: float = 0.04
    show_contacts: bool = True
    record: bool = False
    record_file: str = ""


@dataclass
class Scenario:
    """A whole experiment. See the module docstring for frames and units."""

    name: str = "tabletop"
    description: str = ""
    duration: float = 2.0
    plant: PlantConfig = field(default_factory=PlantConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    table: TableConfig = field(default_factory=TableConfig)
    objects: List[ObjectConfig] = field(default_factory=list)
    random_objects: Optional[RandomObjectsConfig] = None
    head: HeadConfig = field(default_factory=HeadConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    touch: TouchConfig = field(default_factory=TouchConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    meshcat: MeshcatConfig = field(default_factory=MeshcatConfig)

    # ------------------------------------------------------------------ helpers
    def X_WT(self):
        """Table-top frame T in W as a 4x4 homogeneous matrix."""
        c, s = math.cos(self.table.yaw), math.sin(self.table.yaw)
        X = np.eye(4)
        X[:2, :2] = [[c, -s], [s, c]]
        X[:3, 3] = [self.table.center[0], self.table.center[1], self.table.height]
        return X

    def to_table(self, p_W) -> np.ndarray:
        """(n, 2) world xy -> table-frame xy."""
        p = np.atleast_2d(np.asarray(p_W, dtype=float))[:, :2]
        X = self.X_WT()
        return (p - X[:2, 3]) @ X[:2, :2]

    def to_world(self, p_T) -> np.ndarray:
        """(n, 2) table-frame xy -> world xy."""
        p = np.atleast_2d(np.asarray(p_T, dtype=float))[:, :2]
        X = self.X_WT()
        return p @ X[:2, :2].T + X[:2, 3]

    def wide_fixation(self) -> Fixation:
        """The head's wide look: the grid's centre on the table top."""
        g = self.grid.coarse_spec()
        c_W = self.to_world(np.array([[g.origin[0] + g.extent[0] / 2, g.origin[1] + g.extent[1] / 2]]))[0]
        return Fixation(point=[float(c_W[0]), float(c_W[1]), float(self.table.height)])

    def home_pan_tilt(self) -> np.ndarray:
        """The head's first pose (rad): the first fixation, or the wide look when attention chooses."""
        h = self.head
        return h.pan_tilt(h.fixations[0] if h.fixations else self.wide_fixation())

    def all_objects(self) -> List[ObjectConfig]:
        """Listed objects followed by the seeded random ones, all named."""
        from scenex_drake.sim.objects import generate_objects
        listed = [_named(o, i) for i, o in enumerate(self.objects)]
        if self.random_objects is None or self.random_objects.count == 0:
            return listed
        return listed + generate_objects(self, self.random_objects, listed)

    def validate(self) -> "Scenario":
        """Checks every field; raises ScenexError naming the first bad one."""
        _validate(self)
        return self


def _named(obj: ObjectConfig, i: int) -> ObjectConfig:
    if obj.name:
        return obj
    return ObjectConfig(**{**{f.name: getattr(obj, f.name) for f in fields(obj)},
                           "name": f"object_{i}"})


# ---------------------------------------------------------------------- loading
def load_scenario(path_or_text) -> Scenario:
    """Loads and validates a scenario from a YAML file path or YAML text.

    A ``Path``, or a string without a newline that ends in .yaml/.yml, is a file;
    any other string is YAML text.
    """
    is_file = isinstance(path_or_text, Path) or (
        "\n" not in str(path_or_text) and str(path_or_text).endswith((".yaml", ".yml")))
    where = str(path_or_text) if is_file else "<scenario text>"
    if is_file:
        path = Path(path_or_text)
        if path.is_dir():
            raise ScenexError(f"scenario {path} is a folder, expected a YAML file")
        if not path.is_file():
            raise ScenexError(f"scenario file {path} does not exist")
        text = path.read_text()
    else:
        text = str(path_or_text)
    try:
        scenario = yaml_load_scenario_text(text)
    except ScenexError as exc:
        raise ScenexError(f"{where}: {exc}") from None
    try:
        return scenario.validate()
    except ScenexError as exc:
        raise ScenexError(f"{where}: {exc}") from None


def yaml_load_scenario_text(text: str) -> Scenario:
    """Checks keys and types against the schema, then loads with yaml_load_typed.

    The pre-check names the offending field by its dotted path (pydrake's own
    messages do not); anything pydrake still refuses is re-worded to one line.
    """
    import yaml
    from pydrake.common.yaml import yaml_load_typed
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenexError(f"not valid YAML{where}: {getattr(exc, 'problem', None) or exc}") from None
    if raw is None:
        raise ScenexError("the scenario is empty: expected a YAML mapping of scenario fields")
    _check_schema(raw, Scenario, "")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except Exception as exc:  # pydrake raises RuntimeError/TypeError/ValueError
        raise ScenexError("bad scenario YAML: " + " ".join(str(exc).split())[:300]) from None
    if "fixations" not in (raw.get("head") or {}):
        scenario.head.fixations = []  # absent: attention picks them
    return scenario


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin in (list, List):
        return f"a list (each {_type_name(typing.get_args(tp)[0])})"
    if origin is typing.Union:
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if is_dataclass(tp):
        return f"a mapping ({tp.__name__})"
    return {float: "a number", int: "an integer", str: "a string", bool: "true/false"}.get(tp, str(tp))


def _check_schema(value, tp, path: str) -> None:
    """Raises ScenexError naming ``path`` if ``value`` does not fit type ``tp``."""
    where = path or "the scenario"
    origin = typing.get_origin(tp)
    if origin is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return
        return _check_schema(value, args[0], path)
    if is_dataclass(tp):
        if not isinstance(value, dict):
            raise ScenexError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        hints = typing.get_type_hints(tp)
        for key, sub in value.items():
            if key not in hints:
                raise ScenexError(f"{path + '.' if path else ''}{key}: unknown key; expected one of "
                                  f"{', '.join(hints)}")
            _check_schema(sub, hints[key], f"{path + '.' if path else ''}{key}")
        return
    if origin in (list, List):
        if not isinstance(value, list):
            raise ScenexError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        (elem,) = typing.get_args(tp)
        for i, v in enumerate(value):
            _check_schema(v, elem, f"{path}[{i}]")
        return
    ok = {float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
          int: lambda v: isinstance(v, int) and not isinstance(v, bool),
          str: lambda v: isinstance(v, str),
          bool: lambda v: isinstance(v, bool)}.get(tp, lambda v: True)(value)
    if not ok:
        raise ScenexError(f"{where}: expected {_type_name(tp)}, got {value!r}")


# ------------------------------------------------------------------- validation
def _need(cond: bool, message: str) -> None:
    if not cond:
        raise ScenexError(message)


def _finite_list(value, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    _need(arr.shape == (n,) and np.all(np.isfinite(arr)),
          f"{name} must be a list of {n} finite numbers, got {list(value)}")
    return arr


def _positive(value, name: str, allow_zero: bool = False) -> None:
    ok = value >= 0 if allow_zero else value > 0
    _need(math.isfinite(value) and ok,
          f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value}")


def _validate(sc: Scenario) -> None:
    p = sc.plant
    _positive(sc.duration, "duration", allow_zero=True)
    _positive(p.time_step, "plant.time_step")
    _need(p.contact_model in CONTACT_MODELS,
          f"plant.contact_model must be one of {', '.join(CONTACT_MODELS)}, got {p.contact_model!r}")
    _need(p.discrete_contact_approximation in APPROXIMATIONS,
          f"plant.discrete_contact_approximation must be one of {', '.join(APPROXIMATIONS)} "
          f"(the hand's coupler constraint needs SAP), got {p.discrete_contact_approximation!r}")
    _need(p.contact_surface_representation in ("polygon", "triangle"),
          f"plant.contact_surface_representation must be 'polygon' or 'triangle', "
          f"got {p.contact_surface_representation!r}")
    _need(p.object_compliance in ("compliant", "rigid"),
          f"plant.object_compliance must be 'compliant' or 'rigid', got {p.object_compliance!r}")
    for name in ("pad_resolution_hint", "pad_hydroelastic_modulus", "object_hydroelastic_modulus",
                 "object_resolution_hint"):
        _positive(getattr(p, name), f"plant.{name}")
    _positive(p.hunt_crossley_dissipation, "plant.hunt_crossley_dissipation", allow_zero=True)
    _positive(p.friction, "plant.friction", allow_zero=True)

    r = sc.robot
    _finite_list(r.base_position, 3, "robot.base_position")
    q0 = _finite_list(r.iiwa_q0, 7, "robot.iiwa_q0")
    limits = np.radians([170, 120, 170, 120, 170, 120, 175])
    bad = np.nonzero(np.abs(q0) > limits)[0]
    _need(bad.size == 0, f"robot.iiwa_q0[{bad[0] if bad.size else 0}] is outside the joint limit "
          f"+/-{np.degrees(limits[bad[0]]) if bad.size else 0:.0f} deg")
    hp = _finite_list(r.hand_posture, 7, "robot.hand_posture")
    _need(0.0 <= hp[0] <= math.pi / 2, f"robot.hand_posture[0] (f1_base) must be in [0, pi/2], got {hp[0]}")
    _need(np.all(np.abs(hp[1:]) <= math.pi / 2),
          "robot.hand_posture[1:] (flex joints) must be in [-pi/2, pi/2]")
    for name in ("kp", "kd"):
        _positive(getattr(r, name), f"robot.{name}")
    _positive(r.ki, "robot.ki", allow_zero=True)

    t = sc.table
    for name in ("length", "width", "thickness"):
        _positive(getattr(t, name), f"table.{name}")
    _positive(t.height, "table.height", allow_zero=True)
    _finite_list(t.center, 2, "table.center")

    all_objects = []
    for i, o in enumerate(sc.objects):
        _validate_object(sc, o, f"objects[{i}]")
        all_objects.append(_named(o, i))
    if sc.random_objects is not None:
        _validate_random(sc.random_objects)
    names = [o.name for o in all_objects]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ScenexError(f"objects: duplicate name {sorted(dup)[0]!r}; names must be unique")

    h = sc.head
    _finite_list(h.base_position, 3, "head.base_position")
    _need(int(h.max_fixations) >= 1, f"head.max_fixations must be an integer >= 1, got {h.max_fixations}")
    for i, fx in enumerate(h.fixations):
        if fx.point:
            _finite_list(fx.point, 3, f"head.fixations[{i}].point")
        pan, tilt = h.pan_tilt(fx)
        _need(abs(pan) <= math.pi / 2 + 1e-9, f"head.fixations[{i}] needs pan {pan:.3f} rad, "
              "outside the head's +/-pi/2")
        _need(-0.5236 - 1e-9 <= tilt <= 1.3963 + 1e-9, f"head.fixations[{i}] needs tilt {tilt:.3f} rad, "
              "outside the head's [-0.524, 1.396]")

    c = sc.camera
    _need(0 < c.width <= MAX_IMAGE_SIDE and 0 < c.height <= MAX_IMAGE_SIDE,
          f"camera.width and camera.height must be in (0, {MAX_IMAGE_SIDE}] px, got {c.width}x{c.height}")
    _need(c.fx > 0 or 0 < c.fov_y < math.pi, "camera: give fx > 0 (px) or fov_y in (0, pi) rad")
    _positive(c.near, "camera.near")
    _need(c.far > c.near, f"camera.far must exceed camera.near, got {c.far} <= {c.near}")
    _positive(c.baseline, "camera.baseline")

    g = sc.grid
    _finite_list(g.origin, 2, "grid.origin")
    ext = _finite_list(g.extent, 2, "grid.extent")
    _need(np.all(ext > 0), f"grid.extent must be two sizes > 0 m, got {list(g.extent)}")
    _positive(g.coarse_cell, "grid.coarse_cell")
    _need(int(g.fine_factor) >= 1, f"grid.fine_factor must be an integer >= 1, got {g.fine_factor}")
    _need(min(g.coarse_shape()) >= 1, "grid.extent must hold at least one coarse cell each way")
    t = sc.table
    x0, y0 = float(g.origin[0]), float(g.origin[1])
    x1, y1 = x0 + float(g.extent[0]), y0 + float(g.extent[1])
    _need(x0 >= -t.length / 2 - 1e-9 and x1 <= t.length / 2 + 1e-9 and y0 >= -t.width / 2 - 1e-9
          and y1 <= t.width / 2 + 1e-9,
          f"grid: origin {list(g.origin)} with extent {list(g.extent)} (table frame) must lie on the "
          f"{t.length} x {t.width} m table top")

    v = sc.vision
    _need(v.num_disparities > 0 and v.num_disparities % 16 == 0,
          f"vision.num_disparities must be a positive multiple of 16, got {v.num_disparities}")
    _need(v.block_size >= 1 and v.block_size % 2 == 1, f"vision.block_size must be odd, got {v.block_size}")
    _positive(v.sample_period, "vision.sample_period")
    _positive(v.fovea_radius, "vision.fovea_radius")
    _positive(v.figure_init_radius, "vision.figure_init_radius")
    _need(v.potts >= 0, f"vision.potts must be >= 0, got {v.potts}")
    _need(0.5 < v.p_occ_object < 1.0, f"vision.p_occ_object must be in (0.5, 1), got {v.p_occ_object}")
    _need(0.0 < v.p_occ_surface < 0.5, f"vision.p_occ_surface must be in (0, 0.5), got {v.p_occ_surface}")

    tc = sc.touch
    _positive(tc.sample_rate, "touch.sample_rate")
    _positive(tc.noise_std, "touch.noise_std", allow_zero=True)
    _need(tc.calibration_frames >= 2, f"touch.calibration_frames must be >= 2, got {tc.calibration_frames}")
    _need(int(tc.consecutive_frames) >= 1,
          f"touch.consecutive_frames must be an integer >= 1, got {tc.consecutive_frames}")
    _need(0 < tc.phi_quantile < 1, f"touch.phi_quantile must be in (0, 1), got {tc.phi_quantile}")

    e = sc.exploration
    _need(e.strategy in STRATEGIES,
          f"exploration.strategy must be one of {', '.join(STRATEGIES)}, got {e.strategy!r}")
    _need(0 < e.alpha < 1, f"exploration.alpha must be in (0, 1) (Eq. 9), got {e.alpha}")
    _need(0 < e.delta < 1, f"exploration.delta must be in (0, 1) (Eq. 10), got {e.delta}")
    _need(e.n_samples >= 1, f"exploration.n_samples must be >= 1, got {e.n_samples}")
    for name in ("gp_length_scale", "gp_signal_std", "reach_radius", "speed", "fingertip_height"):
        _positive(getattr(e, name), f"exploration.{name}")
    _need(0 <= e.reach_inner_radius < e.reach_radius,
          f"exploration.reach_inner_radius must be in [0, reach_radius), got {e.reach_inner_radius}")
    _positive(e.gp_noise_std, "exploration.gp_noise_std", allow_zero=True)
    _need(e.block_distance == 0 or e.block_distance >= 0.005,
          "exploration.block_distance must be 0 (off) or >= 0.005 m (the fingertip lags up to ~2 mm "
          f"in free motion), got {e.block_distance}")
    _need(0 < e.joint_speed_fraction <= 1,
          f"exploration.joint_speed_fraction must be in (0, 1], got {e.joint_speed_fraction}")
    _need(e.budget >= 0, f"exploration.budget must be >= 0 measurements, got {e.budget}")

    m = sc.meshcat
    _need(0 <= m.port <= 65535, f"meshcat.port must be in [0, 65535], got {m.port}")
    _positive(m.publish_period, "meshcat.publish_period")
    if sc.random_objects is not None and sc.random_objects.count:
        sc.all_objects()  # a placement that cannot succeed fails at load time


def _validate_object(sc: Scenario, o: ObjectConfig, where: str) -> None:
    _need(o.shape in SHAPES, f"{where}.shape must be one of {', '.join(SHAPES)}, got {o.shape!r}")
    n = 2 if o.shape == "cylinder" else 3
    size = _finite_list(o.size, n, f"{where}.size ({o.shape})")
    _need(np.all(size > 0), f"{where}.size must be > 0 m, got {list(o.size)}")
    _finite_list(o.position, 2, f"{where}.position")
    col = _finite_list(o.color, 4, f"{where}.color (RGBA)")
    _need(np.all((col >= 0) & (col <= 1)), f"{where}.color must be RGBA in [0, 1], got {list(o.color)}")
    _positive(o.mass, f"{where}.mass")
    t = sc.table
    p_T = sc.to_table(o.footprint_points())
    inside = (np.abs(p_T[:, 0]) <= t.length / 2 + 1e-9) & (np.abs(p_T[:, 1]) <= t.width / 2 + 1e-9)
    _need(bool(np.all(inside)), f"{where} ({o.name or o.shape}) at {list(o.position)} is off the table: "
          f"its footprint must lie within the {t.length} x {t.width} m top centred at {list(t.center)}")


def _validate_random(r: RandomObjectsConfig) -> None:
    _need(r.count >= 0, f"random_objects.count must be >= 0, got {r.count}")
    bad = [s for s in r.shapes if s not in SHAPES]
    _need(r.shapes and not bad, f"random_objects.shapes must be from {', '.join(SHAPES)}, got {r.shapes}")
    for name in ("footprint", "height"):
        lo, hi = _finite_list(getattr(r, name), 2, f"random_objects.{name}")
        _need(0 < lo <= hi, f"random_objects.{name} must be [min, max] with 0 < min <= max, got {[float(lo), float(hi)]}")
    if r.region:
        x0, y0, x1, y1 = _finite_list(r.region, 4, "random_objects.region")
        _need(x1 > x0 and y1 > y0, "random_objects.region must be [xmin, ymin, xmax, ymax] with max > min")
    _positive(r.gap, "random_objects.gap", allow_zero=True)
    _positive(r.density, "random_objects.density")
    _need(0 <= r.hidden <= r.count, f"random_objects.hidden must be in [0, count], got {r.hidden}")


def dataclass_fields(obj) -> dict:
    """Nested dict of a scenario (for printing)."""
    if is_dataclass(obj):
        return {f.name: dataclass_fields(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, list):
        return [dataclass_fields(v) for v in obj]
    return obj
