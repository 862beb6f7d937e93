"""Cups and bins from the top-down RGB image (thesis 3.2.1), by colour and shape.

No pre-trained detector can be downloaded here, and the scene's objects are
flat-coloured, so lcil segments by hue: pixels saturated enough to be an object
(the table and the arm are grey) get the palette colour whose hue band they fall
in; connected components of one colour are objects; their size tells a cup
(~5 cm across) from a bin (~16 cm). Where the world holds the shapes axis, each
graspable's outline and shading also tell a cup from a cylinder or a block, and its
size class (:mod:`lcil.perception.shape_cues`). A cup standing inside a bin is part of the
bin's contents, not a free object: it is left out of the object table, as the
recorder's ground truth leaves it out (a cup of the bin's own colour merges into
the bin and could not be told apart anyway).

Pure numpy / OpenCV: no simulator. Pixels become metres through the camera's
calibration (:class:`lcil.sim.camera.Calibration`, the scene's camera), never constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from lcil.scene.object_table import SLOTS, build_table
from lcil.perception.footprint import size_class, top_face
from lcil.perception.shape_cues import read_graspable, resolution_problem
from lcil.scene.objects import BIN_OUTER_HALF, BIN_WALL_HEIGHT, COLOR_NAMES, CUP_HEIGHT, CUP_RADIUS, DEFAULT_SIZE, SHAPES, Coloured, grasp_turns
from lcil.scene.robot import grasp_turn
from lcil.scene.table_frame import move_object, move_points, same_camera

# OpenCV hue (0-180) bands around the palette's rendered hues (measured: red 0,
# orange 18, yellow 30, green 66, blue 113, purple 139); boundaries half-way.
HUE_BANDS: dict[str, tuple[tuple[int, int], ...]] = {
    "red": ((0, 9), (160, 180)),
    "orange": ((9, 24),),
    "yellow": ((24, 45),),
    "green": ((45, 90),),
    "blue": ((90, 126),),
    "purple": ((126, 160),),
}
MIN_SATURATION = 100  # the table and the arm stay below 25
MIN_VALUE = 40

class DetectorInputError(ValueError):
    """The image is not an RGB frame the detector can read."""


@dataclass(frozen=True)
class Detection(Coloured):
    type: str  # "cup" | "bin" (| "block" | "cylinder": the shapes axis, a detector that knows them)
    color: str
    bbox: tuple[float, float, float, float]  # x1, y1, x2, y2 in [0, 1] (x right, y down)
    pixels: int
    point: tuple[float, float] = (0.0, 0.0)  # action point in [0, 1]: cup centre, bin's next free slot
    # The size class and (a block's) yaw in the base frame, radians mod pi, and its top
    # face's centre there (metres), where the detector measures them
    # (:mod:`lcil.perception.footprint`); None where it does not.
    size: str | None = None
    yaw: float | None = None
    xy: tuple[float, float] | None = None
    # A bin's free slots as read, in [0, 1], nearest the robot's base first (``point`` is
    # the first, or the bin's centre when none is free): the next one to go to where the
    # runner knows it filled the first (:meth:`lcil.control.world.SimWorld.look`).
    free_slots: tuple[tuple[float, float], ...] = ()


def pixels_per_metre(calibration, at_height: float = 0.0) -> float:
    """Image scale for points ``at_height`` above the table, seen by a camera looking
    (nearly) straight down: its focal length over its height above them."""
    return calibration.focal / (calibration.position[2] - at_height)


class CalibratedDetector:
    """What every detector shares: the camera its images come from, and the object table."""

    calibration = None  # lcil.sim.camera.Calibration; None: the arena's top camera at its nominal pose

    # Whether :meth:`detect` reads the camera's depth image when it is given one (the hue
    # detector, the thesis's, reads colour alone).
    uses_depth = False

    def detect(self, image: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        raise NotImplementedError

    def _camera(self, height: int, width: int):
        if self.calibration is None:
            return _nominal_camera(height, width)
        if (self.calibration.height, self.calibration.width) != (height, width):
            raise DetectorInputError(
                f"image {height}x{width} does not match the camera's calibration "
                f"{self.calibration.height}x{self.calibration.width}"
            )
        return self.calibration

    def in_table_frame(self, detections: list[Detection], height: int, width: int) -> list[Detection]:
        """``detections`` of a ``height`` x ``width`` image with their boxes and points in
        the object table's frame, the nominal top camera's image
        (:mod:`lcil.scene.table_frame`): unchanged under the nominal camera."""
        seen_by, nominal = self._camera(height, width), _nominal_camera(height, width)
        if same_camera(seen_by, nominal):
            return list(detections)
        return [in_frame(d, seen_by, nominal) for d in detections]

    def table_detections(self, image: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        """:meth:`detect`'s objects in the table's frame (:meth:`in_table_frame`)."""
        return self.in_table_frame(self.detect(image, depth), *image.shape[:2])

    def object_table(self, image: np.ndarray, depth: np.ndarray | None = None) -> tuple[np.ndarray, list[Detection]]:
        """The object table (SLOTS, SLOT_FEATURES) and the detections in slot order, both
        in the table's frame (:meth:`in_table_frame`)."""
        detections = self.table_detections(image, depth)[:SLOTS]
        table, order = table_of(detections)
        return table, [detections[i] for i in order]


def table_of(detections: list[Detection]) -> tuple[np.ndarray, list[int]]:
    """The object table of at most ``SLOTS`` detections, and the detection in each slot.
    A detector that does not measure sizes reads each type at its default size (the
    thesis world's); a block's grasp turn comes from its measured yaw and centre."""
    return build_table(
        [d.class_id for d in detections], [d.bbox for d in detections], [d.point for d in detections],
        [d.size or DEFAULT_SIZE[d.type] for d in detections],
        [grasp_turn(*d.xy, d.yaw) if d.yaw is not None and d.xy is not None else None for d in detections],
    )


def _nominal_camera(height: int, width: int):
    from lcil.sim.camera import top_camera

    return top_camera(height, width)


def in_frame(d: Detection, source, target) -> Detection:
    """Detection ``d`` of ``source``'s image as ``target`` would see it
    (:func:`lcil.scene.table_frame.move_object`)."""
    bbox, point = move_object(d.bbox, d.point, d.type, source, target)
    slots = tuple(tuple(float(v) for v in q) for q in move_points(d.free_slots, 0.0, source, target)) if d.free_slots else ()
    return Detection(d.type, d.color, bbox, d.pixels, point, d.size, d.yaw, d.xy, slots)  # size, yaw, xy: the table's own


class ColorDetector(CalibratedDetector):
    """Detect the scene's objects in (H, W, 3) uint8 RGB frames."""

    def __init__(self, colors: tuple[str, ...] = COLOR_NAMES, calibration=None, shapes: bool = False):
        """``calibration``: the camera's intrinsics and pose (:class:`lcil.sim.camera.Calibration`);
        None: the arena's top camera at its nominal pose, at the size of each image.
        ``shapes``: the scene may hold the shapes axis's objects: each graspable's type,
        size class and (a block's) yaw are read off its outline and shading
        (:mod:`lcil.perception.shape_cues`), and each bin's size class. Without it every
        graspable is a cup and every object its type's default size, as in the thesis
        world, whose detections this leaves exactly as they were."""
        self.calibration = calibration
        self.shapes = shapes
        for c in colors:
            if c not in HUE_BANDS:
                raise ValueError(f"no hue band for colour {c!r}; known: {', '.join(HUE_BANDS)}")
        self.colors = colors
        # Hue -> palette index lookup (255 = no colour), one table lookup per pixel.
        self._hue_to_color = np.full(256, 255, dtype=np.uint8)
        for k, c in enumerate(colors):
            for lo, hi in HUE_BANDS[c]:
                self._hue_to_color[lo:hi] = k

    def detect(self, image: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        """Free graspables (cups; with ``shapes`` also cylinders and blocks) and bins in
        ``image``, by colour alone (``depth``, a depth image, is not read)."""
        _check_image(image)
        h, w = image.shape[:2]
        camera = self._camera(h, w)
        coarse = resolution_problem(camera) if self.shapes else None
        if coarse:
            raise DetectorInputError(f"image {h}x{w} is too coarse to tell the shapes apart: {coarse}")
        ppm = pixels_per_metre(camera)
        bin_px = 2 * BIN_OUTER_HALF * ppm
        min_area = 0.15 * math.pi * (CUP_RADIUS * ppm) ** 2  # a cup with most of it hidden
        # The widest a graspable's outline may be: the cup's, or the shapes' largest.
        widest = max(s.radius for (t, _), s in SHAPES.items() if t != "bin") if self.shapes else CUP_RADIUS
        graspable_px = 1.6 * 2 * widest * pixels_per_metre(camera, CUP_HEIGHT)

        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
        labels = self._hue_to_color[hsv[..., 0]]
        coloured = (hsv[..., 1] >= MIN_SATURATION) & (hsv[..., 2] >= MIN_VALUE)
        labels = np.where(coloured, labels, 255)

        cups: list[tuple[Detection, tuple[float, float]]] = []
        bins: list[tuple[Detection, np.ndarray]] = []
        for k, color in enumerate(self.colors):
            mask = (labels == k).astype(np.uint8)
            if not mask.any():
                continue
            n, comp, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
            for j in range(1, n):
                x, y, bw, bh, area = (int(v) for v in stats[j])
                if area < min_area:
                    continue  # specks where colours meet
                size = max(bw, bh)
                bbox = (x / w, y / h, (x + bw) / w, (y + bh) / h)
                points = None  # gathered once, where a check needs them
                if size >= 0.55 * bin_px:
                    points = _component_pixels(comp, j, x, y, bw, bh)
                    hull = cv2.convexHull(points)
                    if not too_thin_for_a_bin(hull, bin_px):
                        bins.append((Detection("bin", color, bbox, area, size=self._bin_size(points, camera)), hull))
                        continue
                    # Too thin for a bin: a large block lying diagonally spans as much.
                if size <= graspable_px:
                    centre = ((bbox[0] + bbox[2]) / 2, (bbox[1] + bbox[3]) / 2)
                    found = Detection("cup", color, bbox, area, centre)
                    if self.shapes:
                        if points is None:
                            points = _component_pixels(comp, j, x, y, bw, bh)
                        found = self._read_shape(found, points, hsv, camera)
                        if found is None:
                            continue
                    cups.append((found, tuple(centroids[j])))
                # Components between the two sizes match neither object; they are dropped.
        free = [cup for cup, centre in cups if not any(cv2.pointPolygonTest(hull, centre, False) >= 0 for _, hull in bins)]
        found_bins = []
        for b, hull in bins:
            point, slots = self._next_free_slot(hull, labels, hsv, self.colors.index(b.color), camera, b.size or DEFAULT_SIZE["bin"])
            found_bins.append(Detection(b.type, b.color, b.bbox, b.pixels, point, b.size, free_slots=slots))
        return found_bins + free

    def _bin_size(self, points: np.ndarray, camera) -> str | None:
        """A bin's size class (with ``shapes``; else None: the default size)."""
        if not self.shapes:
            return None
        face = top_face(points.reshape(-1, 2), camera, BIN_WALL_HEIGHT)
        return DEFAULT_SIZE["bin"] if face is None else size_class("bin", face)

    @staticmethod
    def _read_shape(found: Detection, points: np.ndarray, hsv: np.ndarray, camera) -> Detection | None:
        """``found`` (a graspable-sized component) as the type and size its outline and
        shading show (:func:`lcil.perception.shape_cues.read_graspable`); a block with its
        yaw and top face's centre. None: no top face to measure (a sliver)."""
        pixels = points.reshape(-1, 2)
        read = read_graspable(pixels, hsv[pixels[:, 1], pixels[:, 0], 2], camera)
        if read is None:
            return None
        kind, size, face = read
        turns = grasp_turns(kind)
        return Detection(kind, found.color, found.bbox, found.pixels, found.point, size,
                         face.yaw if turns else None, face.centre if turns else None)

    @staticmethod
    def _next_free_slot(hull, labels, hsv, color_index, camera, size: str = DEFAULT_SIZE["bin"]):
        """The free slot nearest the robot's base, as the expert chooses it, and every
        free slot in that order (:func:`nearest_free`).

        The bin's four slot centres lie at table level around its floor's centre
        (:func:`bin_floor`). Around an empty slot's centre the floor is one flat shade
        of the bin's colour; a cup there shows another colour, or, in the bin's own
        colour, its rim and the shade inside it (brightness alone cannot tell: bright
        colours clip at full value for floor and cup alike).
        """
        floor, slots, radius = slot_centres(hull, camera, size)
        r, c = int(math.floor(floor[1])), int(math.floor(floor[0]))
        floor_value = float(np.median(hsv[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2, 2]))
        free = []
        for p in slots:
            lab, val = disc(labels, p, radius), disc(hsv[..., 2], p, radius).astype(np.float32)
            differs = (lab != color_index) | (np.abs(val - floor_value) > 0.03 * floor_value)
            free.append(lab.size > 0 and differs.mean() < 0.1)
        return nearest_free(floor, slots, free, camera)


def _component_pixels(comp: np.ndarray, j: int, x: int, y: int, bw: int, bh: int) -> np.ndarray:
    """The (N, 1, 2) column, row indices of connected component ``j`` (box x, y, bw, bh)."""
    return cv2.findNonZero((comp[y : y + bh, x : x + bw] == j).astype(np.uint8)) + np.array([x, y], dtype=np.int32)


def slot_centres(hull: np.ndarray, camera, size: str = DEFAULT_SIZE["bin"]) -> tuple[np.ndarray, list[np.ndarray], int]:
    """A bin's floor centre, its four slot centres (pixels, continuous; around the floor
    centre along the bin's sides, :func:`bin_floor`; as far out as a bin of ``size``
    has them) and the radius in pixels of the disc around a slot's centre that a cup
    standing there would cover most of."""
    floor, axes = bin_floor(hull, camera)  # the bin's middle: never under a cup
    ppm = pixels_per_metre(camera)
    offset = SHAPES[("bin", size)].slot_offset * ppm
    slots = [floor + offset * (a * axes[0] + b * axes[1]) for a in (1, -1) for b in (1, -1)]
    return floor, slots, max(1, int(round(0.6 * CUP_RADIUS * ppm)))


def too_thin_for_a_bin(hull: np.ndarray, bin_px: float) -> bool:
    """Long and thin (a shadow's edge, a strip of colour): no square bin."""
    return min(cv2.minAreaRect(hull)[1]) < 0.45 * bin_px


def disc(array: np.ndarray, p: np.ndarray, radius: int) -> np.ndarray:
    """The square window of ``array`` within ``radius`` pixels of the pixel holding the
    continuous point ``p`` (clipped at the image's edges)."""
    h, w = array.shape[:2]
    r, c = int(math.floor(p[1])), int(math.floor(p[0]))
    return array[max(r - radius, 0) : min(r + radius + 1, h), max(c - radius, 0) : min(c + radius + 1, w)]


def nearest_free(floor: np.ndarray, slots: list[np.ndarray], free: list[bool], camera):
    """The free slot nearest the robot's base, as the expert chooses it (the bin's centre
    when none is free), and every free slot nearest first, in normalised image
    coordinates."""
    base = camera.project(np.zeros((1, 3)))[0]  # the robot's base, below the image
    ordered = [tuple(p) for _, p in sorted((float(np.linalg.norm(p - base)), tuple(p)) for p, ok in zip(slots, free) if ok)]
    scale = np.array([camera.width, camera.height], float)
    normalised = tuple(tuple(float(v) for v in np.asarray(p) / scale) for p in ordered)
    return (normalised[0] if normalised else tuple(float(v) for v in np.asarray(floor) / scale)), normalised


def bin_floor(hull: np.ndarray, camera) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The table-level centre of a bin (pixels, continuous: pixel i spans [i, i+1]) and
    its two side directions (its hull's minimum-area rectangle), from its outline's
    convex hull (pixel indices), seen by ``camera`` (a calibration).

    The camera looks (nearly) straight down, so a point ``z`` above the table is seen at
    ``H / (H - z)`` times its table-level distance from the point below the camera.
    Along a side's direction the outline ends at that wall's top edge where the wall
    faces away from that point, and at its foot where its outer face is turned to the
    camera; each end is scaled back to table level accordingly. (Taking the whole
    outline as if at wall height puts the slots 2 mm towards the image centre for bins
    0.2-0.3 m out: a sixth of a cup's margin in its slot.)
    """
    principal = camera.project(camera.nadir[None])[0]
    lift = camera.position[2] / (camera.position[2] - BIN_WALL_HEIGHT)
    corners = cv2.boxPoints(cv2.minAreaRect(hull))
    sides = (corners[1] - corners[0], corners[2] - corners[1])
    if min(np.linalg.norm(e) for e in sides) < 1e-6:  # a one-pixel line: no rectangle to turn by
        sides = (np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    axes = tuple((e / np.linalg.norm(e)) for e in sides)
    points = hull.reshape(-1, 2).astype(np.float64) + 0.5 - principal  # pixel centres
    centre = np.zeros(2)
    for u in axes:
        reach = points @ u
        hi, lo = reach.max() + 0.5, reach.min() - 0.5  # the outline's edges, half a pixel out
        hi = hi / lift if hi > 0 else hi
        lo = lo / lift if lo < 0 else lo
        centre += 0.5 * (hi + lo) * u
    return principal + centre, axes


def _check_image(image) -> None:
    if not isinstance(image, np.ndarray):
        raise DetectorInputError(f"expected a numpy array, got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise DetectorInputError(f"expected an (H, W, 3) RGB image, got shape {image.shape}")
    if image.dtype != np.uint8:
        raise DetectorInputError(f"expected uint8 pixels, got {image.dtype}")
    if min(image.shape[:2]) < 32:
        raise DetectorInputError(f"image {image.shape[0]}x{image.shape[1]} is too small to find cups in (min 32 px)")


def draw(image: np.ndarray, detections: list[Detection]) -> np.ndarray:
    """The image with each detection's box, slot index and class (thesis figure 3-3)."""
    out = np.ascontiguousarray(image[..., ::-1])  # OpenCV draws in BGR
    h, w = image.shape[:2]
    scale = max(1, round(h / 240))
    for slot, d in enumerate(detections):
        x1, y1, x2, y2 = d.bbox
        p1, p2 = (int(x1 * w), int(y1 * h)), (int(x2 * w) - 1, int(y2 * h) - 1)
        cv2.rectangle(out, p1, p2, (255, 255, 255), scale)
        cv2.rectangle(out, (p1[0] - 1, p1[1] - 1), (p2[0] + 1, p2[1] + 1), (0, 0, 0), 1)
        px, py = int(d.point[0] * w), int(d.point[1] * h)
        cv2.drawMarker(out, (px, py), (255, 255, 255), cv2.MARKER_CROSS, 6 * scale, scale)
        text = f"{slot}: {d.label}"
        org = (p1[0], max(10 * scale, p1[1] - 3))
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.35 * scale, (0, 0, 0), 2 * scale, cv2.LINE_AA)
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.35 * scale, (255, 255, 255), scale, cv2.LINE_AA)
    return out[..., ::-1].copy()
