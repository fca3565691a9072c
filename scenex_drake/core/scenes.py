"""Synthetic ground-truth scenes (Sec. VIII-A-1) and user-supplied maps.

A scene is a bool map (True = occupied) of ten random objects -- circles,
ellipses and rectangles of random size, aspect ratio, orientation and
position, overlaps allowed -- plus three camera views from a fixed position on
the map's left side (col < 0) with random viewing directions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenex_drake.core.beam import BeamModel, CameraPose
from scenex_drake.core.grid import GridSpec, OccupancyGrid
from scenex_drake.errors import ScenexError

SHAPES = ("circle", "ellipse", "rectangle")


@dataclass(frozen=True)
class SceneConfig:
    """Parameters of the synthetic scene generator (all lengths in cells).

    Attributes:
        shape: (rows, cols) of the map; the paper uses 70 x 70.
        n_objects: objects per scene (paper: ten).
        semi_axis: range of an object's larger half-extent (radius, semi-major
            axis, half of the long side), drawn uniformly.
        aspect: range of the ratio short/long half-extent of ellipses and
            rectangles, drawn uniformly (circles have 1).
        n_views: camera views per scene (paper: three).
        camera_position: (row, col) of the camera as fractions of (rows,
            cols); col < 0 puts it left of the map, row 0.5 halfway up.
        direction_spread: viewing directions are uniform in
            [-spread, +spread] (rad) around +col, i.e. into the map.
        fov: full field of view of each view (rad).
        n_rays: rays per view; with 0.5 deg between rays every cell within
            ~110 cells is crossed by at least one ray.
        beam: the camera's inverse sensor model.
    """

    shape: tuple[int, int] = (70, 70)
    n_objects: int = 10
    semi_axis: tuple[float, float] = (3.0, 9.0)
    aspect: tuple[float, float] = (0.3, 1.0)
    n_views: int = 3
    camera_position: tuple[float, float] = (0.5, -0.2)
    direction_spread: float = np.deg2rad(30.0)
    fov: float = np.deg2rad(60.0)
    n_rays: int = 120
    beam: BeamModel = field(default_factory=BeamModel)

    def __post_init__(self):
        if len(self.shape) != 2 or min(self.shape) < 1:
            raise ScenexError(f"scene shape must be two positive integers, got {self.shape!r}")
        if self.n_objects < 0 or self.n_views < 0:
            raise ScenexError("scene n_objects and n_views must be >= 0")
        if not (0 < self.semi_axis[0] <= self.semi_axis[1]):
            raise ScenexError(f"scene semi_axis must be 0 < lo <= hi, got {self.semi_axis!r}")
        if not (0 < self.aspect[0] <= self.aspect[1] <= 1):
            raise ScenexError(f"scene aspect must be 0 < lo <= hi <= 1, got {self.aspect!r}")


def draw_objects(rng: np.random.Generator, shape, config: SceneConfig = SceneConfig()) -> np.ndarray:
    """A ground-truth map of ``config.n_objects`` random objects (bool, True = occupied)."""
    rows, cols = shape
    rr, cc = np.indices((rows, cols), dtype=float)
    rr += 0.5
    cc += 0.5
    truth = np.zeros((rows, cols), dtype=bool)
    for _ in range(config.n_objects):
        kind = SHAPES[rng.integers(len(SHAPES))]
        a = rng.uniform(*config.semi_axis)
        b = a if kind == "circle" else a * rng.uniform(*config.aspect)
        phi = rng.uniform(0.0, np.pi)
        r0, c0 = rng.uniform(0, rows), rng.uniform(0, cols)
        # cell centres in the object's frame (u along its long axis)
        u = (cc - c0) * np.cos(phi) + (rr - r0) * np.sin(phi)
        v = -(cc - c0) * np.sin(phi) + (rr - r0) * np.cos(phi)
        if kind == "rectangle":
            inside = (np.abs(u) <= a) & (np.abs(v) <= b)
        else:
            inside = (u / a) ** 2 + (v / b) ** 2 <= 1.0
        truth |= inside
    return truth


def camera_poses(rng: np.random.Generator, shape, config: SceneConfig = SceneConfig()) -> list[CameraPose]:
    """``config.n_views`` views from the fixed left-side position, random directions."""
    rows, cols = shape
    position = (config.camera_position[0] * rows, config.camera_position[1] * cols)
    max_range = float(np.hypot(rows, cols) + abs(position[1]) + abs(position[0]))
    return [
        CameraPose(position, float(rng.uniform(-config.direction_spread, config.direction_spread)),
                   config.fov, config.n_rays, max_range)
        for _ in range(config.n_views)
    ]


def observe_with_camera(truth: np.ndarray, poses, beam: BeamModel = BeamModel()) -> OccupancyGrid:
    """An occupancy grid at the prior, updated (Eq. 2) with every view of ``truth``."""
    grid = OccupancyGrid(GridSpec(np.shape(truth)))
    for pose in poses:
        beam.observe(grid, truth, pose)
    return grid


@dataclass
class Scene:
    """A ground-truth map and the occupancy grid after the camera views."""

    truth: np.ndarray
    camera_grid: OccupancyGrid
    poses: list
    name: str = ""


def make_scene(seed, config: SceneConfig = SceneConfig(), truth: np.ndarray | None = None, name: str = "") -> Scene:
    """Scene from a seed: random objects (unless ``truth`` is given) and camera views.

    Args:
        seed: anything ``np.random.default_rng`` accepts; same seed, same scene.
        config: generator parameters.
        truth: a user map to use instead of random objects.
        name: label kept with the scene.
    """
    rng = np.random.default_rng(seed)
    if truth is None:
        truth = draw_objects(rng, config.shape, config)
    else:
        truth = np.asarray(truth, dtype=bool)
    poses = camera_poses(rng, truth.shape, config)
    return Scene(truth, observe_with_camera(truth, poses, config.beam), poses, name)


def load_maps(directory) -> list[tuple[str, np.ndarray]]:
    """Ground-truth maps from a folder: ``*.png`` (non-zero = occupied) and ``*.npy`` (bool).

    Maps may have any size and need not be square. Returns ``(file name,
    map)`` pairs sorted by file name.

    Raises:
        ScenexError: missing or empty folder, an unreadable file, a map that is
            not 2-D, has no free cell or no occupied cell (AUC needs both).
    """
    import matplotlib.image as mpimg

    folder = Path(directory)
    if not folder.is_dir():
        raise ScenexError(f"maps folder {str(folder)!r} does not exist or is not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".png", ".npy") and p.is_file())
    if not files:
        raise ScenexError(f"maps folder {str(folder)!r} holds no .png or .npy map")
    maps = []
    for path in files:
        try:
            if path.suffix.lower() == ".npy":
                arr = np.load(path, allow_pickle=False)
            else:
                arr = mpimg.imread(path)
        except Exception as exc:  # any decoder failure is the file's fault
            raise ScenexError(f"map file {str(path)!r} is unreadable ({type(exc).__name__}); "
                              "expected a PNG image or a .npy boolean array") from None
        arr = np.asarray(arr)
        if arr.ndim == 3 and path.suffix.lower() == ".png":
            # colour PNG: a pixel is occupied when any colour channel is non-zero
            arr = arr[..., :3].any(axis=2) if arr.shape[2] >= 3 else arr[..., 0]
        if arr.ndim != 2:
            raise ScenexError(f"map file {str(path)!r} must hold a 2-D array, got shape {arr.shape}")
        if arr.dtype.kind not in "biuf":
            raise ScenexError(f"map file {str(path)!r} must hold booleans or numbers, got dtype {arr.dtype}")
        truth = arr != 0
        if truth.all():
            raise ScenexError(f"map file {str(path)!r} has no free cell; a map needs free space to explore")
        if not truth.any():
            raise ScenexError(f"map file {str(path)!r} has no occupied cell; AUC needs both free and occupied cells")
        maps.append((path.name, truth))
    return maps
