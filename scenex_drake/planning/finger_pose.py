"""The exploring finger's orientation: pointing straight down, the pads facing a yaw."""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RotationMatrix


def finger_down_rotation(yaw: float) -> RotationMatrix:
    """R_WF of the fingertip frame F (+z out of the tip, +x = pad normal) with
    the finger pointing straight down (F's z = -W's z) and the pads facing the
    horizontal direction ``yaw`` (F's x = [cos yaw, sin yaw, 0])."""
    c, s = math.cos(yaw), math.sin(yaw)
    # columns: x_F, y_F = z_F x x_F, z_F
    return RotationMatrix(np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]]))


def rotation_error(R_a: RotationMatrix, R_b: RotationMatrix) -> float:
    """Angle (rad) of the rotation taking ``R_a`` to ``R_b``."""
    return float(R_a.InvertAndCompose(R_b).ToAngleAxis().angle())


def pointing_error(R_WF: RotationMatrix) -> float:
    """Angle (rad) between the finger axis (F's +z) and straight down."""
    z = R_WF.matrix()[:, 2]
    return float(math.acos(np.clip(-z[2], -1.0, 1.0)))
