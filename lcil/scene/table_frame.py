"""The object table's frame: the image of the top camera at its nominal pose.

A world may move the camera (the ``camera`` axis), and a policy that reads boxes in
the image it is given would reach for where a cup would be under the camera it was
trained with. So the table is not in the image's coordinates but in the nominal
camera's: every source of a table (the recorder's ground truth, a detector) takes
what the actual camera saw to the table plane through that camera's calibration and
projects it with the nominal one. Under the nominal camera (the thesis world) the two
frames are one and nothing is converted.

A detection's box is a 2-D outline of a 3-D object, so its corners are taken through
the plane at half the object's height (the box's near and far edges come from its top
and its foot); a bin's action point, a slot on the table, goes through the table's
plane itself, exactly. Calibrations are :class:`lcil.sim.camera.Calibration`-like:
``width``, ``height``, ``position``, ``rotation``, ``project``, ``to_table``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lcil.scene.objects import BIN_WALL_HEIGHT, CUP_HEIGHT, GRASPABLE_TYPES, SHAPES, SIZES, decode_class

# The plane a box's corners are taken through, by object type (metres above the table):
# half the thesis cup's height, half a bin's walls; the shapes axis's blocks and
# cylinders at half their two sizes' mean height (6 and 6.5 cm).
BOX_PLANE = {
    **{t: sum(SHAPES[(t, s)].height for s in SIZES) / (2 * len(SIZES)) for t in GRASPABLE_TYPES},
    "cup": CUP_HEIGHT / 2,
    "bin": BIN_WALL_HEIGHT / 2,
}


def same_camera(a, b) -> bool:
    """Whether two calibrations see the same image (same size, pose within a micrometre)."""
    return (
        (a.width, a.height) == (b.width, b.height)
        and np.allclose(a.position, b.position, rtol=0.0, atol=1e-6)
        and np.allclose(a.rotation, b.rotation, rtol=0.0, atol=1e-6)
    )


def move_points(points: np.ndarray, height: float, source, target) -> np.ndarray:
    """Normalised image points (N, 2) of ``source`` at ``height`` above the table ->
    where ``target`` sees the same table-frame points, normalised."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    src = np.array([source.width, source.height], dtype=float)
    dst = np.array([target.width, target.height], dtype=float)
    return target.project(source.to_table(points * src, height)) / dst


def move_box(bbox: Sequence[float], obj_type: str, source, target) -> tuple[float, float, float, float]:
    """A normalised box of ``source``'s image -> the box around its corners as ``target``
    sees them (through the object type's :data:`BOX_PLANE`), clipped to the image."""
    x1, y1, x2, y2 = (float(v) for v in bbox)
    corners = move_points([(x1, y1), (x2, y1), (x2, y2), (x1, y2)], BOX_PLANE[obj_type], source, target)
    lo, hi = np.clip(corners.min(axis=0), 0.0, 1.0), np.clip(corners.max(axis=0), 0.0, 1.0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def move_object(bbox: Sequence[float], point: Sequence[float], obj_type: str, source, target):
    """An object's box and action point in ``source``'s image -> in ``target``'s: the box
    as :func:`move_box`, a cup's point its new box's centre, a bin's point (a slot on the
    table) through the table's plane."""
    box = move_box(bbox, obj_type, source, target)
    if obj_type in GRASPABLE_TYPES:
        return box, ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)
    return box, tuple(float(v) for v in move_points([point], 0.0, source, target)[0])


def move_table(table: np.ndarray, source, target) -> np.ndarray:
    """An object table (SLOTS, SLOT_FEATURES) in ``source``'s image -> in ``target``'s,
    each row's box and point as :func:`move_object` (size and yaw are the table's own).
    Empty slots stay empty."""
    out = np.asarray(table, dtype=np.float32).copy()
    if same_camera(source, target):
        return out
    for row in out:
        decoded = decode_class(row[0])
        if decoded is not None:
            box, point = move_object(row[1:5], row[5:7], decoded[0], source, target)
            row[1:5], row[5:7] = box, point
    return out
