"""Detection scored against ground truth (thesis 4.2.2): matching, accuracy, IoU, confusion.

Detections are matched to ground-truth objects one to one by box overlap
(Hungarian assignment, IoU >= 0.5, class-blind so that a wrong class shows in the
confusion matrix); an object counts as detected when its match has the right
class. Unmatched detections are false positives.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from lcil.scene.object_table import SLOT_FEATURES
from lcil.scene.objects import decode_class

MATCH_IOU = 0.5


def iou(a, b) -> float:
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def match_detection(detection, truth: np.ndarray, truth_objects: list[int], min_iou: float = MATCH_IOU) -> int | None:
    """The ground-truth object a detection shows: same class, best box overlap (or None)."""
    best, best_iou = None, min_iou
    for row, obj in zip(truth, truth_objects):
        if int(row[0]) == detection.class_id:
            overlap = iou(tuple(row[1:5]), detection.bbox)
            if overlap > best_iou:
                best, best_iou = obj, overlap
    return best


def slot_errors(truth: np.ndarray, detections, camera, min_iou: float = MATCH_IOU) -> list[float]:
    """Metres on the table, for each true bin of the object table ``truth`` a detection
    of its class overlaps (IoU >= ``min_iou``; the best one), from the true next free
    slot to the detector's. ``camera``: the table frame's calibration (normalised
    points become pixels of its image, then table-plane points)."""
    errors = []
    for row in np.asarray(truth).reshape(-1, SLOT_FEATURES):
        decoded = decode_class(row[0]) if row[0] > 0 else None
        if decoded is None or decoded[0] != "bin":
            continue
        same = [d for d in detections if d.class_id == int(round(row[0]))]
        overlaps = [iou(tuple(row[1:5]), d.bbox) for d in same]
        if not same or max(overlaps) < min_iou:
            continue
        found = same[int(np.argmax(overlaps))].point
        size = np.array([camera.width, camera.height], float)
        ends = camera.to_table(np.array([row[5:7], found], float) * size)
        errors.append(float(np.hypot(*(ends[0, :2] - ends[1, :2]))))
    return errors


@dataclass
class DetectionScore:
    objects: int = 0
    detected: int = 0  # matched with the right class
    false_positives: int = 0
    ious: list[float] = field(default_factory=list)
    confusion: Counter = field(default_factory=Counter)  # (true class, detected class or 0 = missed)
    frames: int = 0
    point_errors: dict[str, list[float]] = field(default_factory=lambda: {"cup": [], "bin": []})  # pixels; "cup": any graspable
    sized: int = 0  # objects whose truth names a size class (the shapes axis)
    wrong_size: int = 0  # of those, matched with the right class but another size (not counted as detected)
    yaw_errors: list[float] = field(default_factory=list)  # degrees, blocks found with the right class and size
    found_by_class: Counter = field(default_factory=Counter)  # class id -> objects found
    ious_by_class: dict[int, list[float]] = field(default_factory=dict)  # class id -> IoUs of those found

    @property
    def accuracy(self) -> float:
        return self.detected / self.objects if self.objects else float("nan")

    @property
    def mean_iou(self) -> float:
        return float(np.mean(self.ious)) if self.ious else float("nan")

    def add(self, truth: list[tuple], found: list[tuple], image_size: tuple[int, int] | None = None) -> bool:
        """Score one frame: ``truth`` and ``found`` are (class id, box[, action point[, size
        class, yaw]]) lists; with ``image_size`` (h, w) and points, action-point errors are
        kept in pixels. Where a truth entry names a size class (the shapes axis), the
        detection must name the same one to count as found; where it names a yaw (a
        block), the detection's yaw error is kept (degrees, modulo a half turn).
        Returns whether the frame was clean: every object found, with its class, and
        nothing spurious."""
        from scipy.optimize import linear_sum_assignment

        detected_before, false_positives_before = self.detected, self.false_positives
        self.frames += 1
        self.objects += len(truth)
        self.sized += sum(1 for t in truth if len(t) > 3 and t[3] is not None)
        matched_truth, matched_found = set(), set()
        if truth and found:
            overlap = np.array([[iou(t[1], f[1]) for f in found] for t in truth])
            rows, cols = linear_sum_assignment(-overlap)
            for r, c in zip(rows, cols):
                if overlap[r, c] >= MATCH_IOU:
                    matched_truth.add(r)
                    matched_found.add(c)
                    self.confusion[(truth[r][0], found[c][0])] += 1
                    size = truth[r][3] if len(truth[r]) > 3 else None
                    if size is not None and truth[r][0] == found[c][0] and (len(found[c]) < 4 or found[c][3] != size):
                        self.wrong_size += 1
                    elif truth[r][0] == found[c][0]:
                        self.detected += 1
                        if len(truth[r]) > 4 and truth[r][4] is not None and len(found[c]) > 4 and found[c][4] is not None:
                            self.yaw_errors.append(abs(math.degrees(math.remainder(found[c][4] - truth[r][4], math.pi))))
                        self.ious.append(float(overlap[r, c]))
                        self.found_by_class[truth[r][0]] += 1
                        self.ious_by_class.setdefault(truth[r][0], []).append(float(overlap[r, c]))
                        if image_size and len(truth[r]) > 2 and len(found[c]) > 2:
                            h, w = image_size
                            d = np.hypot((truth[r][2][0] - found[c][2][0]) * w, (truth[r][2][1] - found[c][2][1]) * h)
                            self.point_errors["bin" if decode_class(truth[r][0])[0] == "bin" else "cup"].append(float(d))
        for r, t in enumerate(truth):
            if r not in matched_truth:
                self.confusion[(t[0], 0)] += 1
        for c, f in enumerate(found):
            if c not in matched_found:
                self.false_positives += 1
                self.confusion[(0, f[0])] += 1
        return self.detected - detected_before == len(truth) and self.false_positives == false_positives_before

    def per_class(self) -> dict[str, dict]:
        """For each class present (truly or as a detection), in class id order: its objects,
        how many were found (one-to-one, IoU >= 0.5, the right class and size), its
        accuracy, the false positives read as it, and its found objects' mean IoU."""
        objects, spurious = Counter(), Counter()
        for (t, d), n in self.confusion.items():
            if t:
                objects[t] += n
            else:
                spurious[d] += n
        out = {}
        for cid in sorted(set(objects) | set(spurious)):
            n, found, ious = objects[cid], self.found_by_class[cid], self.ious_by_class.get(cid, [])
            out[class_name(cid)] = {
                "objects": n, "found": found, "accuracy": found / n if n else float("nan"),
                "false_positives": spurious[cid], "mean_iou": float(np.mean(ious)) if ious else float("nan"),
            }
        return out

    def as_dict(self) -> dict:
        points = {
            kind: {
                "n": len(e),
                "median_px": float(np.median(e)),
                "mean_px": float(np.mean(e)),
                "p99_px": float(np.percentile(e, 99)),
                "within_3px": float(np.mean(np.array(e) <= 3)),
                "max_px": float(np.max(e)),
            }
            for kind, e in self.point_errors.items()
            if e
        }
        sizes = {}
        if self.sized:
            sizes = {"sized_objects": self.sized, "wrong_size": self.wrong_size}
        if self.yaw_errors:
            e = self.yaw_errors
            sizes["yaw_error_deg"] = {"n": len(e), "median": float(np.median(e)), "p95": float(np.percentile(e, 95)),
                                      "max": float(np.max(e))}
        return {
            **sizes,
            "per_class": self.per_class(),
            "action_points": points,
            "frames": self.frames,
            "objects": self.objects,
            "detected": self.detected,
            "accuracy": self.accuracy,
            "false_positives": self.false_positives,
            "mean_iou": self.mean_iou,
            "min_iou": float(np.min(self.ious)) if self.ious else float("nan"),
        }


def class_name(class_id: int) -> str:
    """A class id as people say it: "red cup"."""
    obj_type, color = decode_class(class_id)
    return f"{color} {obj_type}"


def table_rows(table: np.ndarray) -> list[tuple[int, tuple, tuple]]:
    """(class id, box, action point) of each filled slot of an object table."""
    return [
        (int(round(r[0])), tuple(float(v) for v in r[1:5]), (float(r[5]), float(r[6])))
        for r in np.asarray(table).reshape(-1, SLOT_FEATURES)
        if r[0] > 0
    ]
