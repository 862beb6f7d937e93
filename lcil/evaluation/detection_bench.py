"""``lcil bench detector`` and ``lcil detect``: the detector in simulated scenes, against ground truth.

First frames show every object on the table; pick starts (every pick after the
first of a command) show cups already put away in bins, some in their bin's own
colour, with the arm just back home.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lcil.demos.rollout import DemoSettings, perform, plan_scene, record_command
from lcil.evaluation.metrics import strict_json
from lcil.evaluation.report import save_figure
from lcil.perception.detector import ColorDetector, Detection, table_of
from lcil.perception.scoring import DetectionScore, table_rows
from lcil.perception.select import scene_detector
from lcil.scene.object_table import SLOTS
from lcil.scene.objects import COLOR_NAMES, THESIS_TYPES
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.sim.table_top import CameraConfig, ObjectState, TableTop


def hue_detector(calibration, world=None):
    """The hue detector for a scene's camera, reading shapes where ``world``'s axes hold them."""
    return scene_detector(True, calibration, world)


class ColourOnly:
    """A detector given the colour image alone (the depth image withheld): set beside the
    same detector with depth, what the depth camera adds."""

    uses_depth = False

    def __init__(self, detector):
        self.detector = detector

    def detect(self, image: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        return self.detector.detect(image)


def evaluate_first_frames(scenes: int, first_seed: int = 0, split: str = "eval", camera=None, world=None,
                          detectors: dict | None = None) -> DetectionScore | dict[str, DetectionScore]:
    """Detection on the first frame of ``scenes`` random scenes: every object on the table.
    ``world``: a :class:`lcil.scene.world.WorldConfig` (None: the thesis world).
    ``detectors``: name -> a function of the scene camera's calibration and the scene's
    world giving a detector, all scored on the same frames (then a score per name); None:
    the hue detector."""
    makers = detectors or {"hue": hue_detector}
    scores = {name: DetectionScore() for name in makers}
    config = SceneConfig() if world is None else SceneConfig(world=world)
    sized = world is not None and world.shapes  # objects of two sizes: found means the right size too
    for seed in range(first_seed, first_seed + scenes):
        scene = sample_scene(seed, config, split=split)
        sim = TableTop(scene, camera or CameraConfig())
        try:
            truth = [(o.spec.class_id, tuple(o.bbox), tuple(sim.action_point(i)), *(_size_and_yaw(o) if sized else ()))
                     for i, o in enumerate(sim.objects())]
            chosen = {name: make(sim.calibration(), scene.world) for name, make in makers.items()}
            image = sim.render()
            # the depth image only where a detector reads it (24 ms a frame)
            depth = sim.depth() if any(d.uses_depth for d in chosen.values()) else None
            for name, detector in chosen.items():
                found = [(d.class_id, d.bbox, d.point, d.size, d.yaw) for d in detector.detect(image, depth if detector.uses_depth else None)]
                scores[name].add(truth, found, (sim.camera.height, sim.camera.width))
        finally:
            sim.close()
    return scores if detectors else scores["hue"]


def _size_and_yaw(o: ObjectState) -> tuple[str, float | None]:
    """An object's size class and, a block's, its yaw (the long side's, base frame)."""
    return o.spec.size, o.yaw


def evaluate_pick_starts(scenes: int, first_seed: int = 0, split: str = "eval", camera=None, world=None) -> DetectionScore:
    """Detection at the start of every pick after the first of each command: cups
    already put away in bins (some in their bin's colour), the arm just back home."""
    from lcil.sim.camera import scene_camera

    score = DetectionScore()
    config = SceneConfig() if world is None else SceneConfig(world=world)
    settings = DemoSettings(scene=config, camera=camera or CameraConfig(), split=split)
    for seed in range(first_seed, first_seed + scenes):
        record = record_command(seed, settings)
        detector = hue_detector(scene_camera(settings.camera.height, settings.camera.width, record.scene.world), record.scene.world)
        for ep in record.episodes:
            if ep.action == "pick" and ep.subtask_index > 0 and ep.length:
                # The recorded table is in the table's frame (the nominal camera's image).
                found = [(d.class_id, d.bbox, d.point) for d in detector.table_detections(ep.images[0])]
                score.add(table_rows(ep.object_table), found, ep.images.shape[1:3])
    return score


CLASS_LABELS = [f"{c} {t}" for t in THESIS_TYPES for c in COLOR_NAMES]  # what the detectors tell apart (shapes: issue 15)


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
    return save_figure(fig, path)


def benchmark(scenes: int, out: Path, first_seed: int = 0) -> dict:
    """First frames and pick-start frames; metrics.json and confusion PNGs in ``out``."""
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
    (out / "metrics.json").write_text(strict_json(result, indent=2))
    return result


COLOUR_ONLY = "learned, colour only"  # the world benchmark's name for the learned detector without its depth image


def world_rows(axes: tuple[str, ...] | None = None, learned=None) -> dict:
    """The world benchmark's rows: the thesis world, then each of ``axes`` (default every
    look axis, the looks together, then every axis at once: the looks, the shapes and the
    crowd; without the all row where ``learned``, a detector's folder, was trained on cups
    and bins only), name -> :class:`lcil.scene.world.WorldConfig`."""
    from lcil.scene.world import LOOK_AXES, WorldConfig

    if axes is None:
        axes = (*LOOK_AXES, "looks", *(() if learned is not None and not _knows_shapes(learned) else ("all",)))
    return {"thesis": None, **{a: WorldConfig.preset("varied", a) for a in axes}}


def _knows_shapes(learned) -> bool:
    from lcil.perception.learned import knows_shapes

    return knows_shapes(learned)


def check_learned_reads(learned, rows: dict) -> None:
    """A ValueError naming the rows a learned detector (its folder; None: none) cannot
    read: those holding the shapes axis's objects, for one trained on cups and bins."""
    shaped = [n for n, w in rows.items() if w is not None and w.shapes]
    if learned is None or not shaped:
        return
    if not _knows_shapes(learned):
        raise ValueError(f"{learned} was trained on cups and bins only, and the {', '.join(shaped)} row(s) hold the shapes "
                         "axis's objects: train one with `lcil train-detector --shapes SHARE`, or choose other rows (--axis)")


def world_benchmark(scenes: int, out: Path, first_seed: int = 0, axes: tuple[str, ...] | None = None,
                    learned: str | Path | None = None, log=None) -> dict:
    """First frames of ``scenes`` evaluation scenes in the thesis world and under each
    axis of the varied world (``axes``: default every axis, then all at once): the
    same layouts each time, so the rows differ by the look alone. The hue detector and,
    given its folder, the learned one, with the camera's depth image and without it
    (:data:`COLOUR_ONLY`), score the same frames. ``log``: called with a line
    as each row finishes (a 600-scene row takes minutes)."""
    rows = world_rows(axes, learned)
    check_learned_reads(learned, rows)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    detectors = {"hue": hue_detector}
    if learned is not None:
        detectors[COLOUR_ONLY] = lambda calibration, world: ColourOnly(scene_detector(str(learned), calibration, world))
        detectors["learned"] = lambda calibration, world: scene_detector(str(learned), calibration, world)
    result = {"scenes": scenes, "first_seed": first_seed, "detectors": list(detectors),
              "learned": None if learned is None else str(learned), "axes": {}}
    for name, world in rows.items():
        started = time.perf_counter()
        scores = evaluate_first_frames(scenes, first_seed, world=world, detectors=detectors)
        result["axes"][name] = {d: sc.as_dict() for d, sc in scores.items()}
        result["axes"][name]["seconds"] = round(time.perf_counter() - started, 1)
        if log:
            found = ", ".join(f"{d} {sc.accuracy:.4f} found, {sc.false_positives} false positives" for d, sc in scores.items())
            log(f"{name}: {found} ({result['axes'][name]['seconds']:.0f} s)")
    (out / "metrics.json").write_text(strict_json(result, indent=2))
    (out / "per_class.md").write_text(per_class_markdown(result) + "\n")
    return result


def world_markdown(result: dict) -> str:
    """One row per world axis and detector: found (one-to-one, IoU >= 0.5, right type and
    colour), false positives, IoU."""
    lines = ["| world | detector | objects | correctly found | accuracy | false positives | mean IoU | wrong size | block yaw error p95 |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, row in result["axes"].items():
        label = name if name == "thesis" else f"varied, axis {name}"
        for d in result["detectors"]:
            m = row[d]
            yaw = m.get("yaw_error_deg")
            yaw_p95 = f"{yaw['p95']:.1f} deg" if yaw else "-"
            lines.append(f"| {label} | {d} | {m['objects']} | {m['detected']} | {m['accuracy']:.4f} | "
                         f"{m['false_positives']} | {m['mean_iou']:.3f} | {m.get('wrong_size', '-')} | {yaw_p95} |")
    return "\n".join(lines)


def per_class_markdown(result: dict) -> str:
    """One table per detector: a row per class, a column per world row; each cell the
    objects found of those on the table, and the false positives read as that class."""
    rows = list(result["axes"])
    out = []
    for d in result["detectors"]:
        classes = list(dict.fromkeys(c for row in rows for c in result["axes"][row][d]["per_class"]))
        lines = [f"{d}: found / objects (false positives)", "",
                 "| class | " + " | ".join(rows) + " |", "|---|" + "---|" * len(rows)]
        for c in classes:
            cells = []
            for row in rows:
                m = result["axes"][row][d]["per_class"].get(c)
                cells.append("-" if m is None else f"{m['found']}/{m['objects']}" + (f" ({m['false_positives']})" if m["false_positives"] else ""))
            lines.append(f"| {c} | " + " | ".join(cells) + " |")
        out.append("\n".join(lines))
    return "\n\n".join(out)


def markdown(result: dict) -> str:
    """The benchmark's tables, as BENCHMARKS.md shows them."""
    f, p, t = result["first_frames"], result["pick_starts"], result["ms_per_frame"]
    lines = ["| frames | objects | detected | accuracy | false positives | mean IoU | min IoU |", "|---|---|---|---|---|---|---|"]
    for name, m in ((f"first frame of {f['frames']} scenes", f), (f"{p['frames']} pick starts after the first", p)):
        lines.append(
            f"| {name} | {m['objects']} | {m['detected']} | {m['accuracy']:.4f} | {m['false_positives']} | "
            f"{m['mean_iou']:.3f} | {m['min_iou']:.3f} |"
        )
    lines += ["", "| action points | frames | n | median error | mean | p99 | within 3 px | max |", "|---|---|---|---|---|---|---|---|"]
    for name, m in (("first frames", f), ("pick starts", p)):
        for kind, e in m["action_points"].items():
            lines.append(
                f"| {kind} | {name} | {e['n']} | {e['median_px']:.2f} px | {e['mean_px']:.2f} px | {e['p99_px']:.2f} px | "
                f"{e['within_3px']:.4f} | {e['max_px']:.2f} px |"
            )
    lines.append(f"\ndetector: {t['mean']:.2f} ms mean, {t['p99']:.2f} ms p99, {t['max']:.2f} ms max per 240x320 frame")
    return "\n".join(lines)


@dataclass
class Snapshot:
    """One frame of a scene partway through its command, with what the detector made of it."""

    command: str
    subtasks_done: list[str]
    image: np.ndarray
    detections: list[Detection]  # in slot order, in the image's coordinates
    object_table: np.ndarray  # in the table's frame (the nominal camera's image)
    truth: list[ObjectState]  # the free objects (bins and cups outside bins)


def snapshot(seed: int, settings: DemoSettings, subtasks_done: int = 0, detector: bool | str = True) -> Snapshot:
    """Scene ``seed`` after the expert has performed its command's first ``subtasks_done``
    sub-tasks (cups in bins, the arm back home), and the detector's reading of it
    (``detector``: True for the hue detector, else a trained detector's folder)."""
    scene, command, subtasks, _ = plan_scene(seed, settings)
    done = subtasks[:subtasks_done]
    sim = settings.table_top(scene)
    try:
        perform(sim, done)
        image = sim.render()
        # The detections as the image shows them (drawn on it), the table in its own
        # frame (the nominal camera's: the two differ where the world moved the camera).
        reader = scene_detector(detector, sim.calibration(), scene.world)
        found = reader.detect(image, sim.depth() if reader.uses_depth else None)[:SLOTS]
        table, order = table_of(reader.in_table_frame(found, *image.shape[:2]))
        detections = [found[i] for i in order]
        truth = [o for _, o in sim.free_objects()]
    finally:
        sim.close()
    return Snapshot(command.text, [s.text for s in done], image, detections, table, truth)
