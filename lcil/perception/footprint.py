"""An object's top face on the table, from its outline in the image: its size class and yaw.

A camera above the table sees an object ``h`` tall as its top face plus the side walls
that face the camera. Taken through the camera's calibration to the plane ``z = h``,
the top face lands where it is, and a wall's foot lands ``(nadir - foot) * h / H``
nearer the point below the camera (``H``: the camera's height). So the outline in that
plane is the top face T swept along ``v = (nadir - centre) * h / H``, and for a convex
T the sweep undoes exactly: ``T = S ∩ (S - v)``. Measured there, a round object's top
is its diameter and a block's its two sides, whatever the perspective, so the size
class and a block's yaw come from metres, not from pixel counts.

Pure numpy / OpenCV: no simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from lcil.scene.objects import SHAPES, SIZES

MM = 1000.0  # OpenCV's polygon routines run in millimetres (metres are too small for its tolerances)


@dataclass(frozen=True)
class TopFace:
    centre: tuple[float, float]  # base frame, metres
    long: float  # the longer side of its minimum-area rectangle, metres
    short: float
    yaw: float  # the long side's direction in the base frame, radians in [-pi/2, pi/2)


def top_face(pixels: np.ndarray, camera, height: float) -> TopFace | None:
    """The top face of an object ``height`` tall whose outline covers ``pixels`` ((N, 2)
    column, row indices) in ``camera``'s image (a :class:`lcil.sim.camera.Calibration`);
    None for an outline too small to measure."""
    pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
    if len(pixels) < 3:
        return None
    hull = cv2.convexHull(_pixel_corners(pixels))
    points = camera.to_table(hull.reshape(-1, 2), height)[:, :2] * MM
    outline = cv2.convexHull(points.astype(np.float32))
    centre = points.mean(axis=0)
    sweep = (camera.nadir[:2] * MM - centre) * height / camera.position[2]
    area, face = cv2.intersectConvexConvex(outline, (outline.reshape(-1, 2) - sweep).astype(np.float32).reshape(-1, 1, 2))
    if area <= 0 or face is None or len(face) < 3:
        return None
    return _rectangle(face)


def plane_face(pixels: np.ndarray, camera, height: float) -> TopFace | None:
    """The face of the pixels ((N, 2) column, row indices) that all lie in the plane
    ``z = height`` (a top face picked out by its height in a depth image, so no walls to
    undo): the rectangle around the pixels' centres. Whole pixels would add a pixel's
    width (2.4 mm at 240x320; measured 2-3 mm over every type's true sides), and the
    top of the walls seen beside the face, in its band of heights, adds as much again."""
    pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
    if len(pixels) < 3:
        return None
    hull = cv2.convexHull((pixels + 0.5).astype(np.float32))
    points = camera.to_table(hull.reshape(-1, 2), height)[:, :2] * MM
    if cv2.contourArea(points.astype(np.float32)) <= 0:
        return None
    return _rectangle(points)


def _pixel_corners(pixels: np.ndarray) -> np.ndarray:
    """The four corners of every pixel ((N, 2) column, row indices), float32 for OpenCV."""
    return (pixels[:, None, :] + np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=float)[None]).reshape(-1, 2).astype(np.float32)


def _rectangle(points_mm: np.ndarray) -> TopFace:
    """The minimum-area rectangle of a polygon (millimetres) as a :class:`TopFace`."""
    rect = cv2.minAreaRect(np.asarray(points_mm, dtype=np.float32).reshape(-1, 1, 2))
    (cx, cy), (w, h), _ = rect
    box = cv2.boxPoints(rect)
    edges = [box[1] - box[0], box[2] - box[1]]
    along = max(edges, key=lambda e: float(np.hypot(*e)))
    yaw = math.remainder(math.atan2(float(along[1]), float(along[0])), math.pi)
    return TopFace((float(cx / MM), float(cy / MM)), max(w, h) / MM, min(w, h) / MM, yaw)


def top_height(obj_type: str) -> float:
    """The plane an object's top face is measured in: its type's height (a bin's walls),
    midway between its two sizes (they differ by 5 mm at most)."""
    return float(np.mean([SHAPES[(obj_type, s)].height for s in SIZES]))


def size_class(obj_type: str, face: TopFace) -> str:
    """The size of ``obj_type`` whose top face is nearest ``face``'s sides."""
    def error(size: str) -> float:
        s = SHAPES[(obj_type, size)]
        return abs(face.long - 2 * max(s.half_x, s.half_y)) + abs(face.short - s.width)

    return min(SIZES, key=error)
