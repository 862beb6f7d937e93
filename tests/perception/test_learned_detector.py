"""The learned detector's pipeline on a tiny model: simulator labels, training, saving and
loading, the label map's reading into objects, and lcil eval with it."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lcil.perception.learned import CLASSES, LearnedDetector, NetConfig, PixelNet, class_map
from lcil.perception.scoring import DetectionScore
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim.table_top import TableTop
from lcil.training.detector import DetectorRecipe, fit, make_data, train_detector

LCIL = str(Path(sys.executable).with_name("lcil"))
TINY = DetectorRecipe(scenes=2, steps=30, batch_size=4, crop=48, width=4, first_seed=5)


def test_segmentation_becomes_class_ids_and_distractors_background():
    seg = np.array([[-1, 0, 1], [-2, -3, 2]], dtype=np.int16)
    out = class_map(seg, {0: 3, 1: 9, 2: 7})
    assert out.tolist() == [[0, 3, 9], [0, 0, 7]]


@pytest.fixture(scope="module")
def data():
    return make_data(TINY, progress=False)


def test_the_training_set_holds_each_scenes_classes_with_the_arm_at_home_and_over_the_table(data):
    images, labels = data
    assert images.shape == (4, 120, 160, 3) and images.dtype == np.uint8 and labels.shape == (4, 120, 160)
    for k, seed in enumerate((5, 6)):
        home, posed = labels[2 * k], labels[2 * k + 1]
        assert not np.array_equal(images[2 * k], images[2 * k + 1])  # the arm moved into view
        assert set(np.unique(home)) - {0} <= set(range(1, CLASSES))
        assert (home > 0).mean() > 0.02  # objects are labelled
        assert (posed > 0).sum() <= (home > 0).sum()  # the arm only hides objects


def test_a_tiny_network_learns_saves_and_loads(data, tmp_path):
    images, labels = data
    model, losses = fit(images, labels, TINY, log=None)
    assert np.mean(losses[-5:]) < np.mean(losses[:5])  # it learns
    folder = train_detector(TINY, tmp_path / "det", progress=False)
    meta = json.loads((folder / "detector.json").read_text())
    assert meta["classes"] == CLASSES and meta["images"] == 4 and meta["recipe"]["steps"] == TINY.steps
    loaded = LearnedDetector.load(folder)
    sim = TableTop(sample_scene(3, split="eval"))
    try:
        image = sim.render()
        detector = loaded.with_calibration(sim.calibration())
        labels_map = detector.labels(image)
        assert labels_map.shape == image.shape[:2] and labels_map.min() >= 0 and labels_map.max() < CLASSES
        table, found = detector.object_table(image)
        assert table.shape == (6, 7) and len(found) <= 6
    finally:
        sim.close()


def test_a_missing_detector_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="holds no trained detector .* train one with `lcil train-detector`"):
        LearnedDetector.load(tmp_path)
    proc = subprocess.run([LCIL, "eval", "--expert", "--scenes", "2", "--detector", str(tmp_path), "--out", str(tmp_path / "e")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "no trained detector there" in proc.stderr and not (tmp_path / "e").exists()


@pytest.mark.parametrize("axis", ["clutter", "all"])
def test_a_perfect_label_map_reads_into_the_true_objects_and_slots(axis, monkeypatch):
    """The reading of a label map (components, boxes, cups in bins, free slots), given the
    simulator's own labels: what a fully trained network would hand it."""
    score = DetectionScore()
    for seed in range(4):
        scene = sample_scene(seed, SceneConfig(prefill=1.0, world=WorldConfig.preset("varied", axis)), "eval")
        sim = TableTop(scene)
        try:
            truth_map = class_map(sim.segmentation(), {i: o.class_id for i, o in enumerate(scene.objects)})
            detector = LearnedDetector(PixelNet(NetConfig(4, 2)), NetConfig(4, 2), sim.calibration())
            monkeypatch.setattr(detector, "labels", lambda image, m=truth_map: m)
            truth = [(o.spec.class_id, tuple(o.bbox), tuple(sim.action_point(i))) for i, o in sim.free_objects()]
            found = [(d.class_id, d.bbox, d.point) for d in detector.detect(sim.render())]
            score.add(truth, found, (sim.camera.height, sim.camera.width))
        finally:
            sim.close()
    assert score.accuracy == 1.0 and score.false_positives == 0, score.confusion
    bins = np.array(score.point_errors["bin"])
    assert len(bins) >= 4 and bins.max() <= 2.0  # pixels from the true next free slot, cups in the bins
