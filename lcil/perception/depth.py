"""What the top camera's depth image tells a detector that colour cannot.

An RGB-D camera in the top camera's place (the simulator's depth buffer, with a depth
sensor's noise: :meth:`lcil.sim.table_top.TableTop.depth`) gives every pixel's height
above the table through the camera's calibration. Three facts follow from heights
alone, whatever the light, the table or the colours:

- a cup is open: its middle lies far below its rim (its floor is ~6 cm down), where a
  ball, an ellipsoid, a capsule, a box or a solid cylinder of a cup's colour is highest
  in its middle or flat on top: a network's "cup" that is not open is a distractor;
- a cup stands where a ring of rim-high pixels encloses an open middle: a cup the
  network calls background under a held-out light is still found, and the network is
  asked only for its colour;
- a bin's slot is taken where a rim or a solid top stands in it, not where it looks
  different from the floor (a cup in the bin's own colour, a dim bin);
- a graspable's shape, size and yaw (the shapes axis): its top face is the pixels
  within a centimetre of its highest, measured in metres in that plane with no wall to
  undo; a block's is half as long again as it is wide, a cup's is a ring round an open
  middle, a cylinder's a disc (:func:`read_graspable`); its box in the image is that
  model's, whatever part of it the colours show (:func:`model_box`).

Pure numpy / OpenCV: no simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from lcil.perception.detector import disc, pixels_per_metre
from lcil.perception.footprint import TopFace, plane_face, size_class
from lcil.scene.objects import SHAPES, SIZES

CUP_SHAPES = [SHAPES[("cup", s)] for s in SIZES]
CUP_TOP = (min(s.height for s in CUP_SHAPES), max(s.height for s in CUP_SHAPES))
# A rim's pixels: above this share of the lowest cup's height (over a bin's 4 cm walls and
# most distractors' tops), below the tallest cup's top with a sensor's noise to spare.
RIM_LOW = 0.75
RIM_MARGIN = 0.015  # metres
# Open: the middle of a cup's rim circle lies at least this far (metres) below its rim.
# A standing cup's floor lies 5.6-6.1 cm below it (less off the image's centre, where
# the inner wall hides part of the floor); a solid object's middle is its highest point
# or level with its edge (BENCHMARKS.md: 0 of 75 cups and 8 of 8 false cups on clutter).
OPENING = 0.025
MIDDLE = 0.4  # of the rim circle's radius: the disc whose median height is the middle's
RIM_DIAMETER = (0.75, 1.3)  # of the smallest and largest cup's rim: a ring this wide is a cup's
# A bin's slot is taken where pixels this high above the table (a cup stands 6 cm tall;
# a bin's floor is under 1 cm) cover this share of the disc around the slot's centre.
SLOT_OBJECT_HEIGHT = 0.025
SLOT_TAKEN = 0.3
SLOT_NEAR = 0.8  # of a slot's offset: a cup's rim centre this near its centre stands in it (the simulator's own test)


def heights(depth: np.ndarray, camera) -> np.ndarray:
    """Each pixel's height above the table (z of the base frame, metres) from a depth
    image (metres along the view axis) of ``camera`` (a :class:`lcil.sim.camera.Calibration`)."""
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (camera.height, camera.width):
        raise ValueError(f"depth image {depth.shape[0]}x{depth.shape[1]} does not match the camera's "
                         f"calibration {camera.height}x{camera.width}")
    k = camera.intrinsics
    u = (np.arange(camera.width) + 0.5 - k[0, 2]) / k[0, 0]
    v = (np.arange(camera.height) + 0.5 - k[1, 2]) / k[1, 1]
    r = camera.rotation
    # z of R @ (u d, v d, d) + position, one row of R at a time
    return camera.position[2] + depth * (r[2, 0] * u[None, :] + r[2, 1] * v[:, None] + r[2, 2])


def opening(height_map: np.ndarray, centre: tuple[float, float], radius: float) -> float:
    """How far (metres) the middle of the circle at ``centre`` (pixels, continuous) of
    ``radius`` pixels lies below its highest ring: the rim's 90th percentile height less
    the median height of the inner disc."""
    h, w = height_map.shape
    r0, r1 = max(int(centre[1] - radius), 0), min(int(centre[1] + radius) + 2, h)
    c0, c1 = max(int(centre[0] - radius), 0), min(int(centre[0] + radius) + 2, w)
    patch = height_map[r0:r1, c0:c1]
    if patch.size == 0:
        return 0.0
    rows, cols = np.mgrid[r0:r1, c0:c1]
    dist = np.hypot(cols + 0.5 - centre[0], rows + 0.5 - centre[1])
    middle = patch[dist <= max(MIDDLE * radius, 1.0)]
    ring = patch[dist <= radius]
    if middle.size == 0:
        return 0.0
    return float(np.percentile(ring, 90) - np.median(middle))


def is_open(height_map: np.ndarray, centre: tuple[float, float], radius: float) -> bool:
    """Whether the circle at ``centre`` is a cup's open top (see :func:`opening`)."""
    return opening(height_map, centre, radius) >= OPENING


@dataclass(frozen=True)
class Rim:
    """A cup found in the height map: its rim circle and every pixel of its silhouette."""

    centre: tuple[float, float]  # pixels, continuous
    radius: float  # pixels
    pixels: np.ndarray  # (N, 2) column, row indices: the rim, what it encloses, the walls below it


def cup_rims(height_map: np.ndarray, camera) -> list[Rim]:
    """Every open ring of a cup's width and height: cups, found by their shape alone."""
    rim_px = pixels_per_metre(camera, CUP_TOP[1])
    low, high = RIM_LOW * CUP_TOP[0], CUP_TOP[1] + RIM_MARGIN
    band = ((height_map > low) & (height_map < high)).astype(np.uint8)
    band = cv2.morphologyEx(band, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    widths = [2 * s.radius * rim_px for s in CUP_SHAPES]
    lo, hi = RIM_DIAMETER[0] * min(widths), RIM_DIAMETER[1] * max(widths)
    contours, _ = cv2.findContours(band, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    raised = (height_map > SLOT_OBJECT_HEIGHT / 2).astype(np.uint8)
    rims = []
    for contour in contours:
        (cx, cy), radius = cv2.minEnclosingCircle(contour)
        if not lo <= 2 * radius <= hi:
            continue
        filled = np.zeros_like(band)
        cv2.drawContours(filled, [contour], -1, 1, thickness=cv2.FILLED)
        if filled.sum() < 0.6 * math.pi * radius ** 2:  # an arc or a bar, no ring
            continue
        centre = (float(cx), float(cy))
        if not is_open(height_map, centre, radius):
            continue
        # The silhouette: what stands within a little more than the rim's circle (a cup's
        # outer wall shows below the rim off the image's centre).
        around = np.zeros_like(band)
        cv2.circle(around, (int(round(cx)), int(round(cy))), int(math.ceil(1.3 * radius)), 1, thickness=-1)
        silhouette = (around & raised) | filled
        points = cv2.findNonZero(silhouette)
        rims.append(Rim(centre, float(radius), points.reshape(-1, 2)))
    return rims


def slot_taken(height_map: np.ndarray, point: np.ndarray, radius: int, rims: list[Rim], camera, pitch: float) -> bool:
    """Whether something stands in the slot at ``point`` (pixels, continuous, at table
    level): an open rim's centre, taken to the table plane at a cup's height, lies within
    :data:`SLOT_NEAR` of the slot's ``pitch`` (its offset from the bin's centre, metres)
    from it (a cup: its open middle reads as low as the floor), or heights over
    :data:`SLOT_OBJECT_HEIGHT` cover :data:`SLOT_TAKEN` of the disc of ``radius`` pixels
    around it (a solid object)."""
    patch = disc(height_map, point, radius)
    if patch.size == 0 or float((patch > SLOT_OBJECT_HEIGHT).mean()) >= SLOT_TAKEN:
        return True
    if not rims:
        return False
    slot = camera.to_table(np.asarray(point, dtype=float)[None], 0.0)[0, :2]
    centres = camera.to_table(np.array([r.centre for r in rims]), CUP_TOP[1])[:, :2]
    return bool(np.min(np.hypot(*(centres - slot).T)) < SLOT_NEAR * pitch)


# A graspable's top face: the pixels from this far below its top (metres; the sensor's
# noise is 4 mm at the table: 2 sigma; a wall's top 8 mm seen from above is up to 3 mm
# wide at the image's edge, which a deeper band would add to the face) to a little
# above it (3 sigma).
TOP_BAND = 0.008
TOP_BAND_ABOVE = 0.012
# Its top lies this high (metres): every graspable stands 6-6.5 cm tall; a bin's wall 4 cm.
GRASPABLE_TOP = (0.05, 0.075)
ROUND_ASPECT = 1.2  # a top face longer than this over its width is a block's (blocks: 1.5-1.6)
# Each side of the face within this of its type's size (metres): farther, it is no one
# graspable (two touching, a cup lying down) and nothing is read.
SIDE_TOLERANCE = 0.008
# Flat: a solid graspable's top is level, a ball's cap falls away from its middle (a
# 6 cm ball's top centimetre is as wide as a cylinder's top): the middle half of the
# face lying this much (metres) above its outer quarter is a dome, no graspable.
DOME = 0.004
# The widest any graspable's top face reaches (metres): the largest block's diagonal.
LARGEST_TOP = max(2 * SHAPES[(t, s)].radius for t in ("cup", "cylinder", "block") for s in SIZES)


def read_graspable(height_map: np.ndarray, pixels: np.ndarray, rims: list[Rim], camera) -> tuple[str, str, TopFace] | None:
    """(type, size class, top face) of the graspable that the pixels ((N, 2) column, row
    indices; a network's outline of it, a few pixels off) cover, from the height map
    alone: its top face is the largest patch of pixels near the outline's highest
    (:data:`TOP_BAND`) that touches the outline; it is a cup where one of ``rims`` (open
    rings, :func:`cup_rims`) lies inside, else a block or a cylinder by the face's
    aspect. None where no top at a graspable's height is there or its face fits no size."""
    pixels = np.asarray(pixels).reshape(-1, 2)
    h, w = height_map.shape
    # The window reaches a whole top face beyond the outline's bounds: a network's outline
    # under a held-out light covers part of one (a window 6 pixels round half a
    # cylinder's top cut it to a block's).
    pad = math.ceil(2 * LARGEST_TOP * pixels_per_metre(camera, GRASPABLE_TOP[1])) + 2
    c0, r0 = max(int(pixels[:, 0].min()) - pad, 0), max(int(pixels[:, 1].min()) - pad, 0)
    c1, r1 = min(int(pixels[:, 0].max()) + pad + 1, w), min(int(pixels[:, 1].max()) + pad + 1, h)
    window = height_map[r0:r1, c0:c1]
    outline = np.zeros(window.shape, np.uint8)
    outline[pixels[:, 1] - r0, pixels[:, 0] - c0] = 1
    outline = cv2.dilate(outline, np.ones((5, 5), np.uint8)).astype(bool)
    raised = window[outline & (window > GRASPABLE_TOP[0] - TOP_BAND_ABOVE)]
    if raised.size == 0:
        return None
    # Its top: the median of its highest pixels (a high percentile alone sits a sigma of
    # the sensor's noise above the face).
    high = float(np.percentile(raised, 90))
    top = float(np.median(raised[raised >= high - TOP_BAND_ABOVE]))
    if not GRASPABLE_TOP[0] <= top <= GRASPABLE_TOP[1]:
        return None
    band = ((window > top - TOP_BAND) & (window < top + TOP_BAND_ABOVE)).astype(np.uint8)
    # A cup's rim is a ring a pixel or two wide that the noise breaks: close it.
    band = cv2.morphologyEx(band, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n, labels = cv2.connectedComponents(band, connectivity=8)
    if n < 2:
        return None
    overlap = np.bincount(labels[outline], minlength=n)
    overlap[0] = 0
    patch = labels == int(overlap.argmax())
    rows, cols = np.nonzero(patch)
    face = plane_face(np.stack([cols + c0, rows + r0], axis=1), camera, top)
    if face is None or face.short <= 0:
        return None
    inside = [r for r in rims if c0 + cols.min() <= r.centre[0] <= c0 + cols.max() + 1
              and r0 + rows.min() <= r.centre[1] <= r0 + rows.max() + 1]
    if not inside and dome(window[patch], cols, rows) > DOME:
        return None
    kind = "cup" if inside else "block" if face.long > ROUND_ASPECT * face.short else "cylinder"
    size = size_class(kind, face)
    shape = SHAPES[(kind, size)]
    if abs(face.long - 2 * max(shape.half_x, shape.half_y)) > SIDE_TOLERANCE or abs(face.short - shape.width) > SIDE_TOLERANCE:
        return None
    return kind, size, face


def model_box(kind: str, size: str, face: TopFace, camera) -> tuple[float, float, float, float]:
    """The image box ([0, 1], x right, y down) of a ``kind`` of ``size`` standing on the
    table under its top ``face``: the type's outline turned to the face's yaw, set at its
    centre and projected through ``camera``, as the simulator draws an object's box. The
    network's outline of a solid under a held-out light covers only part of it; the face
    the heights give is all of its top, so the box is the whole object's."""
    c, s = math.cos(face.yaw), math.sin(face.yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    points = SHAPES[(kind, size)].outline() @ turn.T + np.array([face.centre[0], face.centre[1], 0.0])
    scale = np.array([camera.width, camera.height], dtype=float)
    uv = camera.project(points) / scale
    lo, hi = np.clip(uv.min(axis=0), 0.0, 1.0), np.clip(uv.max(axis=0), 0.0, 1.0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def dome(values: np.ndarray, cols: np.ndarray, rows: np.ndarray) -> float:
    """How far (metres) a face's middle half lies above its outer quarter: the median
    height of its pixels (``values`` at ``cols``, ``rows``) nearer its centre than half
    its reach, less the median of those beyond three quarters of it."""
    reach = np.hypot(cols - cols.mean(), rows - rows.mean())
    middle, outer = values[reach <= 0.5 * reach.max()], values[reach >= 0.75 * reach.max()]
    if middle.size == 0 or outer.size == 0:
        return 0.0
    return float(np.median(middle) - np.median(outer))
