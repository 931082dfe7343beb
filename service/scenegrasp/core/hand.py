"""Franka Hand geometry, shared by the MuJoCo model and the analytic collision checks.

All boxes are in the grasp (TCP) frame (docs/conventions.md): origin between the finger pads, z the
approach direction, y the closing axis. Dimensions follow the Franka Hand data sheet and
drawings (80 mm maximum stroke, about 204 mm wide, 63 mm deep; TCP 103.4 mm below the flange):
the pads are 18 mm wide and run 36 mm up the finger from its tip.
"""

from __future__ import annotations

import numpy as np

from scenegrasp_client.franka import LIFT, MAX_OPENING, STANDOFF  # noqa: F401  (their one home, shared with the robot side)

FINGER_LENGTH = 0.054  # m, from fingertip to palm
FINGERTIP_BEYOND_TCP = 0.009  # m, fingertips lie this far past the TCP along the approach
FINGER_THICKNESS = 0.018  # m, along y (closing axis)
FINGER_WIDTH = 0.020  # m, along x
PAD_LENGTH = 0.036  # m, along z
PALM_SIZE = (0.063, 0.204, 0.066)  # m, (x, y, z) extents
FLANGE_RADIUS, FLANGE_LENGTH = 0.045, 0.12  # m, wrist and last link, as a cylinder behind the palm
FINGER_FORCE = 35.0  # N per finger, half of the hand's 70 N continuous grasping force
MASS = 0.73  # kg, hand without fingers

PALM_BOTTOM_Z = FINGERTIP_BEYOND_TCP - FINGER_LENGTH  # z of the palm face the fingers stand on


def finger_box(side: int, opening: float) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half-sizes (3,)) of the finger on ``side`` (+1 or -1 along y) at jaw ``opening`` m."""
    centre = np.array([0.0, side * (opening / 2 + FINGER_THICKNESS / 2), FINGERTIP_BEYOND_TCP - FINGER_LENGTH / 2])
    return centre, np.array([FINGER_WIDTH / 2, FINGER_THICKNESS / 2, FINGER_LENGTH / 2])


def palm_box() -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), half-sizes (3,)) of the palm."""
    half = np.array(PALM_SIZE) / 2
    return np.array([0.0, 0.0, PALM_BOTTOM_Z - half[2]]), half


def flange_cylinder() -> tuple[np.ndarray, float, float]:
    """(centre (3,), radius, half-length) of the wrist cylinder behind the palm, axis along z."""
    z = PALM_BOTTOM_Z - PALM_SIZE[2] - FLANGE_LENGTH / 2
    return np.array([0.0, 0.0, z]), FLANGE_RADIUS, FLANGE_LENGTH / 2


def hand_boxes(opening: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every box of the hand (palm, two fingers) at jaw ``opening``, for collision checking."""
    return [palm_box(), finger_box(+1, opening), finger_box(-1, opening)]
