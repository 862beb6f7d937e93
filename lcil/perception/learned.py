"""A learned detector: a small fully convolutional network labels every pixel with an
object class (type and colour) or background, trained on images the simulator labels
itself (:meth:`lcil.sim.table_top.TableTop.segmentation`), in varied worlds.

The thesis used a Faster R-CNN; nothing pre-trained can be downloaded here, and a
table-top view with at most a few dozen objects needs no proposals: per-pixel classes,
then connected components per class, give the type, colour and box of each object, and
the bins' next free slots are read from the same label map (a slot is free where the
floor around its centre is labelled as the bin). Distractors, the table and the arm are
background, so the network learns what no hue threshold can: a red ball is not a red
cup, a cup under warm light is still blue.

Pure torch / OpenCV at inference; the simulator only for the training data
(:mod:`lcil.perception.detector_training`).
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from lcil.perception.detector import (
    CalibratedDetector,
    Detection,
    DetectorInputError,
    _check_image,
    disc,
    nearest_free,
    pixels_per_metre,
    slot_centres,
    too_thin_for_a_bin,
)
from lcil.perception.depth import (
    GRASPABLE_TOP,
    TOP_BAND,
    TOP_BAND_ABOVE,
    cup_rims,
    heights,
    model_box,
    read_graspable,
    slot_taken,
)
from lcil.perception.footprint import size_class, top_face, top_height
from lcil.scene.object_table import box_centre
from lcil.scene.objects import (
    BIN_OUTER_HALF,
    COLOR_NAMES,
    CUP_HEIGHT,
    CUP_RADIUS,
    DEFAULT_SIZE,
    OBJECT_TYPES,
    SHAPES,
    THESIS_TYPES,
    decode_class,
    grasp_turns,
)

# 0: background; else the object table's class id: every type's (cups and bins, and the
# shapes axis's blocks and cylinders). A detector trained before the shapes axis labels
# the thesis's 13 and still loads.
CLASSES = 1 + len(OBJECT_TYPES) * len(COLOR_NAMES)
THESIS_CLASSES = 1 + len(THESIS_TYPES) * len(COLOR_NAMES)
WEIGHTS_FILE = "detector.pt"
SAME_OBJECT = 0.015  # metres between two top faces read from the depth image: one object
CUP_MIN_AREA = 0.4  # of a whole cup's top view: smaller cup parts are dropped
CONFIG_FILE = "detector.json"
# A bin's slot is taken where graspable labels (a cup of any colour; a block, a cylinder)
# cover this share of the disc around its centre. The floor's own label is not the test:
# a shadow or a wall's shade the network calls background there would take a free slot
# (1.3-2.5 % of empty bins read so, BENCHMARKS.md "The detector's fourth recipe").
SLOT_TAKEN = 0.3
GRASPABLE_IDS = np.array([c for c in range(1, CLASSES) if decode_class(c)[0] != "bin"])
CUP_IDS = np.array([c for c in range(1, CLASSES) if decode_class(c)[0] == "cup"])
# colour -> its graspable classes: a solid the network missed takes the colour they favour
GRASPABLE_IDS_BY_COLOUR = {colour: np.array([c for c in GRASPABLE_IDS if decode_class(int(c))[1] == colour])
                           for colour in COLOR_NAMES}


def knows_shapes(folder: str | Path) -> bool:
    """Whether the detector saved in ``folder`` labels every type (trained with the
    shapes), not the thesis's cups and bins only."""
    return json.loads((Path(folder) / CONFIG_FILE).read_text()).get("classes") == CLASSES


@dataclass(frozen=True)
class NetConfig:
    width: int = 16  # channels of the first stage; later stages double it
    scale: int = 2  # input images are shrunk by this factor before the network
    classes: int = CLASSES

    def to_dict(self) -> dict:
        return {"width": self.width, "scale": self.scale, "classes": self.classes}


def _top_area(obj_type: str) -> float:
    """The top face's area of ``obj_type`` at its small size, square metres."""
    s = SHAPES[(obj_type, "small")]
    return math.pi * s.half_x ** 2 if s.round else 4 * s.half_x * s.half_y


def _block(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class PixelNet(nn.Module):
    """Encoder at 1/2, 1/4 and 1/8 of its input (the last with dilations for context),
    a decoder with skips back to 1/2, logits upsampled to the input's size. Most of
    the work is at low resolution: ~0.15 GFLOP for a 120x160 input at width 16."""

    def __init__(self, config: NetConfig = NetConfig()):
        super().__init__()
        w = config.width
        self.stem = nn.Sequential(_block(3, w, stride=2), _block(w, w))
        self.down1 = nn.Sequential(_block(w, 2 * w, stride=2), _block(2 * w, 2 * w))
        self.down2 = nn.Sequential(_block(2 * w, 4 * w, stride=2), _block(4 * w, 4 * w, dilation=2), _block(4 * w, 4 * w, dilation=4))
        self.up2 = _block(4 * w + 2 * w, 2 * w)
        self.up1 = _block(2 * w + w, w)
        self.head = nn.Conv2d(w, config.classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s0 = self.stem(x)
        s1 = self.down1(s0)
        s2 = self.down2(s1)
        u = nn.functional.interpolate(s2, size=s1.shape[-2:], mode="bilinear", align_corners=False)
        u = self.up2(torch.cat([u, s1], 1))
        u = nn.functional.interpolate(u, size=s0.shape[-2:], mode="bilinear", align_corners=False)
        logits = self.head(self.up1(torch.cat([u, s0], 1)))
        return nn.functional.interpolate(logits, size=x.shape[-2:], mode="bilinear", align_corners=False)


def to_input(images: np.ndarray, scale: int) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, 3, H/scale, W/scale) float in [-1, 1]."""
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float() / 127.5 - 1.0
    return nn.functional.avg_pool2d(x, scale) if scale > 1 else x


def class_map(segmentation: np.ndarray, class_ids: dict[int, int], distractor: int = 0) -> np.ndarray:
    """A segmentation (scene object index per pixel; distractors -2 and below, the rest
    -1) as per-pixel class ids (0: background). ``distractor``: the id distractor pixels
    take (background by default; the training set marks them to weigh them as the hard
    negatives they are)."""
    lookup = np.zeros(int(max(class_ids, default=0)) + 2, dtype=np.int64)
    for index, cid in class_ids.items():
        lookup[index] = cid
    out = np.zeros(segmentation.shape, dtype=np.int64)
    mine = segmentation >= 0
    out[mine] = lookup[segmentation[mine]]
    out[segmentation <= -2] = distractor
    return out


class LearnedDetector(CalibratedDetector):
    """Detect objects with a trained :class:`PixelNet` (same interface as
    :class:`lcil.perception.detector.ColorDetector`, ``shapes`` included)."""

    uses_depth = True

    def __init__(self, model: PixelNet, config: NetConfig, calibration=None, shapes: bool = False):
        self.model = model.eval()
        self.config = config
        self.calibration = calibration
        # Measure each object's size class and a block's yaw (the shapes axis's scenes), as
        # the hue detector does. Off, every object reads at its type's default size, the
        # size the recorded tables of such worlds hold: a cup's outline in a label map
        # measures a few mm off, and a policy trained where every cup is large must not be
        # told of a small one that is not there.
        self.shapes = shapes

    @classmethod
    def load(cls, folder: str | Path, calibration=None) -> LearnedDetector:
        folder = Path(folder)
        weights, meta = folder / WEIGHTS_FILE, folder / CONFIG_FILE
        if not weights.is_file() or not meta.is_file():
            raise FileNotFoundError(f"{folder} holds no trained detector ({WEIGHTS_FILE} and {CONFIG_FILE}); "
                                    "train one with `lcil train-detector`")
        saved = json.loads(meta.read_text())
        if saved.get("classes") not in (CLASSES, THESIS_CLASSES):
            raise ValueError(f"{folder}: the detector labels {saved.get('classes')} classes; this lcil reads "
                             f"{CLASSES} (every type) or {THESIS_CLASSES} (cups and bins, before the shapes axis)")
        config = NetConfig(width=int(saved["width"]), scale=int(saved["scale"]), classes=int(saved["classes"]))
        model = PixelNet(config)
        model.load_state_dict(torch.load(weights, map_location="cpu", weights_only=True))
        return cls(model, config, calibration)

    def with_calibration(self, calibration, shapes: bool | None = None) -> LearnedDetector:
        """The same network for another scene's camera (and, given ``shapes``, reading
        sizes and yaws or not; None keeps this one's choice)."""
        return LearnedDetector(self.model, self.config, calibration, self.shapes if shapes is None else shapes)

    def logits(self, image: np.ndarray) -> torch.Tensor:
        """Per-pixel class logits at the image's size, (classes, height, width)."""
        _check_image(image)
        h, w = image.shape[:2]
        if h % self.config.scale or w % self.config.scale:
            raise DetectorInputError(f"image {h}x{w} is not a multiple of the detector's scale {self.config.scale}")
        with torch.inference_mode():
            logits = self.model(to_input(image[None], self.config.scale))
            return nn.functional.interpolate(logits, size=(h, w), mode="bilinear", align_corners=False)[0]

    def labels(self, image: np.ndarray) -> np.ndarray:
        """Per-pixel class ids at the image's size."""
        return self.logits(image).argmax(0).numpy().astype(np.int64)

    def detect(self, image: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        """The objects in ``image``; with the same camera's ``depth`` image (metres along
        the view axis, :mod:`lcil.perception.depth`) a cup is what is open at the top: the
        network's cups that are not are dropped, open rims it missed are added in the
        colour it rates highest there, and a bin's slot is taken where something stands."""
        h, w = image.shape[:2]
        camera = self._camera(h, w)
        labels = self.labels(image)
        # the network's class probabilities, computed only where something was missed
        probabilities = functools.cache(lambda: torch.softmax(self.logits(image), 0))
        height_map = None if depth is None else heights(depth, camera)
        # The shapes axis with a depth image: what a graspable is, its size and its yaw
        # come from its top face's heights (:func:`read_graspable`), the network says
        # where one is and its colour.
        by_depth = self.shapes and height_map is not None
        ppm = pixels_per_metre(camera)
        cup_px = 2 * CUP_RADIUS * pixels_per_metre(camera, CUP_HEIGHT)
        bin_px = 2 * BIN_OUTER_HALF * ppm
        min_area = 0.15 * math.pi * (CUP_RADIUS * ppm) ** 2
        # A cup's rim seen from above covers pi (r ppm(h))^2 pixels; a cup part under 40 %
        # of that is not trusted (what the network calls a cup there has mostly been a
        # distractor's highlight: 12 of 48 false cups on 240 varied scenes, no true one).
        # A block or a cylinder is held to the same share of its small size's top.
        min_part = {t: CUP_MIN_AREA * _top_area(t) * pixels_per_metre(camera, CUP_HEIGHT) ** 2 for t in ("block", "cylinder")}
        min_part["cup"] = CUP_MIN_AREA * math.pi * (cup_px / 2) ** 2
        max_side = {t: 1.6 * 2 * SHAPES[(t, "large")].radius * pixels_per_metre(camera, CUP_HEIGHT) for t in ("block", "cylinder")}
        max_side["cup"] = 1.6 * cup_px
        if by_depth:  # the type is the depth image's to say: any graspable's bounds
            min_part = dict.fromkeys(min_part, min(min_part.values()))
            max_side = dict.fromkeys(max_side, max(max_side.values()))
        rims = None if height_map is None else cup_rims(height_map, camera)
        cups, bins, faces = [], [], []
        for cid in np.unique(labels):
            decoded = decode_class(int(cid)) if cid else None
            if decoded is None:
                continue
            obj_type, color = decoded
            n, comp, stats, _ = cv2.connectedComponentsWithStats((labels == cid).astype(np.uint8), connectivity=8)
            for j in range(1, n):
                x, y, bw, bh, area = (int(v) for v in stats[j])
                if area < min_area or (obj_type == "bin" and max(bw, bh) < 0.55 * bin_px) or (
                    obj_type != "bin" and (max(bw, bh) > max_side[obj_type] or area < min_part[obj_type])
                ):
                    continue  # specks, or a part too small or too large for its class
                bbox = (x / w, y / h, (x + bw) / w, (y + bh) / h)
                points = cv2.findNonZero((comp[y : y + bh, x : x + bw] == j).astype(np.uint8)) + np.array([x, y], dtype=np.int32)
                hull = cv2.convexHull(points) if obj_type == "bin" else None
                if hull is not None and too_thin_for_a_bin(hull, bin_px):
                    continue
                centre = ((bbox[0] + bbox[2]) / 2, (bbox[1] + bbox[3]) / 2)
                if hull is None and by_depth:
                    read = read_graspable(height_map, points, rims, camera)
                    if read is None:
                        continue  # no top of a graspable's height and size there
                    kind, size, face = read
                    if any(math.dist(face.centre, f) < SAME_OBJECT for f in faces):
                        continue  # one object the network split in two classes: read once
                    faces.append(face.centre)
                    cups.append(_read_from_depth(kind, color, size, face, area, camera))
                    continue
                # only what is kept is measured, and only where the scene has sizes to tell
                size, yaw, xy = self._measure(obj_type, points, camera) if self.shapes else (None, None, None)
                if hull is not None:
                    bins.append((Detection("bin", color, bbox, area, size=size), hull))
                else:
                    cups.append(Detection(obj_type, color, bbox, area, centre, size, yaw, xy))
        if rims is not None:
            cups = self._open_cups(cups, rims, height_map, probabilities, camera)
        if by_depth:
            cups += self._missed_solids(cups, bins, height_map, rims, probabilities, camera)
        # a cup inside a bin is the bin's contents, as in the recorded tables
        free = [c for c in cups if not any(cv2.pointPolygonTest(hull, (c.point[0] * w, c.point[1] * h), False) >= 0 for _, hull in bins)]
        # A network that knows only the thesis's classes was trained where every bin is the
        # small one: its slots stay there, whatever a bin measures.
        sized = self.shapes and self.config.classes == CLASSES
        found = []
        for b, hull in bins:
            point, slots = self._next_free_slot(hull, labels, camera, b.size if sized else None, (height_map, rims))
            found.append(Detection(b.type, b.color, b.bbox, b.pixels, point, b.size, free_slots=slots))
        return found + free

    @staticmethod
    def _measure(obj_type: str, points: np.ndarray, camera):
        """The size class and, a block's, yaw and centre (base frame) of an outline's top
        face (:mod:`lcil.perception.footprint`); Nones where it has none."""
        face = top_face(points.reshape(-1, 2), camera, top_height(obj_type))
        if face is None:
            return None, None, None
        turns = grasp_turns(obj_type)
        return size_class(obj_type, face), (face.yaw if turns else None), (face.centre if turns else None)

    def _open_cups(self, cups: list[Detection], rims: list, height_map: np.ndarray, probabilities, camera) -> list[Detection]:
        """The network's graspables with its cups checked against the depth image's open
        rims (:func:`lcil.perception.depth.cup_rims`): a cup whose box holds no rim's centre
        is not open (a distractor of a cup's colour) and goes; a rim no cup's box holds is
        a cup the network missed, in the cup colour its probabilities favour over the rim's
        silhouette. ``probabilities``: the network's class probabilities, (classes, height,
        width), computed when first called."""
        h, w = height_map.shape
        size = (w, h)
        kept = [c for c in cups if c.type != "cup" or any(_holds(c.bbox, r.centre, size) for r in rims)]
        # a block or a cylinder seen there holds it too
        missed = [r for r in rims if not any(_holds(c.bbox, r.centre, size) for c in cups)]
        for rim in missed:
            cols, rows = rim.pixels[:, 0], rim.pixels[:, 1]
            best = int(CUP_IDS[int(probabilities()[:, rows, cols][torch.from_numpy(CUP_IDS)].sum(1).argmax())])
            _, color = decode_class(best)
            if self.shapes:  # its rim's ring in the height map, as every graspable's top face
                read = read_graspable(height_map, rim.pixels, [rim], camera)
                if read is not None and read[0] == "cup":
                    kept.append(_read_from_depth("cup", color, read[1], read[2], len(rim.pixels), camera))
                    continue
            bbox = (int(cols.min()) / w, int(rows.min()) / h, (int(cols.max()) + 1) / w, (int(rows.max()) + 1) / h)
            cup_size = self._measure("cup", rim.pixels, camera)[0] if self.shapes else None
            kept.append(Detection("cup", color, bbox, len(rim.pixels), box_centre(bbox), cup_size))
        return kept

    def _missed_solids(self, found: list[Detection], bins: list, height_map: np.ndarray, rims: list, probabilities,
                       camera) -> list[Detection]:
        """Blocks and cylinders the network missed (under a held-out light it calls some
        background, or part of a bin beside them): every patch of the height map at a
        graspable's height whose top face reads as a block or a cylinder
        (:func:`read_graspable`) and that no detection's box holds, in the colour the
        network's graspable classes favour over it."""
        h, w = height_map.shape
        high = ((height_map > GRASPABLE_TOP[0] - TOP_BAND) & (height_map < GRASPABLE_TOP[1] + TOP_BAND_ABOVE)).astype(np.uint8)
        n, comp = cv2.connectedComponents(high, connectivity=8)
        added = []
        for j in range(1, n):
            rows, cols = np.nonzero(comp == j)
            if len(rows) < 20:
                continue
            centre = (cols.mean() + 0.5, rows.mean() + 0.5)
            if any(_holds(d.bbox, centre, (w, h)) for d in (*found, *added)):
                continue
            if any(cv2.pointPolygonTest(hull, centre, False) >= 0 for _, hull in bins):
                continue  # a bin's contents
            read = read_graspable(height_map, np.stack([cols, rows], axis=1), rims, camera)
            if read is None or read[0] == "cup":  # cups: their open rims (_open_cups)
                continue
            kind, size, face = read
            under = probabilities()[:, rows, cols]  # the patch's pixels only, not the whole image per colour
            by_colour = [float(under[torch.from_numpy(GRASPABLE_IDS_BY_COLOUR[colour])].sum()) for colour in COLOR_NAMES]
            color = COLOR_NAMES[int(np.argmax(by_colour))]
            added.append(_read_from_depth(kind, color, size, face, len(rows), camera))
        return added

    @staticmethod
    def _next_free_slot(hull, labels, camera, size: str | None, depth=(None, None)):
        """The free slot nearest the robot's base (as far out as a bin of the measured
        ``size`` has them), and every free slot in that order: a slot is taken where a
        graspable of any colour stands, its labels covering :data:`SLOT_TAKEN` of the
        disc around the slot's centre. ``depth``: the height map and its open rims (None,
        None: no depth image); with them a slot is taken where something stands there
        (:func:`lcil.perception.depth.slot_taken`)."""
        size = size or DEFAULT_SIZE["bin"]
        floor, slots, radius = slot_centres(hull, camera, size)
        height_map, rims = depth
        free = []
        for p in slots:
            if height_map is not None:
                free.append(not slot_taken(height_map, p, radius, rims, camera, SHAPES[("bin", size)].slot_offset))
                continue
            patch = disc(labels, p, radius)
            free.append(patch.size > 0 and np.isin(patch, GRASPABLE_IDS).mean() < SLOT_TAKEN)
        return nearest_free(floor, slots, free, camera)


def _read_from_depth(kind: str, color: str, size: str, face, pixels: int, camera) -> Detection:
    """A graspable whose type, size and top face the depth image gave
    (:func:`read_graspable`): boxed as its model stands there (:func:`model_box`), the
    box's centre its point, and a block's yaw and face centre for its grasp."""
    bbox = model_box(kind, size, face, camera)
    turns = grasp_turns(kind)
    return Detection(kind, color, bbox, pixels, box_centre(bbox), size, face.yaw if turns else None,
                     face.centre if turns else None)


def _holds(bbox: tuple[float, float, float, float], point: tuple[float, float], size: tuple[int, int]) -> bool:
    """Whether a normalised box holds a (column, row) pixel point of a ``size`` = (width,
    height) image."""
    x, y = point[0] / size[0], point[1] / size[1]
    return bbox[0] <= x <= bbox[2] and bbox[1] <= y <= bbox[3]
