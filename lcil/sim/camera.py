"""The top camera's calibration as the simulator defines it: intrinsics and pose.

Read from the arena's MJCF (the camera every scene renders from), in the conventions
outside tools expect: a pinhole model in pixels, and the pose in the robot's base
frame (the Panda's base sits at the world origin: x forward, y left, z up, metres)
with OpenCV's camera axes (x right, y down, z along the view). MuJoCo's camera axes
are x right, y up, looking along -z; the rotation below turns one into the other.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ARENA = Path(__file__).with_name("arena.xml")
CAMERA_NAME = "top"
_MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Calibration:
    width: int
    height: int
    fovy_deg: float
    position: np.ndarray  # (3,) camera centre in the base frame, metres
    rotation: np.ndarray  # (3, 3) columns: the OpenCV camera axes in the base frame

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels: MuJoCo's fovy is vertical)."""
        return 0.5 * self.height / math.tan(math.radians(self.fovy_deg) / 2)

    @property
    def intrinsics(self) -> np.ndarray:
        """K: pixel = K @ (x / z, y / z, 1) for a point in the camera frame."""
        f = self.focal
        return np.array([[f, 0.0, self.width / 2], [0.0, f, self.height / 2], [0.0, 0.0, 1.0]])

    def project(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) -> (column, row) pixels (N, 2)."""
        cam = (np.asarray(points, dtype=float) - self.position) @ self.rotation
        uv = cam @ self.intrinsics.T
        return uv[:, :2] / uv[:, 2:3]

    def to_dict(self) -> dict:
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = self.rotation, self.position
        return {
            "width": self.width,
            "height": self.height,
            "fovy_deg": self.fovy_deg,
            "intrinsics": np.round(self.intrinsics, 6).tolist(),
            "distortion": [0.0, 0.0, 0.0, 0.0, 0.0],
            "base_from_camera": np.round(pose, 9).tolist(),
        }


def top_camera(height: int, width: int) -> Calibration:
    """The calibration of the top camera rendering ``height`` x ``width`` images."""
    element = ET.parse(ARENA).getroot().find(f".//camera[@name='{CAMERA_NAME}']")
    if element is None:
        raise ValueError(f"{ARENA} has no camera named {CAMERA_NAME!r}")
    position = np.array([float(v) for v in element.get("pos").split()])
    x_axis, y_axis = np.array([float(v) for v in element.get("xyaxes").split()]).reshape(2, 3)
    x_axis /= np.linalg.norm(x_axis)
    y_axis -= x_axis * (x_axis @ y_axis)  # as MuJoCo does: y made orthogonal to x
    y_axis /= np.linalg.norm(y_axis)
    mujoco_axes = np.stack([x_axis, y_axis, np.cross(x_axis, y_axis)], axis=1)
    return Calibration(width, height, float(element.get("fovy")), position, mujoco_axes @ _MUJOCO_TO_OPENCV)
