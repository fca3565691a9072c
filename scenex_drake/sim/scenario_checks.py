"""Checks of a scenario: reading its YAML layers and checking every value.

Type errors are found by ``pydrake.common.yaml.yaml_load_typed`` itself; since
its messages do not say where in the document the bad value sits, a refused
layer is loaded again one key at a time (:func:`_locate`) to name the dotted field
(``objects[0].visible: expected true/false, got 'maybe'``). Value checks (ranges,
shapes, placement) are in :func:`validate`. Every message is one line.
"""

import logging
import math
import typing
from collections.abc import Mapping
from dataclasses import is_dataclass
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes

from scenex_drake.core.planners import STRATEGIES
from scenex_drake.errors import ScenexError
from scenex_drake.sim.objects import SHAPES, footprints_overlap, named
from scenex_drake.sim.seeds import SEED_STREAMS

_log = logging.getLogger("scenex_drake.scenario")
MAX_IMAGE_SIDE = 4096  # px; a 640 x 480 image is the default
CONTACT_MODELS = ("hydroelastic", "hydroelastic_with_fallback", "point")
APPROXIMATIONS = ("sap", "similar", "lagged")  # the coupled hand needs a SAP-based solver
#: fields renamed when the scenario embedded Drake's config types (old -> new dotted path)
RENAMED = {"camera": "stereo", **{f"plant.{name}": f"contact.{name}" for name in (
    "pad_resolution_hint", "pad_hydroelastic_modulus", "object_compliance", "object_hydroelastic_modulus",
    "object_resolution_hint", "hunt_crossley_dissipation", "friction")}}


# ---------------------------------------------------------------------- reading
def read_file(path: Path) -> str:
    """The text of scenario file ``path``; ScenexError if it is missing or unreadable."""
    if path.is_dir():
        raise ScenexError(f"scenario {path} is a folder, expected a YAML file")
    if not path.is_file():
        raise ScenexError(f"scenario file {path} does not exist")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenexError(f"scenario file {path} cannot be read: {exc}") from None


def add_set_argument(parser) -> None:
    """The ``--set KEY=VALUE`` option of every command that loads a scenario (into ``args.overrides``)."""
    parser.add_argument("--set", dest="overrides", action="append", default=None, metavar="KEY=VALUE",
                        help="override one scenario field after the file, e.g. --set random_objects.seed=23 "
                             "--set touch.noise_std=0 (dotted KEY, VALUE parsed as YAML; repeatable)")


def parse_set(item: str) -> str:
    """YAML text for one ``--set KEY=VALUE``: ``a.b.c=V`` becomes ``{a: {b: {c: V}}}``.

    KEY is a dotted path of mapping keys (lists are replaced whole, e.g.
    ``robot.base_position=[0, 0, 0.7]``); VALUE is parsed as YAML (a scalar, or a
    flow list or mapping).
    """
    key, sep, value = str(item).partition("=")
    key = key.strip()
    parts = key.split(".")
    if not sep or not key or not all(p.strip() for p in parts):
        raise ScenexError(f"--set {item}: expected KEY=VALUE with a dotted KEY, e.g. touch.noise_std=0")
    if any(c in key for c in "[] "):
        raise ScenexError(f"--set {item}: KEY must be dotted mapping keys (no list index); "
                          "give a whole list instead, e.g. robot.base_position=[0, 0, 0.75]")
    try:
        parsed = yaml.safe_load(value) if value.strip() else ""
    except yaml.YAMLError as exc:
        raise ScenexError(f"--set {item}: VALUE is not valid YAML: {getattr(exc, 'problem', None) or exc}") \
            from None
    tree = parsed
    for part in reversed(parts):
        tree = {part: tree}
    return yaml.safe_dump(tree, default_flow_style=True)


def sets_fixations(text: str) -> bool:
    """Does this YAML layer give ``head.fixations``?"""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError:
        return False
    head = raw.get("head") if isinstance(raw, dict) else None
    return isinstance(head, dict) and "fixations" in head


def load_layer(schema, text: str, target, required: bool):
    """Merges YAML ``text`` over ``target`` (a ``schema`` instance) with yaml_load_typed.

    An empty document is an error when ``required`` (the scenario file), else
    leaves ``target`` as it is. Raises ScenexError naming the bad field.
    """
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenexError(f"not valid YAML{where}: {getattr(exc, 'problem', None) or exc}") from None
    if raw is None:
        if required:
            raise ScenexError("the scenario is empty: expected a YAML mapping of scenario fields")
        return target
    if not isinstance(raw, Mapping):
        raise ScenexError(f"the scenario: expected {_type_name(schema)} of scenario fields, got {raw!r}")
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=target)
    except Exception as exc:  # pydrake raises RuntimeError/TypeError/ValueError/AssertionError
        message = _locate(schema, raw, "")
        raise ScenexError(message or "bad scenario YAML: " + " ".join(str(exc).split())[:300]) from None


def _fields_of(schema) -> dict:
    """Field name -> type of a dataclass or of a bound Drake config type (``__fields__``)."""
    if is_dataclass(schema):
        return typing.get_type_hints(schema)
    return {f.name: f.type for f in getattr(schema, "__fields__", ())}


def _is_schema(tp) -> bool:
    return is_dataclass(tp) or hasattr(tp, "__fields__")


def _strip_optional(tp):
    if typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0] if len(args) == 1 else tp
    return tp


def _loads(schema, mapping: dict) -> bool:
    """Whether yaml_load_typed accepts ``mapping`` for ``schema``."""
    try:
        yaml_load_typed(schema=schema, data=yaml.safe_dump(mapping))
    except Exception:
        return False
    return True


def _locate(schema, raw: Mapping, path: str):
    """The one-line message for the first key of ``raw`` that yaml_load_typed refuses, or None."""
    hints = _fields_of(schema)
    for key, value in raw.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in hints:
            moved = f" ({where} is now {RENAMED[where]})" if where in RENAMED else ""
            return f"{where}: unknown key{moved}; expected one of {', '.join(hints)}"
        if _loads(schema, {key: value}):
            continue
        tp = _strip_optional(hints[key])
        if _is_schema(tp) and isinstance(value, Mapping):
            return _locate(tp, value, where) or f"{where}: bad value {value!r}"
        elem = typing.get_args(tp)[0] if typing.get_origin(tp) in (list, list) else None
        if elem is not None and _is_schema(elem) and isinstance(value, list):
            for i, item in enumerate(value):
                if not isinstance(item, Mapping):
                    return f"{where}[{i}]: expected {_type_name(elem)}, got {item!r}"
                found = _locate(elem, item, f"{where}[{i}]")
                if found:
                    return found
        return f"{where}: expected {_type_name(hints[key])}, got {value!r}"
    return None


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin in (list, list):
        return f"a list (each {_type_name(typing.get_args(tp)[0])})"
    if origin is typing.Union:
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None)) + " (or null)"
    if _is_schema(tp):
        return f"a mapping ({tp.__name__})"
    return {float: "a number", int: "an integer", str: "a string", bool: "true/false"}.get(tp, str(tp))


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


def validate(sc) -> None:
    """Checks every value of a loaded Scenario ``sc``; ScenexError names the first bad field."""
    p = sc.plant
    _positive(sc.duration, "duration", allow_zero=True)
    for section in SEED_STREAMS:
        config = getattr(sc, section)
        if config is not None:
            _need(config.seed is None or config.seed >= 0, f"{section}.seed must be >= 0, got {config.seed}")
    _positive(p.time_step, "plant.time_step")
    _need(p.contact_model in CONTACT_MODELS,
          f"plant.contact_model must be one of {', '.join(CONTACT_MODELS)}, got {p.contact_model!r}")
    _need(p.discrete_contact_approximation in APPROXIMATIONS,
          f"plant.discrete_contact_approximation must be one of {', '.join(APPROXIMATIONS)} "
          f"(the hand's coupler constraint needs SAP), got {p.discrete_contact_approximation!r}")
    _need(p.contact_surface_representation in ("polygon", "triangle"),
          f"plant.contact_surface_representation must be 'polygon' or 'triangle', "
          f"got {p.contact_surface_representation!r}")
    k = sc.contact
    _need(k.object_compliance in ("compliant", "rigid"),
          f"contact.object_compliance must be 'compliant' or 'rigid', got {k.object_compliance!r}")
    for name in ("pad_resolution_hint", "pad_hydroelastic_modulus", "object_hydroelastic_modulus",
                 "object_resolution_hint"):
        _positive(getattr(k, name), f"contact.{name}")
    _positive(k.hunt_crossley_dissipation, "contact.hunt_crossley_dissipation", allow_zero=True)
    _positive(k.friction, "contact.friction", allow_zero=True)

    s = sc.simulator
    schemes = GetIntegrationSchemes()
    _need(s.integration_scheme in schemes,
          f"simulator.integration_scheme must be one of {', '.join(schemes)}, got {s.integration_scheme!r}")
    _positive(s.max_step_size, "simulator.max_step_size")
    _positive(s.accuracy, "simulator.accuracy")
    _positive(s.target_realtime_rate, "simulator.target_realtime_rate", allow_zero=True)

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
        all_objects.append(named(o, i))
    for j, b in enumerate(all_objects):
        for i, a in enumerate(all_objects[:j]):
            _need(not footprints_overlap(a, b), f"objects[{j}] ({b.name}) at {list(b.position)} overlaps objects[{i}] "
                  f"({a.name}) at {list(a.position)}: objects stand on the table and must not interpenetrate")
    if sc.random_objects is not None:
        _validate_random(sc.random_objects)
    names = [o.name for o in all_objects]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ScenexError(f"objects: duplicate name {sorted(dup)[0]!r}; names must be unique")

    h = sc.head
    _finite_list(h.base_position, 3, "head.base_position")
    _need(int(h.max_fixations) >= 1, f"head.max_fixations must be an integer >= 1, got {h.max_fixations}")
    _need(int(h.relook_every) >= 0 and int(h.relook_every) == h.relook_every,
          f"head.relook_every must be an integer >= 0 measurements (0 = never), got {h.relook_every}")
    for i, fx in enumerate(h.fixations):
        if fx.point:
            _finite_list(fx.point, 3, f"head.fixations[{i}].point")
        pan, tilt = h.pan_tilt(fx)
        _need(abs(pan) <= math.pi / 2 + 1e-9, f"head.fixations[{i}] needs pan {pan:.3f} rad, "
              "outside the head's +/-pi/2")
        _need(-0.5236 - 1e-9 <= tilt <= 1.3963 + 1e-9, f"head.fixations[{i}] needs tilt {tilt:.3f} rad, "
              "outside the head's [-0.524, 1.396]")

    c = sc.stereo
    _need(0 < c.width <= MAX_IMAGE_SIDE and 0 < c.height <= MAX_IMAGE_SIDE,
          f"stereo.width and stereo.height must be in (0, {MAX_IMAGE_SIDE}] px, got {c.width}x{c.height}")
    _need(c.fx > 0 or 0 < c.fov_y < math.pi, "stereo: give fx > 0 (px) or fov_y in (0, pi) rad")
    _positive(c.near, "stereo.near")
    _need(c.far > c.near, f"stereo.far must exceed stereo.near, got {c.far} <= {c.near}")
    _positive(c.baseline, "stereo.baseline")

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
    _need(0 <= tc.p_misplaced < 1, f"touch.p_misplaced must be in [0, 1), got {tc.p_misplaced}")
    _need(int(tc.collision_window) == tc.collision_window and tc.collision_window >= 1,
          f"touch.collision_window must be an integer >= 1 (torque samples), got {tc.collision_window}")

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
    _need(0 <= e.link_clearance <= 0.1,
          f"exploration.link_clearance must be in [0, 0.1] m (0 = no check), got {e.link_clearance}")
    _need(e.ig_n_samples >= 1, f"exploration.ig_n_samples must be >= 1, got {e.ig_n_samples}")
    _need(e.ig_sweep_length >= sc.grid.coarse_cell,
          f"exploration.ig_sweep_length must be at least one planning cell ({sc.grid.coarse_cell} m), "
          f"got {e.ig_sweep_length}")
    _positive(e.ig_plan_cost, "exploration.ig_plan_cost", allow_zero=True)
    _need(0 < e.ig_prior_occ < 1, f"exploration.ig_prior_occ must be in (0, 1), got {e.ig_prior_occ}")
    _positive(e.ig_node_floor, "exploration.ig_node_floor", allow_zero=True)
    _need(0 < e.ig_route_below <= 1, f"exploration.ig_route_below must be in (0, 1], got {e.ig_route_below}")
    _need(e.approach_height > e.fingertip_height,
          f"exploration.approach_height must exceed fingertip_height = {e.fingertip_height} m, "
          f"got {e.approach_height}")
    _need(0 < e.joint_speed_fraction <= 1,
          f"exploration.joint_speed_fraction must be in (0, 1], got {e.joint_speed_fraction}")
    _need(0 < e.speed_near_objects <= 1,
          f"exploration.speed_near_objects must be in (0, 1] (a fraction of exploration.speed), "
          f"got {e.speed_near_objects}")
    _need(e.transit_timing in ("cruise", "min_jerk"),
          f"exploration.transit_timing must be 'cruise' or 'min_jerk', got {e.transit_timing!r}")
    _need(e.budget >= 0, f"exploration.budget must be >= 0 measurements, got {e.budget}")

    m = sc.meshcat
    _need(0 <= m.port <= 65535, f"meshcat.port must be in [0, 65535], got {m.port}")
    _positive(m.publish_period, "meshcat.publish_period")
    if sc.random_objects is not None and sc.random_objects.count:
        sc.all_objects()  # a placement that cannot succeed fails at load time
    _warn_off_grid(sc)


def _warn_off_grid(sc) -> None:
    """Says so when a listed object stands wholly off the planning grid: it is neither explored nor scored."""
    g = sc.grid
    lo = np.asarray(g.origin, dtype=float)
    hi = lo + np.asarray(g.coarse_shape()[::-1], dtype=float) * g.coarse_cell
    for i, o in enumerate(sc.objects):
        p_T = sc.to_table(o.footprint_points())
        if np.any(p_T.max(axis=0) <= lo) or np.any(p_T.min(axis=0) >= hi):
            _log.warning(f"objects[{i}] ({o.name or o.shape}) at {list(o.position)} stands off the planning grid "
                         f"(x {lo[0]:.2f}..{hi[0]:.2f}, y {lo[1]:.2f}..{hi[1]:.2f} m in the table frame, "
                         "grid.origin and grid.extent): it is neither explored nor scored")


def _validate_object(sc, o, where: str) -> None:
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


def _validate_random(r) -> None:
    _need(r.count >= 0, f"random_objects.count must be >= 0, got {r.count}")
    bad = [s for s in r.shapes if s not in SHAPES]
    _need(r.shapes and not bad, f"random_objects.shapes must be from {', '.join(SHAPES)}, got {r.shapes}")
    for name in ("footprint", "height"):
        lo, hi = _finite_list(getattr(r, name), 2, f"random_objects.{name}")
        _need(0 < lo <= hi,
              f"random_objects.{name} must be [min, max] with 0 < min <= max, got {[float(lo), float(hi)]}")
    if r.region:
        x0, y0, x1, y1 = _finite_list(r.region, 4, "random_objects.region")
        _need(x1 > x0 and y1 > y0, "random_objects.region must be [xmin, ymin, xmax, ymax] with max > min")
    _positive(r.gap, "random_objects.gap", allow_zero=True)
    _positive(r.density, "random_objects.density")
    _need(0 <= r.hidden <= r.count, f"random_objects.hidden must be in [0, count], got {r.hidden}")
