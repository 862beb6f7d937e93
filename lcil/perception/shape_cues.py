"""What a graspable is, read off its outline and its shading in the hue detector's image.

Under the thesis world's single light the shapes axis's objects differ in two ways a
top-down camera sees. A block's top face is a rectangle half as long again as it is
wide, a cup's and a cylinder's a circle (:mod:`lcil.perception.footprint` measures it
in metres, whatever the perspective). A cup is open: looking into it, the camera sees
part of its inner wall, a shade darker than the lit rim and floor, *inside* the rim's
circle; a solid cylinder's darker side wall lies outside its top face. Measured on the
simulator's own masks (2026-12-18) of 275 round objects in 150 evaluation scenes and
16 placed at and next to the point below the camera (where a cup's inner wall is seen
edge-on, as a ring just inside the rim): every cup showed 11 or more such pixels more
than a pixel inside its rim at 240x320, no cylinder one; of 425 objects in 200 scenes,
top faces measured 1.00-1.07 long over short for round objects, 1.34-1.62 for blocks.

Pure numpy / OpenCV: no simulator.
"""

from __future__ import annotations

import numpy as np

from lcil.perception.footprint import TopFace, size_class, top_face, top_height
from lcil.scene.objects import SHAPES

ROUND_ASPECT = 1.2  # a top face longer than this over its width is a block's
WALL_SHADE = 0.8  # darker than this share of the object's lit top: a wall, seen from above
MIN_INNER_WALL = 4  # inner-wall pixels that make a round object a cup (cups show 11 or more)
# Each side of the top face within this of its type's size (measured: within 4 mm):
# farther, the outline is no one graspable (a strip of a bin's wall, two objects of one
# colour touching, a cup lying on its side) and nothing is read.
SIDE_TOLERANCE = 0.008
# The cues hold at 240x320 (a pixel 2.4 mm across at a graspable's top); the inner wall a
# cup shows straight below the camera is a ring about 1 mm wide, which coarser images
# lose (at 120x160 such cups read as cylinders), so coarser ones are refused.
MAX_PIXEL = 0.0026


def read_graspable(pixels: np.ndarray, values: np.ndarray, camera) -> tuple[str, str, TopFace] | None:
    """(type, size class, top face) of the graspable whose outline covers ``pixels``
    ((N, 2) column, row indices) with HSV values ``values`` ((N,)), seen by ``camera``
    (a :class:`lcil.sim.camera.Calibration`); None where no top face can be measured or
    it fits no graspable's size (:data:`SIDE_TOLERANCE`)."""
    pixels = np.asarray(pixels).reshape(-1, 2)
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(pixels) != len(values):
        raise ValueError(f"{len(pixels)} pixels but {len(values)} values")
    height = top_height("cup")  # every graspable type's (they share 6-6.5 cm)
    face = top_face(pixels, camera, height)
    if face is None or face.short <= 0:
        return None
    if face.long > ROUND_ASPECT * face.short:
        kind = "block"
    else:
        kind = "cup" if inner_wall_pixels(pixels, values, face, camera, height) >= MIN_INNER_WALL else "cylinder"
    if top_height(kind) != height:  # measured in another plane: measure again in its own
        face = top_face(pixels, camera, top_height(kind)) or face
    size = size_class(kind, face)
    shape = SHAPES[(kind, size)]
    if abs(face.long - 2 * max(shape.half_x, shape.half_y)) > SIDE_TOLERANCE or abs(face.short - shape.width) > SIDE_TOLERANCE:
        return None
    return kind, size, face


def resolution_problem(camera) -> str | None:
    """Why images from ``camera`` are too coarse for the shape cues (None: fine enough)."""
    size = pixel_size(camera)
    if size <= MAX_PIXEL:
        return None
    return (f"a pixel spans {size * 1000:.1f} mm at an object's top, the shape cues need "
            f"{MAX_PIXEL * 1000:.1f} mm or less (240x320 or larger)")


def pixel_size(camera, height: float = top_height("cup")) -> float:
    """How wide one of ``camera``'s pixels is at ``height`` above the table, metres."""
    return (camera.position[2] - height) / camera.focal


def inner_wall_pixels(pixels: np.ndarray, values: np.ndarray, face: TopFace, camera, height: float) -> int:
    """How many of the outline's shaded pixels lie inside its top face's circle."""
    lit = float(np.percentile(values, 90))
    shaded = pixels[values < WALL_SHADE * lit].astype(np.float64)
    if not len(shaded):
        return 0
    on_top = camera.to_table(shaded + 0.5, height)[:, :2]  # pixel centres, in the top face's plane
    reach = np.hypot(on_top[:, 0] - face.centre[0], on_top[:, 1] - face.centre[1])
    # Inside the rim by a pixel: a cup's inner wall lies just inside it where the camera
    # looks straight in, a cylinder's side wall never does.
    return int((reach < face.short / 2 - pixel_size(camera, height)).sum())
