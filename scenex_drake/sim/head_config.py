"""The scenario's stereo head: its pose, the fixations it visits, its cameras."""

import math
from dataclasses import dataclass, field
from typing import List

import numpy as np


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
        relook_every: during touch, look again at the last measured cell every
            this many measurements (0 = never).
        relook_after_contact: look again at the touched region after every
            contact and every block (the hand may have moved an object).
            Re-looks track the objects between views and move a displaced
            object's cells in the grid (``vision.tracking``); each costs about
            0.5-1 s simulated, during which the arm holds still.
    """

    base_position: List[float] = field(default_factory=lambda: [1.3, 0.0, 1.3])
    base_yaw: float = math.pi
    fixations: List[Fixation] = field(default_factory=lambda: [Fixation(point=[0.5, 0.0, 0.75])])
    max_fixations: int = 4
    relook_every: int = 0
    relook_after_contact: bool = False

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

    def aim(self, point) -> np.ndarray:
        """(pan, tilt) in rad looking at ``point`` (W, m), clipped to the head's joint range."""
        pt = self.pan_tilt(Fixation(point=[float(v) for v in point]))
        return np.array([np.clip(pt[0], -math.pi / 2, math.pi / 2), np.clip(pt[1], -0.5236, 1.3963)])


@dataclass
class StereoCameraConfig:
    """The stereo pair on the head: intrinsics of both cameras (identical,
    parallel optical axes) and their baseline. Named so that it does not shadow
    ``pydrake.systems.sensors.CameraConfig``, which describes one camera.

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
