"""The typed scenario: one YAML file describes a whole tabletop experiment.

The schema is the :class:`Scenario` dataclass, made where Drake has one of Drake's
own config types (``MultibodyPlantConfig``, ``SimulatorConfig``) and of small
dataclasses of ours. :func:`load_scenario` reads it in layers with
``pydrake.common.yaml.yaml_load_typed`` (defaults, then the file, then override
text, then ``--set KEY=VALUE`` overrides), fills the seeds derived from
``random_seed`` (:func:`derived_seed`) and runs the checks of
:mod:`scenex_drake.sim.scenario_checks`. Every bad field raises
:class:`~scenex_drake.errors.ScenexError` with one line naming its dotted path.

Frames and units: SI (m, s, rad, kg, Pa). ``W`` is the world (+z up); ``T`` is the
table-top frame (centre of the top surface, +z up, yawed by ``table.yaw``); grids
are table-aligned and given in ``T`` (see ``scenex_drake.core.grid.GridSpec``).
Objects are placed by their footprint centre in world x, y; z follows from resting
on the table (geometry and placement: :mod:`scenex_drake.sim.objects`).
"""

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

from scenex_drake.errors import ScenexError
from scenex_drake.sim import scenario_checks
from scenex_drake.sim.head_config import Fixation, HeadConfig, StereoCameraConfig  # noqa: F401 (re-exported)
from scenex_drake.sim.objects import ObjectConfig, PlacementArea, RandomObjectsConfig, generate_objects, named
from scenex_drake.sim.seeds import SEED_STREAMS, derived_seed, resolve_seeds  # noqa: F401 (re-exported)


def _plant_defaults() -> MultibodyPlantConfig:
    # pinned so a Drake upgrade cannot change a run. The step is 2 ms, not Drake's 1 ms: it halves
    # the plant's cost and the demo and twenty random tables keep their results (docs/speed.md,
    # round 11); the coupled hand needs a SAP-based approximation ('lagged' or 'similar').
    return MultibodyPlantConfig(time_step=2e-3, contact_model="hydroelastic_with_fallback",
                                discrete_contact_approximation="lagged",
                                contact_surface_representation="polygon")


@dataclass
class ContactConfig:
    """Contact properties of the pads and objects (what ``MultibodyPlantConfig`` lacks).

    Attributes:
        pad_resolution_hint: tactile-pad mesh resolution (m); 0.008 gives about
            2.1 contact faces per 3.4 mm taxel on a flat 1 mm press (0.006 gives
            6.6: the ellipsoid mesh refines in discrete levels).
        pad_hydroelastic_modulus: pad stiffness (Pa).
        object_compliance: 'compliant' (issue 3: touched objects deform) or
            'rigid' hydroelastic objects; rigid makes object-table contact a
            point contact, which is cheaper (scripts/bench_station.py compares
            both); pads stay compliant either way. An ellipsoid that can roll
            is rigid whatever this says (``sim.objects.can_roll``).
        object_hydroelastic_modulus: object stiffness (Pa), compliant objects.
        object_resolution_hint: object mesh resolution (m).
        hunt_crossley_dissipation: for pads and objects (s/m).
        friction: Coulomb coefficient (static = dynamic) of objects.
    """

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
        collision_window: with W > 1 the arm's collision detector also
            tests the mean of the last W joint-torque samples (5 ms each),
            so that a small force held for tens of ms is felt (a light
            object pushed along by a phalanx's side: 0.5 N, 2-5 sigma per
            joint and sample). 8 (the default, 40 ms; measured on random
            seeds 0-19 and the demo, README); 1 = per sample only.
        p_misplaced: probability that a contact is charged to a cell whose
            centre the touched object does not cover (it only reaches into
            the cell); caps one contact's evidence at log(1 / p_misplaced)
            (core.haptic.charged_contact_logodds). 0 = the detector's
            likelihoods as they are.
        seed: noise seed; None (the default) = derived from the scenario's
            ``random_seed`` (see :func:`derived_seed`).
    """

    sample_rate: float = 100.0
    noise_std: float = 200.0
    calibration_frames: int = 50
    phi_quantile: float = 0.999999
    consecutive_frames: int = 2
    collision_window: int = 8
    p_misplaced: float = 0.2
    seed: Optional[int] = None


@dataclass
class ExplorationConfig:
    """The exploration strategy (Sec. VII) and the haptic sweep.

    Attributes:
        strategy: one of ``scenex_drake.core.planners.STRATEGIES``.
        alpha: U2 weight of the predictive variance against the path length
            (Eq. 9), in (0, 1); see core.planners.PlannerConfig.
        delta: discount of U3 in (0, 1].
        n_samples: PRM samples of U1-U3 (``ig`` keeps its own roadmap size,
            core.planners.PlannerConfig.ig_n_samples).
        seed: seed of the PRM sampling and the GP's training-cell draws; None
            (the default) = derived from the scenario's ``random_seed``.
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
        speed_near_objects: the sweep into a cell beside one the grid
            believes occupied (P > 0.5) goes at this fraction of ``speed``, in
            (0, 1]: a gentler pass where an object is likely met, which pushes
            a light object less before the reflex stops the arm. 1 = off.
        joint_speed_fraction: fraction of the joint velocity limits the arm may use
            (turns of the hand at a path corner are bounded by it), in (0, 1].
        transit_timing: how the phases before a sweep (turns, lifts, hops) are
            timed: 'cruise' (at their speed share between smooth ramps set by the
            arm's acceleration limits, when faster: ``core.motion.cruise_timing``;
            a fifth less simulated time than 'min_jerk', the same grid AUC over
            20 random tables: README, round 14) or 'min_jerk' (as the sweep itself).
        block_distance: the arm counts as blocked when its fingertip lags
            this far (m) behind the commanded one (an object against the
            finger's side or back, which has no pads); it stops and the cell
            is left unmeasured. 0 = never, else >= 5 mm (free motion lags
            up to ~2 mm).
        approach_height: height over the table top (m) at which the finger
            crosses from the start posture to its first cell (and hops), to be
            above every object (the random tables' are at most 0.14 m), before
            it is lowered into that cell (which vision saw free); must exceed
            ``fingertip_height``; raised over the tallest object the head saw.
        link_clearance: the arm's links and the hand (all but the exploring
            finger's distal link) keep this far (m) from the segmented objects
            the head saw on the table (planning.clearance); a target no move
            reaches that way is unreachable. 0 (the default, until the
            demo and the random tables are measured with it) = no check;
            ``diagrams/tabletop_hard.yaml`` sets 0.01.
        ig_n_samples: ``ig``'s roadmap nodes (core.planners.PlannerConfig).
        ig_sweep_length: longest straight sweep from the finger ``ig``
            considers (m; rounded to planning cells, 0.75 m = 25 cells of 3 cm).
        ig_plan_cost: ``ig``'s fixed cost of one plan, in measurements.
        ig_prior_occ: occupied fraction ``ig`` assumes where the GP knows
            nothing, in (0, 1); 0.5 leaves the GP's P(occ) as it is.
        ig_node_floor: ``ig``'s roadmap nodes are drawn by variance plus this
            times the mean variance (0: by variance alone, as U1-U3).
        ig_route_below: ``ig``'s roadmap edges avoid unknown cells whose
            chance to stop the path is above this, in (0, 1] (1: none avoided).
            ``ig``'s GP length scale and noise are the loop's own
            (``gp_length_scale``, ``gp_noise_std``); core/infogain.py says
            how each of these was chosen.
    """

    strategy: str = "stc"
    alpha: float = 0.5
    delta: float = 0.9
    n_samples: int = 100
    seed: Optional[int] = None
    gp_length_scale: float = 0.06
    gp_signal_std: float = 1.0
    gp_noise_std: float = 0.1
    budget: int = 300
    fingertip_height: float = 0.02
    reach_radius: float = 0.78
    reach_inner_radius: float = 0.45
    speed: float = 0.15
    speed_near_objects: float = 1.0
    joint_speed_fraction: float = 0.5
    transit_timing: str = "cruise"
    block_distance: float = 0.01
    approach_height: float = 0.20
    link_clearance: float = 0.0
    ig_n_samples: int = 200
    ig_sweep_length: float = 0.75
    ig_plan_cost: float = 3.0
    ig_prior_occ: float = 0.05
    ig_node_floor: float = 1.0
    ig_route_below: float = 1.0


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
    """A whole experiment. See the module docstring for frames and units.

    Attributes:
        random_seed: the one seed; every seed left unset (``random_objects.seed``,
            ``touch.seed``, ``exploration.seed``) is derived from it.
        plant: Drake's MultibodyPlantConfig (time step, contact model, ...).
        contact: pad and object contact properties.
        simulator: Drake's SimulatorConfig, applied to the run's Simulator.
        stereo: the stereo cameras (not ``pydrake.systems.sensors.CameraConfig``).
    """

    name: str = "tabletop"
    description: str = ""
    random_seed: int = 0
    duration: float = 2.0
    plant: MultibodyPlantConfig = field(default_factory=_plant_defaults)
    contact: ContactConfig = field(default_factory=ContactConfig)
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    table: TableConfig = field(default_factory=TableConfig)
    objects: List[ObjectConfig] = field(default_factory=list)
    random_objects: Optional[RandomObjectsConfig] = None
    head: HeadConfig = field(default_factory=HeadConfig)
    stereo: StereoCameraConfig = field(default_factory=StereoCameraConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    touch: TouchConfig = field(default_factory=TouchConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    meshcat: MeshcatConfig = field(default_factory=MeshcatConfig)

    def __post_init__(self):
        # a Scenario built in code is as deterministic as a loaded one
        resolve_seeds(self)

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

    def placement_area(self) -> PlacementArea:
        """Where ``random_objects`` may go: its region, else the grid's area in W."""
        spec = self.random_objects
        if spec is not None and spec.region:
            region = tuple(float(v) for v in spec.region)
        else:
            g = self.grid
            x0, y0 = g.origin
            x1, y1 = x0 + g.extent[0], y0 + g.extent[1]
            corners_W = self.to_world(np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]))
            (wx0, wy0), (wx1, wy1) = corners_W.min(axis=0), corners_W.max(axis=0)
            region = (wx0, wy0, wx1, wy1)
        return PlacementArea(region=region, table_half_extent=(self.table.length / 2, self.table.width / 2),
                             to_table=self.to_table, robot_base=tuple(self.robot.base_position[:2]),
                             reach_radius=self.exploration.reach_radius)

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
        listed = [named(o, i) for i, o in enumerate(self.objects)]
        if self.random_objects is None or self.random_objects.count == 0:
            return listed
        return listed + generate_objects(self.random_objects, self.placement_area(), listed)

    def validate(self) -> "Scenario":
        """Checks every field; raises ScenexError naming the first bad one."""
        scenario_checks.validate(self)
        return self


def _unresolved_defaults() -> "Scenario":
    """``Scenario()`` with its derived seeds unset again, the base layer of loading."""
    base = Scenario()
    for section in SEED_STREAMS:
        if getattr(base, section) is not None:
            getattr(base, section).seed = None
    return base


# ---------------------------------------------------------------------- loading
def load_scenario(filename=None, *, data: Optional[str] = None, overrides: Sequence[str] = (),
                  defaults: Optional["Scenario"] = None) -> "Scenario":
    """Loads and checks a scenario in layers, like manipulation's ``LoadScenario``.

    Layers, each merged over the one before with ``yaml_load_typed``: ``defaults``
    (default ``Scenario()``; the seeds it holds count as set), the file, the YAML
    text ``data``, then each ``overrides`` item ``KEY=VALUE`` (see
    :func:`scenario_checks.parse_set`).
    Seeds still unset are then derived from ``random_seed``, and every field checked.

    Args:
        filename: a YAML file (``Path`` or str). For backward compatibility a str
            holding a newline or not ending in .yaml/.yml is taken as YAML text.
        data: YAML text merged after the file.
        overrides: ``--set`` items, dotted keys into the scenario.
        defaults: the scenario to start from.

    Raises:
        ScenexError: one line naming the file or override and the dotted field.
    """
    layers = []
    if filename is not None:
        is_file = isinstance(filename, Path) or (
            "\n" not in str(filename) and str(filename).endswith((".yaml", ".yml")))
        if is_file:
            layers.append((str(filename), scenario_checks.read_file(Path(filename)), True))
        else:
            layers.append(("<scenario text>", str(filename), True))
    if data is not None:
        layers.append(("<scenario text>", data, False))
    for item in overrides:
        layers.append((f"--set {item}", scenario_checks.parse_set(item), False))
    result = copy.deepcopy(defaults) if defaults is not None else _unresolved_defaults()
    for where, text, required in layers:
        try:
            result = scenario_checks.load_layer(Scenario, text, result, required)
        except ScenexError as exc:
            raise ScenexError(f"{where}: {exc}") from None
    if layers and not any(scenario_checks.sets_fixations(text) for _, text, _ in layers):
        result.head.fixations = []  # no file lists them: attention picks them (Sec. IX, ref. [8])
    where = layers[0][0] if layers else "the default scenario"
    if overrides:
        where += " with " + " ".join(f"--set {item}" for item in overrides)
    try:
        return resolve_seeds(result).validate()
    except ScenexError as exc:
        raise ScenexError(f"{where}: {exc}") from None
