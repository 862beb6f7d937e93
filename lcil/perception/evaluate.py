"""Detection scored against simulator ground truth (thesis 4.2.2).

Detections are matched to ground-truth objects one to one by box overlap
(Hungarian assignment, IoU >= 0.5, class-blind so that a wrong class shows in the
confusion matrix); an object counts as detected when its match has the right
class. Unmatched detections are false positives.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lcil.object_table import SLOT_FEATURES
from lcil.objects import COLOR_NAMES, OBJECT_TYPES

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


@dataclass
class DetectionScore:
    objects: int = 0
    detected: int = 0  # matched with the right class
    false_positives: int = 0
    ious: list[float] = field(default_factory=list)
    confusion: Counter = field(default_factory=Counter)  # (true class, detected class or 0 = missed)
    frames: int = 0
    point_errors: dict[str, list[float]] = field(default_factory=lambda: {"cup": [], "bin": []})  # pixels

    @property
    def accuracy(self) -> float:
        return self.detected / self.objects if self.objects else float("nan")

    @property
    def mean_iou(self) -> float:
        return float(np.mean(self.ious)) if self.ious else float("nan")

    def add(self, truth: list[tuple], found: list[tuple], image_size: tuple[int, int] | None = None) -> bool:
        """Score one frame: ``truth`` and ``found`` are (class id, box[, action point]) lists;
        with ``image_size`` (h, w) and points, action-point errors are kept in pixels.
        Returns whether the frame was clean: every object found, with its class, and
        nothing spurious."""
        from scipy.optimize import linear_sum_assignment

        detected_before, false_positives_before = self.detected, self.false_positives
        self.frames += 1
        self.objects += len(truth)
        matched_truth, matched_found = set(), set()
        if truth and found:
            overlap = np.array([[iou(t[1], f[1]) for f in found] for t in truth])
            rows, cols = linear_sum_assignment(-overlap)
            for r, c in zip(rows, cols):
                if overlap[r, c] >= MATCH_IOU:
                    matched_truth.add(r)
                    matched_found.add(c)
                    self.confusion[(truth[r][0], found[c][0])] += 1
                    if truth[r][0] == found[c][0]:
                        self.detected += 1
                        self.ious.append(float(overlap[r, c]))
                        if image_size and len(truth[r]) > 2 and len(found[c]) > 2:
                            h, w = image_size
                            d = np.hypot((truth[r][2][0] - found[c][2][0]) * w, (truth[r][2][1] - found[c][2][1]) * h)
                            self.point_errors["cup" if truth[r][0] <= len(COLOR_NAMES) else "bin"].append(float(d))
        for r, t in enumerate(truth):
            if r not in matched_truth:
                self.confusion[(t[0], 0)] += 1
        for c, f in enumerate(found):
            if c not in matched_found:
                self.false_positives += 1
                self.confusion[(0, f[0])] += 1
        return self.detected - detected_before == len(truth) and self.false_positives == false_positives_before

    def as_dict(self) -> dict:
        points = {
            kind: {
                "n": len(e),
                "median_px": float(np.median(e)),
                "within_3px": float(np.mean(np.array(e) <= 3)),
                "max_px": float(np.max(e)),
            }
            for kind, e in self.point_errors.items()
            if e
        }
        return {
            "action_points": points,
            "frames": self.frames,
            "objects": self.objects,
            "detected": self.detected,
            "accuracy": self.accuracy,
            "false_positives": self.false_positives,
            "mean_iou": self.mean_iou,
            "min_iou": float(np.min(self.ious)) if self.ious else float("nan"),
        }


def table_rows(table: np.ndarray) -> list[tuple[int, tuple, tuple]]:
    """(class id, box, action point) of each filled slot of an object table."""
    return [
        (int(round(r[0])), tuple(float(v) for v in r[1:5]), (float(r[5]), float(r[6])))
        for r in np.asarray(table).reshape(-1, SLOT_FEATURES)
        if r[0] > 0
    ]


def evaluate_first_frames(scenes: int, first_seed: int = 0, split: str = "eval", camera=None) -> DetectionScore:
    """Detection on the first frame of ``scenes`` random scenes: every object on the table."""
    from lcil.perception.detector import ColorDetector
    from lcil.sampler import sample_scene
    from lcil.sim.scene import CameraConfig, TableTop

    detector = ColorDetector()
    score = DetectionScore()
    for seed in range(first_seed, first_seed + scenes):
        sim = TableTop(sample_scene(seed, split=split), camera or CameraConfig())
        try:
            truth = [(o.spec.class_id, tuple(o.bbox), tuple(sim.action_point(i))) for i, o in enumerate(sim.objects())]
            found = [(d.class_id, d.bbox, d.point) for d in detector.detect(sim.render())]
            score.add(truth, found, (sim.camera.height, sim.camera.width))
        finally:
            sim.close()
    return score


def evaluate_pick_starts(scenes: int, first_seed: int = 0, split: str = "eval", camera=None) -> DetectionScore:
    """Detection at the start of every pick after the first of each command: cups
    already put away in bins (some in their bin's colour), the arm just back home."""
    from lcil.perception.detector import ColorDetector
    from lcil.sim.scene import CameraConfig
    from recorders.rollout import RecordSettings, record_command

    detector = ColorDetector()
    score = DetectionScore()
    settings = RecordSettings(camera=camera or CameraConfig(), split=split)
    for seed in range(first_seed, first_seed + scenes):
        for ep in record_command(seed, settings).episodes:
            if ep.action == "pick" and ep.subtask_index > 0 and ep.length:
                found = [(d.class_id, d.bbox, d.point) for d in detector.detect(ep.images[0])]
                score.add(table_rows(ep.object_table), found, ep.images.shape[1:3])
    return score


CLASS_LABELS = [f"{c} {t}" for t in OBJECT_TYPES for c in COLOR_NAMES]


def plot_confusion(score: DetectionScore, path: Path, title: str) -> Path:
    """A confusion matrix like the thesis's figure 4-4, with a row and a column for
    "nothing" (false positives, misses)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = sorted({t for t, _ in score.confusion} | {d for _, d in score.confusion} - {0})
    ids = [i for i in ids if i] + [0]
    names = [CLASS_LABELS[i - 1] if i else "nothing" for i in ids]
    m = np.array([[score.confusion.get((t, d), 0) for d in ids] for t in ids])
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(ids), 0.8 + 0.5 * len(ids)), dpi=120)
    ax.imshow(np.log1p(m), cmap="Blues")
    for r in range(len(ids)):
        for c in range(len(ids)):
            if m[r, c]:
                ax.text(c, r, str(m[r, c]), ha="center", va="center", fontsize=7, color="white" if m[r, c] > m.max() / 3 else "black")
    ax.set_xticks(range(len(ids)), names, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(ids)), names, fontsize=7)
    ax.set_xlabel("detected")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def benchmark(scenes: int, out: Path, first_seed: int = 0) -> dict:
    """First frames and pick-start frames; metrics.json and confusion PNGs in ``out``."""
    import time

    from lcil.perception.detector import ColorDetector
    from lcil.sampler import sample_scene
    from lcil.sim.scene import TableTop

    out = Path(out)
    first = evaluate_first_frames(scenes, first_seed)
    picks = evaluate_pick_starts(max(1, scenes // 3), first_seed)
    # Time the detector alone on rendered frames.
    frames = []
    for seed in range(first_seed, first_seed + 50):
        sim = TableTop(sample_scene(seed, split="eval"))
        frames.append(sim.render())
        sim.close()
    detector = ColorDetector()
    detector.detect(frames[0])
    times = []
    for _ in range(5):
        for f in frames:
            t0 = time.perf_counter()
            detector.detect(f)
            times.append((time.perf_counter() - t0) * 1e3)
    result = {
        "first_frames": first.as_dict(),
        "pick_starts": picks.as_dict(),
        "ms_per_frame": {"mean": float(np.mean(times)), "p99": float(np.percentile(times, 99)), "max": float(np.max(times))},
    }
    plot_confusion(first, out / "confusion_first_frames.png", f"Detection, first frame of {scenes} scenes")
    plot_confusion(picks, out / "confusion_pick_starts.png", f"Detection at pick starts ({picks.frames} frames)")
    (out / "metrics.json").write_text(json.dumps(result, indent=2))
    return result

