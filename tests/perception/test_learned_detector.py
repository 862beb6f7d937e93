"""The learned detector's pipeline on a tiny model: simulator labels, training, saving and
loading, the label map's reading into objects, and lcil eval with it."""

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lcil.perception.learned import CLASSES, THESIS_CLASSES, LearnedDetector, NetConfig, PixelNet, class_map
from lcil.perception.detector import table_of
from lcil.perception.scoring import DetectionScore
from lcil.scene.object_table import SIZE_FIELD, SLOT_FEATURES, SLOTS
from lcil.scene.objects import DEFAULT_SIZE, SIZES
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim.table_top import TableTop
from lcil.training.detector import (
    DISTRACTOR,
    DetectorRecipe,
    _crops,
    _photometric,
    _recolour,
    _shadows,
    _fill_openings,
    class_weights,
    fit,
    load_frames,
    make_data,
    save_frames,
    train_detector,
)

LCIL = str(Path(sys.executable).with_name("lcil"))
TINY = DetectorRecipe(scenes=2, steps=30, batch_size=4, crop=48, width=4, first_seed=5)


def test_segmentation_becomes_class_ids_and_distractors_background():
    seg = np.array([[-1, 0, 1], [-2, -3, 2]], dtype=np.int16)
    out = class_map(seg, {0: 3, 1: 9, 2: 7})
    assert out.tolist() == [[0, 3, 9], [0, 0, 7]]
    assert class_map(seg, {0: 3, 1: 9, 2: 7}, DISTRACTOR).tolist() == [[0, 3, 9], [DISTRACTOR, DISTRACTOR, 7]]


def test_class_weights_count_distractors_as_background_and_weigh_rare_classes_up():
    labels = np.zeros((1, 10, 10), dtype=np.uint8)
    labels[0, :2] = DISTRACTOR  # 20 distractor pixels, 70 table
    labels[0, 2, :] = 3  # 10 pixels of class 3
    w = class_weights(labels, CLASSES)
    assert w.shape == (CLASSES,) and w[0] == 1.0
    assert w[3] == pytest.approx(np.sqrt(90 / 10))  # table and distractors together are the background
    assert (np.delete(w, 3) == 1.0).all()  # classes never seen keep weight 1


def test_focused_crops_centre_on_objects_and_distractors():
    images = np.zeros((3, 60, 80, 3), dtype=np.uint8)
    labels = np.zeros((3, 60, 80), dtype=np.uint8)
    labels[:, 40:44, 70:74] = DISTRACTOR
    rng = np.random.default_rng(0)
    _, focused = _crops(images, labels, 16, 64, rng, focus=1.0)
    assert all((crop == DISTRACTOR).any() for crop in focused)  # every crop shows the one thing there is
    _, random = _crops(images, labels, 16, 64, rng, focus=0.0)
    assert np.mean([(crop == DISTRACTOR).any() for crop in random]) < 0.5


def test_recolouring_turns_only_the_distractors_hue():
    import torch

    x = torch.zeros(2, 3, 4, 4)
    x[:, 0] = 0.8  # a red frame, in [-1, 1]
    hard = torch.zeros(2, 4, 4, dtype=torch.bool)
    hard[:, :2] = True  # the top half is a distractor
    out = _recolour(x, hard, np.random.default_rng(1), share=1.0)
    assert torch.equal(out[:, :, 2:], x[:, :, 2:])  # objects and table keep their colours
    assert (out[:, :, :2] - x[:, :, :2]).abs().amax() > 0.1  # the distractor took another hue
    assert out.min() >= -1 and out.max() <= 1 and torch.equal(x[:, 0], torch.full((2, 4, 4), 0.8))  # input untouched
    assert torch.equal(_recolour(x, hard, np.random.default_rng(1), share=0.0), x)


def _drawn_cup(opening: bool) -> tuple[np.ndarray, np.ndarray]:
    """A 24x24 crop holding one red cup (class 1) on grey: a lit rim, and, with
    ``opening``, a shaded inside."""
    import cv2

    image = np.full((24, 24, 3), 120, dtype=np.uint8)
    label = np.zeros((24, 24), dtype=np.uint8)
    cv2.circle(image, (12, 12), 7, (220, 30, 30), -1)
    cv2.circle(label, (12, 12), 7, 1, -1)
    if opening:
        cv2.circle(image, (12, 12), 4, (90, 10, 10), -1)
    return image, label


def test_solid_cups_fill_the_opening_with_the_rim_and_become_distractors():
    open_cup, label = _drawn_cup(opening=True)
    images, labels = np.stack([open_cup, open_cup]), np.stack([label, label])
    out, out_labels = _fill_openings(images, labels, np.random.default_rng(0), solid=1.0)
    cup = label == 1
    assert (out_labels[:, cup] == DISTRACTOR).all() and (out_labels[:, ~cup] == 0).all()
    assert (out[:, 12, 12] == (220, 30, 30)).all()  # the opening took the rim's colour
    assert (out[:, ~cup] == 120).all()  # the table untouched
    assert (images[0, 12, 12] == (90, 10, 10)).all() and (labels == label).all()  # inputs untouched
    # A cup showing no opening stays a cup; a share of 0 changes nothing.
    flat, flat_label = _drawn_cup(opening=False)
    kept, kept_labels = _fill_openings(flat[None], flat_label[None], np.random.default_rng(0), solid=1.0, faint=0.0)
    assert (kept == flat).all() and (kept_labels == flat_label).all()
    none, none_labels = _fill_openings(images, labels, np.random.default_rng(0), solid=0.0, faint=0.0)
    assert (none == images).all() and (none_labels == labels).all()


def test_faint_openings_are_brightened_part_way_and_stay_cups():
    """A low light lights a cup's inner wall: the opening shows faint, and it is still a cup."""
    from lcil.training.detector import FAINT_OPENING

    open_cup, label = _drawn_cup(opening=True)
    images, labels = np.stack([open_cup] * 50), np.stack([label] * 50)
    out, out_labels = _fill_openings(images, labels, np.random.default_rng(0), solid=0.0, faint=1.0)
    assert (out_labels == labels).all()  # cups stay cups
    red = out[:, 12, 12, 0].astype(float)  # the opening's red, 90 before, the rim's 220
    share = (red - 90) / (220 - 90)
    assert share.min() >= FAINT_OPENING[0] - 0.01 and share.max() <= FAINT_OPENING[1] + 0.01 and share.std() > 0.05
    assert (out[:, 12, 2] == 120).all() and (out[:, 12, 6] == (220, 30, 30)).all()  # table and rim untouched
    # Both shares at once: a solid share of the crops, a faint share of the rest.
    mixed, mixed_labels = _fill_openings(images, labels, np.random.default_rng(1), solid=0.4, faint=0.4)
    solid = (mixed_labels == DISTRACTOR).any(axis=(1, 2))
    faint = ~solid & (mixed[:, 12, 12, 0] != 90)
    assert 10 <= solid.sum() <= 30 and 10 <= faint.sum() <= 30 and (mixed[solid, 12, 12] == (220, 30, 30)).all()


def test_photometric_gain_reaches_the_brightness_range_it_is_given():
    import torch

    x = torch.zeros(4000, 3, 1, 1)  # mid grey, 0.5 in [0, 1]
    out = (_photometric(x, np.random.default_rng(0), brightness=(0.45, 1.35)) + 1.0) / 2.0
    green = out[:, 1, 0, 0] / 0.5  # the temperature leaves green alone; the balance moves it +-8 %
    assert green.min() < 0.45 * 1.0 and green.min() > 0.45 * 0.92 - 1e-6
    assert green.max() > 1.35 * 1.0 and green.max() < 1.35 * 1.08 + 1e-6


def test_shadows_only_darken_part_of_a_crop():
    import torch

    x = torch.full((16, 3, 32, 32), 0.2)
    out = _shadows(x, np.random.default_rng(3), share=1.0)
    ratio = (out + 1.0) / (x + 1.0)
    assert torch.equal(x, torch.full((16, 3, 32, 32), 0.2))  # input untouched
    assert (ratio <= 1.0 + 1e-6).all() and (ratio.amin(dim=(1, 2, 3)) < 0.8).all()  # every crop has a shadow
    assert ((ratio > 0.99).flatten(1).any(1)).all()  # and a lit part
    assert torch.equal(ratio[:, 0], ratio[:, 2])  # a shadow darkens every channel alike
    assert torch.equal(_shadows(x, np.random.default_rng(3), share=0.0), x)


def test_frames_are_kept_and_reused_only_for_the_same_render_settings(tmp_path):
    images = np.zeros((2, 6, 8, 3), dtype=np.uint8)
    labels = np.ones((2, 6, 8), dtype=np.uint8)
    path = tmp_path / "frames.npz"
    save_frames(path, images, labels, TINY)
    again, lab = load_frames(path, replace(TINY, steps=999, width=8))  # fitting settings may differ
    assert again.shape == images.shape and (lab == 1).all()
    with pytest.raises(ValueError, match="scenes 2 \\(wanted 3\\)"):
        load_frames(path, replace(TINY, scenes=3))


@pytest.fixture(scope="module")
def data():
    return make_data(TINY, progress=False)


def test_the_training_set_holds_each_scenes_classes_with_the_arm_at_home_and_over_the_table(data):
    images, labels = data
    assert images.shape == (4, 120, 160, 3) and images.dtype == np.uint8 and labels.shape == (4, 120, 160)
    for k, seed in enumerate((5, 6)):
        home, posed = labels[2 * k], labels[2 * k + 1]
        assert not np.array_equal(images[2 * k], images[2 * k + 1])  # the arm moved into view
        assert set(np.unique(home)) - {0, DISTRACTOR} <= set(range(1, CLASSES))
        assert (home > 0).mean() > 0.02  # objects are labelled
        assert (posed > 0).sum() <= (home > 0).sum()  # the arm only hides objects and distractors


def test_a_tiny_network_learns_saves_and_loads(data, tmp_path):
    images, labels = data
    model, losses = fit(images, labels, TINY, log=None)
    assert np.mean(losses[-5:]) < np.mean(losses[:5])  # it learns
    folder = train_detector(TINY, tmp_path / "det", progress=False)
    meta = json.loads((folder / "detector.json").read_text())
    assert meta["classes"] == THESIS_CLASSES and meta["images"] == 4 and meta["recipe"]["steps"] == TINY.steps  # no shapes share
    kept = folder / "frames.npz"
    assert kept.is_file()  # a second fit needs no rendering
    again = train_detector(replace(TINY, steps=5), tmp_path / "det2", progress=False, frames=kept)
    assert json.loads((again / "detector.json").read_text())["frames"] == str(kept)
    with pytest.raises(FileNotFoundError, match="no rendered frames there"):
        train_detector(TINY, tmp_path / "det3", progress=False, frames=tmp_path / "none.npz")
    loaded = LearnedDetector.load(folder)
    sim = TableTop(sample_scene(3, split="eval"))
    try:
        image = sim.render()
        detector = loaded.with_calibration(sim.calibration())
        labels_map = detector.labels(image)
        assert labels_map.shape == image.shape[:2] and labels_map.min() >= 0 and labels_map.max() < THESIS_CLASSES
        table, found = detector.object_table(image)
        assert table.shape == (SLOTS, SLOT_FEATURES) and len(found) <= SLOTS
    finally:
        sim.close()


def test_a_missing_detector_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="holds no trained detector .* train one with `lcil train-detector`"):
        LearnedDetector.load(tmp_path)
    proc = subprocess.run([LCIL, "eval", "--expert", "--scenes", "2", "--detector", str(tmp_path), "--out", str(tmp_path / "e")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "no trained detector there" in proc.stderr and not (tmp_path / "e").exists()


@pytest.mark.parametrize("axis", ["lighting", "table", "camera", "clutter", "looks"])
@pytest.mark.parametrize("depth", [False, True])
def test_a_perfect_label_map_reads_into_the_true_objects_and_slots(axis, depth, monkeypatch):
    """The reading of a label map (components, boxes, cups in bins, free slots), given the
    simulator's own labels: what a fully trained network would hand it; with the depth
    image too (its rims agree with every true cup, its slots with the bins' contents)."""
    score = DetectionScore()
    for seed in range(4):
        scene = sample_scene(seed, SceneConfig(prefill=1.0, world=WorldConfig.preset("varied", axis)), "eval")
        sim = TableTop(scene)
        try:
            truth_map = class_map(sim.segmentation(), {i: o.class_id for i, o in enumerate(scene.objects)})
            detector = LearnedDetector(PixelNet(NetConfig(4, 2)), NetConfig(4, 2), sim.calibration())
            monkeypatch.setattr(detector, "labels", lambda image, m=truth_map: m)
            truth = [(o.spec.class_id, tuple(o.bbox), tuple(sim.action_point(i))) for i, o in sim.free_objects()]
            detections = detector.detect(sim.render(), sim.depth() if depth else None)
            found = [(d.class_id, d.bbox, d.point) for d in detections]
            score.add(truth, found, (sim.camera.height, sim.camera.width))
            # No shapes axis: every object at its type's default size, as the recorded
            # tables hold them (an outline measured a few mm small is no small cup).
            assert all(d.size is None and d.yaw is None for d in detections)
            table, order = table_of(detections)
            assert table[: len(order), SIZE_FIELD].tolist() == [SIZES.index(DEFAULT_SIZE[detections[j].type]) for j in order]
        finally:
            sim.close()
    assert score.accuracy == 1.0 and score.false_positives == 0, score.confusion
    bins = np.array(score.point_errors["bin"])
    assert len(bins) >= 4 and bins.max() <= 2.0  # pixels from the true next free slot, cups in the bins


def test_a_shadow_on_an_empty_slot_leaves_it_free(monkeypatch):
    """A slot is taken by a cup standing there, not by floor the network calls
    background (a shadow, a wall's shade): the simulator's labels with the floor around
    every slot of an empty bin blanked still give the true next free slot."""
    import cv2

    from lcil.perception.detector import slot_centres

    sim = TableTop(sample_scene(2, split="eval"))
    try:
        truth_map = class_map(sim.segmentation(), {i: o.class_id for i, o in enumerate(sim.scene.objects)})
        detector = LearnedDetector(PixelNet(NetConfig(4, 2)), NetConfig(4, 2), sim.calibration())
        camera = sim.calibration()
        shaded = truth_map.copy()
        bins = [(i, o) for i, o in enumerate(sim.objects()) if o.spec.type == "bin"]
        for i, o in bins:
            x1, y1, x2, y2 = (np.array(o.bbox) * [320, 240, 320, 240]).astype(int)
            points = np.argwhere(truth_map[y1:y2, x1:x2] == o.spec.class_id)[:, ::-1] + [x1, y1]
            _, slots, radius = slot_centres(cv2.convexHull(points.astype(np.int32)), camera)
            for p in slots:  # half of each slot's disc turns background
                r, c = int(p[1]), int(p[0])
                shaded[r - radius : r + 1, c - radius : c + radius + 1] = 0
        monkeypatch.setattr(detector, "labels", lambda image: shaded)
        found = {d.class_id: d.point for d in detector.detect(sim.render()) if d.type == "bin"}
        for i, o in bins:
            assert np.allclose(found[o.spec.class_id], sim.action_point(i), atol=2.0 / 320), (o.spec, found)
    finally:
        sim.close()


def test_a_thin_strip_or_a_speck_in_an_object_class_is_no_object(monkeypatch):
    """What a network may label in passing (a shadow's edge as a bin, a highlight as a
    cup) is read as nothing: no bin from a one-pixel line, no cup from a fifth of one."""
    sim = TableTop(sample_scene(3, split="eval"))
    try:
        detector = LearnedDetector(PixelNet(NetConfig(4, 2)), NetConfig(4, 2), sim.calibration())
        labels = np.zeros((240, 320), dtype=np.int64)
        bin_class, cup_class = 1 + 6 * 1 + 2, 1 + 3
        labels[100, 40:200] = bin_class  # a line as long as two bins
        labels[30:33, 250:253] = cup_class  # 9 pixels where a cup covers ~450
        monkeypatch.setattr(detector, "labels", lambda image: labels)
        assert detector.detect(sim.render()) == []
        labels[150:166, 250:266] = cup_class  # a cup-sized blob is one
        assert [(d.type, d.class_id) for d in detector.detect(sim.render())] == [("cup", cup_class)]
    finally:
        sim.close()


def test_a_perfect_label_map_of_the_shapes_axis_reads_into_types_sizes_and_yaws(monkeypatch):
    """Blocks and cylinders are classes of their own; the size class and a block's yaw
    come from the outline's top face: all right on the simulator's own labels."""
    import math

    from lcil.scene.robot import grasp_turn

    score, turns = DetectionScore(), []
    for seed in range(6):
        scene = sample_scene(seed, SceneConfig(world=WorldConfig("varied", ("shapes", "camera"))), "eval")
        sim = TableTop(scene)
        try:
            truth_map = class_map(sim.segmentation(), {i: o.class_id for i, o in enumerate(scene.objects)})
            detector = LearnedDetector(PixelNet(NetConfig(4, 2)), NetConfig(4, 2), sim.calibration(), shapes=True)
            monkeypatch.setattr(detector, "labels", lambda image, m=truth_map: m)
            truth = [(o.spec.class_id, tuple(o.bbox), tuple(sim.action_point(i)), o.spec.size,
                      math.atan2(o.xmat[1, 0], o.xmat[0, 0]) if o.spec.type == "block" else None)
                     for i, o in sim.free_objects()]
            detections = detector.detect(sim.render())
            found = [(d.class_id, d.bbox, d.point, d.size, d.yaw) for d in detections]
            score.add(truth, found, (sim.camera.height, sim.camera.width))
            # A block's grasp turn (the table's turn column) from its measured yaw and
            # centre: the expert's, from the true pose, within the yaw's error.
            blocks = [o for _, o in sim.free_objects() if o.spec.type == "block"]
            for d in (d for d in detections if d.type == "block"):
                o = min(blocks, key=lambda o: math.dist(o.position[:2], d.xy))
                assert math.dist(o.position[:2], d.xy) < 0.01
                turn = grasp_turn(float(o.position[0]), float(o.position[1]), o.yaw)
                turns.append(abs(math.degrees(math.remainder(grasp_turn(*d.xy, d.yaw) - turn, math.pi))))
        finally:
            sim.close()
    assert turns and max(turns) < 8
    assert score.sized == score.objects >= 20 and score.wrong_size == 0
    assert score.accuracy == 1.0 and score.false_positives == 0, score.confusion
    assert {c for c, _ in score.confusion} & set(range(13, 25))  # blocks or cylinders among them
    assert score.yaw_errors and np.percentile(score.yaw_errors, 95) < 6


def test_a_detector_trained_before_the_shapes_axis_still_loads(tmp_path):
    """13 classes (cups and bins): read as before, its objects measured all the same."""
    import torch

    from lcil.perception.learned import CONFIG_FILE, WEIGHTS_FILE

    config = NetConfig(4, 2, THESIS_CLASSES)
    torch.save(PixelNet(config).state_dict(), tmp_path / WEIGHTS_FILE)
    (tmp_path / CONFIG_FILE).write_text(json.dumps({"width": 4, "scale": 2, "classes": THESIS_CLASSES}))
    loaded = LearnedDetector.load(tmp_path)
    assert loaded.config.classes == THESIS_CLASSES == 13 and CLASSES == 25
    (tmp_path / CONFIG_FILE).write_text(json.dumps({"width": 4, "scale": 2, "classes": 7}))
    with pytest.raises(ValueError, match="labels 7 classes"):
        LearnedDetector.load(tmp_path)


def test_a_wrong_size_is_not_found_and_a_yaw_error_is_kept():
    score = DetectionScore()
    box = (0.1, 0.1, 0.2, 0.2)
    score.add([(13, box, (0.15, 0.15), "large", 0.1)], [(13, box, (0.15, 0.15), "small", 0.1)])
    assert score.detected == 0 and score.wrong_size == 1 and score.false_positives == 0
    score.add([(13, box, (0.15, 0.15), "large", 0.1)], [(13, box, (0.15, 0.15), "large", 0.1 + math.pi + 0.05)])
    assert score.detected == 1 and score.yaw_errors == pytest.approx([math.degrees(0.05)])
    assert score.as_dict()["sized_objects"] == 2


def test_a_shapes_share_labels_every_type_and_trains_a_network_for_them(tmp_path):
    """``--shapes``: some scenes hold blocks and cylinders, labelled with their own class
    ids; the network then has a class for each (25), and what it finds carries a size."""
    recipe = replace(TINY, shapes=0.8, first_seed=5)
    images, labels = make_data(recipe, progress=False)
    assert set(np.unique(labels)) & set(range(13, 25))  # scene 5 holds a block and two cylinders
    folder = train_detector(recipe, tmp_path / "det", progress=False)
    assert json.loads((folder / "detector.json").read_text())["classes"] == CLASSES
    loaded = LearnedDetector.load(folder)
    sim = TableTop(sample_scene(5, SceneConfig(world=WorldConfig("varied", ("shapes",))), "eval"))
    try:
        found = loaded.with_calibration(sim.calibration(), shapes=True).detect(sim.render())
        assert all(d.size in ("small", "large") for d in found)  # measured, however few a tiny net finds
    finally:
        sim.close()
    with pytest.raises(ValueError, match="rendered for other settings"):
        load_frames(folder / "frames.npz", replace(recipe, shapes=0.3))


def test_the_detector_bench_scores_both_detectors_on_the_same_frames_row_by_row(tmp_path):
    """``lcil bench detector --world varied``: the thesis row, then the axis asked for,
    the hue detector and a learned one (here an untrained network), with the depth image
    and without it, on the same frames, each row reported as it finishes."""
    import torch

    from lcil.perception.learned import CONFIG_FILE, WEIGHTS_FILE

    det = tmp_path / "det"
    det.mkdir()
    config = NetConfig(width=4, classes=THESIS_CLASSES)
    torch.save(PixelNet(config).state_dict(), det / WEIGHTS_FILE)
    (det / CONFIG_FILE).write_text(json.dumps(config.to_dict()))
    proc = subprocess.run([LCIL, "bench", "detector", "--world", "varied", "--axis", "lighting", "--scenes", "2",
                           "--learned", str(det), "--out", str(tmp_path / "b")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = json.loads((tmp_path / "b" / "metrics.json").read_text())["axes"]
    assert list(rows) == ["thesis", "lighting"]
    for name, row in rows.items():
        assert row["hue"]["objects"] == row["learned"]["objects"] == row["learned, colour only"]["objects"] > 0  # the same frames
        line = next(x for x in proc.stderr.splitlines() if x.startswith(f"{name}: "))
        assert f"hue {row['hue']['accuracy']:.4f} found" in line and "learned" in line
    assert rows["thesis"]["hue"]["accuracy"] == 1.0  # the hue detector's own world
    for row in rows.values():  # per class, adding up to the row's figures
        for d in ("hue", "learned"):
            per = row[d]["per_class"]
            assert sum(m["objects"] for m in per.values()) == row[d]["objects"]
            assert sum(m["found"] for m in per.values()) == row[d]["detected"]
            assert sum(m["false_positives"] for m in per.values()) == row[d]["false_positives"]
    table = (tmp_path / "b" / "per_class.md").read_text()
    assert "learned, colour only: found / objects" in table and "| thesis | lighting |" in table
    some_class = next(iter(rows["thesis"]["hue"]["per_class"]))
    assert f"| {some_class} |" in table


@pytest.mark.parametrize("flags, message", [
    (["--scale", "3"], "--scale shrinks the camera's 240x320 image by 1, 2 or 4"),
    (["--crop", "8"], "--crop must be at least 16 pixels"),
    (["--steps", "0"], "--steps must be at least 1"),
    (["--shapes", "0.9"], "--shapes is a share of the scenes in [0, 0.8]"),
])
def test_train_detector_refuses_bad_settings_before_any_work(flags, message, tmp_path):
    proc = subprocess.run([LCIL, "train-detector", "--out", str(tmp_path / "d"), *flags], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "d").exists()
