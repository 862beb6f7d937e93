"""The top camera's calibration as the simulator defines it: intrinsics and pose.

Read from the arena's MJCF (the camera every scene renders from), in the conventions
outside tools expect: a pinhole model in pixels, and the pose in the robot's base
frame (the Panda's base sits at the world origin: x forward, y left, z up, metres)
with OpenCV's camera axes (x right, y down, z along the view). MuJoCo's camera axes
are x right, y up, looking along -z; the rotation below turns one into the other.
"""

from __future__ import annotations

import functools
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

    def to_table(self, pixels: np.ndarray, height: float = 0.0) -> np.ndarray:
        """(column, row) pixels (N, 2) -> base-frame points (N, 3) on the plane z = ``height``."""
        pixels = np.atleast_2d(np.asarray(pixels, dtype=float))
        rays = np.column_stack([pixels, np.ones(len(pixels))]) @ np.linalg.inv(self.intrinsics).T @ self.rotation.T
        t = (height - self.position[2]) / rays[:, 2]
        return self.position + rays * t[:, None]

    @property
    def nadir(self) -> np.ndarray:
        """The table point straight below the camera, (x, y, 0) in the base frame."""
        return np.array([self.position[0], self.position[1], 0.0])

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


@functools.lru_cache(maxsize=1)
def _arena_camera() -> tuple[np.ndarray, np.ndarray, float]:
    element = ET.parse(ARENA).getroot().find(f".//camera[@name='{CAMERA_NAME}']")
    if element is None:
        raise ValueError(f"{ARENA} has no camera named {CAMERA_NAME!r}")
    position = np.array([float(v) for v in element.get("pos").split()])
    xyaxes = np.array([float(v) for v in element.get("xyaxes").split()])
    return position, mujoco_axes(xyaxes), float(element.get("fovy"))


def mujoco_axes(xyaxes) -> np.ndarray:
    """A camera's MuJoCo axes (columns x, y, z) from its MJCF ``xyaxes``."""
    x_axis, y_axis = np.array(xyaxes, dtype=float).reshape(2, 3)
    x_axis = x_axis / np.linalg.norm(x_axis)
    y_axis = y_axis - x_axis * (x_axis @ y_axis)  # as MuJoCo does: y made orthogonal to x
    y_axis = y_axis / np.linalg.norm(y_axis)
    return np.stack([x_axis, y_axis, np.cross(x_axis, y_axis)], axis=1)


def opencv_calibration(width: int, height: int, fovy_deg: float, position, xyaxes) -> Calibration:
    """The calibration of an MJCF camera at ``position`` with ``xyaxes`` (in its parent's frame)."""
    return Calibration(width, height, float(fovy_deg), np.asarray(position, dtype=float), mujoco_axes(xyaxes) @ _MUJOCO_TO_OPENCV)


def nominal_pose() -> tuple[np.ndarray, np.ndarray]:
    """The top camera's position and MuJoCo axes (columns x, y, z) as the arena defines them."""
    position, axes, _ = _arena_camera()
    return position.copy(), axes.copy()


def _rotation(axis: int, degrees: float) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    i, j = [k for k in range(3) if k != axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def camera_pose(jitter=None) -> tuple[np.ndarray, np.ndarray]:
    """Position and MuJoCo axes of the top camera, moved by ``jitter``
    (:class:`lcil.scene.world.CameraJitter`; None: the nominal pose). The rotations
    turn the camera about its own axes: pitch about x (the image's rows), roll
    about y (its columns), yaw about the view axis."""
    position, axes = nominal_pose()
    if jitter is None:
        return position, axes
    turn = _rotation(0, jitter.pitch_deg) @ _rotation(1, jitter.roll_deg) @ _rotation(2, jitter.yaw_deg)
    return position + np.array([jitter.dx, jitter.dy, jitter.dz]), axes @ turn


def top_camera(height: int, width: int, jitter=None) -> Calibration:
    """The calibration of the top camera rendering ``height`` x ``width`` images,
    at its nominal pose or moved by ``jitter`` (a scene world's camera)."""
    position, mujoco_axes = camera_pose(jitter)
    return Calibration(width, height, _arena_camera()[2], position, mujoco_axes @ _MUJOCO_TO_OPENCV)


def scene_camera(height: int, width: int, world=None) -> Calibration:
    """The top camera of a scene whose look is ``world`` (None: the thesis world)."""
    return top_camera(height, width, None if world is None else world.camera)
