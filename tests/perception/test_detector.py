"""The colour detector on rendered scenes, against simulator ground truth."""

import numpy as np
import pytest

from lcil.scene.objects import ObjectSpec, SceneSpec
from lcil.scene.object_table import SLOT_FEATURES, SLOTS
from lcil.perception.detector import ColorDetector, DetectorInputError, draw
from lcil.evaluation.detection_bench import evaluate_first_frames, plot_confusion
from lcil.perception.scoring import DetectionScore, class_name, iou
from lcil.scene.sampler import sample_scene
from lcil.demos.rollout import perform
from lcil.sim import checks
from lcil.sim.expert import ExpertStep
from lcil.sim.table_top import CameraConfig, TableTop

DETECTOR = ColorDetector()


def _score(sim) -> DetectionScore:
    score = DetectionScore()
    truth = [(o.spec.class_id, tuple(o.bbox), tuple(sim.action_point(i))) for i, o in sim.free_objects()]
    found = [(d.class_id, d.bbox, d.point) for d in DETECTOR.detect(sim.render())]
    score.add(truth, found, (sim.camera.height, sim.camera.width))
    return score


def test_first_frames_of_random_scenes():
    score = evaluate_first_frames(40, first_seed=900)
    assert score.accuracy == 1.0 and score.false_positives == 0, score.confusion
    assert score.mean_iou >= 0.9 and min(score.ious) >= 0.8
    # A bin's next free slot to a fraction of a pixel (2.5 mm a pixel at 240 rows) wherever
    # it stands: its outline ends at a wall's top on one side and at its foot on the other.
    bins = np.array(score.point_errors["bin"])
    assert len(bins) >= 40 and np.median(bins) <= 0.1 and bins.max() <= 1.0, bins.max()


@pytest.mark.parametrize("size", [(240, 320), (120, 160), (320, 569)])
def test_image_sizes(size):
    sim = TableTop(sample_scene(5, split="eval"), CameraConfig(*size))
    try:
        score = _score(sim)
        assert score.accuracy == 1.0 and score.false_positives == 0
    finally:
        sim.close()


def _put_away(scene: SceneSpec, cup: int, bin_index: int):
    sim = TableTop(scene)
    perform(sim, [ExpertStep("pick", cup), ExpertStep("place", bin_index)])  # each planned from where the last ended
    assert checks.place_failure(sim, cup, bin_index) is None
    return sim


@pytest.mark.parametrize("cup_color", ["red", "blue"])
def test_a_bin_with_a_cup_inside_is_still_a_bin(cup_color):
    """The thesis's failure case: a cup placed in a bin (of its own colour, or not)
    hid the bin. The bin is detected; the cup inside is part of it, not a free cup."""
    scene = SceneSpec(
        objects=(
            ObjectSpec("cup", cup_color, 0.40, 0.20),
            ObjectSpec("cup", "green", 0.40, -0.25),
            ObjectSpec("bin", "red", 0.55, -0.05, 0.3),
        )
    )
    sim = _put_away(scene, 0, 2)
    try:
        found = DETECTOR.detect(sim.render())
        assert sorted(d.label for d in found) == ["green cup", "red bin"]
        score = _score(sim)
        assert score.accuracy == 1.0
        # The bin's action point moved on to the next free slot, not the filled one.
        assert max(score.point_errors["bin"]) <= 0.5
    finally:
        sim.close()


def test_slot_errors_measure_a_misread_slot_in_metres():
    """The scorer's slot reading: the detector's next free slot against the true one, on
    the table; a detection that sends the next cup onto the placed one is a slot pitch
    off, a cup is no bin, and a bin the detector did not find is not scored."""
    import dataclasses

    from lcil.evaluation.metrics import SLOT_MISREAD_M
    from lcil.perception.scoring import slot_errors

    scene = SceneSpec((ObjectSpec("cup", "red", 0.40, 0.20), ObjectSpec("cup", "green", 0.40, -0.25), ObjectSpec("bin", "blue", 0.55, -0.05)))
    sim = _put_away(scene, 0, 2)
    try:
        truth, _ = sim.object_table()
        found = DETECTOR.object_table(sim.render())[1]
        camera = sim.table_calibration()
        (error,) = slot_errors(truth, found, camera)
        assert error < 0.003
        # Read as if the red cup were not there: the filled slot, where the cup stands.
        cup = sim.object_state(0).position
        filled = camera.project(np.array([[cup[0], cup[1], 0.0]]))[0] / [camera.width, camera.height]
        misread = [dataclasses.replace(d, point=tuple(filled)) if d.type == "bin" else d for d in found]
        (error,) = slot_errors(truth, misread, camera)
        assert SLOT_MISREAD_M < error < 0.11  # one slot over (0.075 m) or across (0.106 m)
        assert slot_errors(truth, [d for d in found if d.type != "bin"], camera) == []
        assert slot_errors(truth[:1], found, camera) == []  # the table's first slot: a cup
    finally:
        sim.close()


def test_pick_starts_mid_command_are_not_confused():
    """At the start of each pick the arm is back home; cups already placed sit in bins."""
    from lcil.demos.rollout import DemoSettings, record_command
    from lcil.perception.scoring import table_rows

    score = DetectionScore()
    for seed in range(900, 912):
        for ep in record_command(seed, DemoSettings(split="eval")).episodes:
            if ep.action == "pick" and ep.subtask_index > 0:
                found = [(d.class_id, d.bbox, d.point) for d in DETECTOR.detect(ep.images[0])]
                score.add(table_rows(ep.object_table), found, ep.images.shape[1:3])
    assert score.frames >= 5
    assert score.accuracy == 1.0 and score.false_positives == 0, score.confusion
    # Each bin's free slot is found as the expert chose it (to a fraction of a pixel).
    assert max(score.point_errors["bin"]) <= 0.5


def test_object_table_matches_the_recorders_layout():
    sim = TableTop(sample_scene(7, split="eval"))
    try:
        table, detections = DETECTOR.object_table(sim.render())
        assert table.shape == (SLOTS, SLOT_FEATURES) and table.dtype == np.float32
        assert [int(r[0]) for r in table if r[0]] == [d.class_id for d in detections]
        for row, d in zip(table, detections):
            assert np.allclose(row[1:5], d.bbox) and np.allclose(row[5:7], d.point)
        # Size and yaw: the hue detector measures neither; the thesis world's cups are
        # large, its bins small and nothing has a grasp yaw, as the ground truth says.
        truth, _ = sim.object_table()
        assert np.array_equal(table[:, 7:], truth[:, 7:])
        assert {float(r[7]) for r in table if r[0]} == {0.0, 1.0} and not table[:, 8:].any()
    finally:
        sim.close()


def test_bad_frames_are_clear_errors():
    with pytest.raises(DetectorInputError, match="numpy array"):
        DETECTOR.detect([[1, 2, 3]])
    with pytest.raises(DetectorInputError, match=r"\(H, W, 3\)"):
        DETECTOR.detect(np.zeros((240, 320), np.uint8))
    with pytest.raises(DetectorInputError, match=r"\(H, W, 3\)"):
        DETECTOR.detect(np.zeros((240, 320, 4), np.uint8))
    with pytest.raises(DetectorInputError, match="uint8"):
        DETECTOR.detect(np.zeros((240, 320, 3), np.float32))
    with pytest.raises(DetectorInputError, match="too small"):
        DETECTOR.detect(np.zeros((8, 8, 3), np.uint8))
    assert DETECTOR.detect(np.full((240, 320, 3), 128, np.uint8)) == []  # an empty grey table


def test_scoring_arithmetic_and_plot(tmp_path):
    score = DetectionScore()
    clean = score.add(
        truth=[(1, (0.1, 0.1, 0.2, 0.2)), (7, (0.5, 0.5, 0.8, 0.8)), (2, (0.0, 0.0, 0.05, 0.05))],
        found=[(1, (0.1, 0.1, 0.2, 0.2)), (8, (0.5, 0.5, 0.8, 0.8)), (3, (0.9, 0.9, 1.0, 1.0))],
    )
    assert score.objects == 3 and score.detected == 1 and score.false_positives == 1 and not clean
    assert score.confusion[(7, 8)] == 1 and score.confusion[(2, 0)] == 1 and score.confusion[(0, 3)] == 1
    assert iou((0, 0, 1, 1), (0.5, 0, 1.5, 1)) == pytest.approx(1 / 3)
    png = plot_confusion(score, tmp_path / "c.png", "test")
    assert png.read_bytes()[:4] == b"\x89PNG"
    # A clean frame after a bad one: judged on its own objects, not the running totals.
    assert score.add(truth=[(1, (0.1, 0.1, 0.2, 0.2))], found=[(1, (0.1, 0.1, 0.2, 0.2))])
    assert not score.add(truth=[(1, (0.1, 0.1, 0.2, 0.2))], found=[(1, (0.1, 0.1, 0.2, 0.2)), (3, (0.9, 0.9, 1.0, 1.0))])
    # Per class: a wrong class is a miss of the true one (not a false positive of the other),
    # a detection matching nothing a false positive of the class it names.
    per = score.per_class()
    assert list(per) == [class_name(c) for c in (1, 2, 3, 7)]
    assert per[class_name(1)] == {"objects": 3, "found": 3, "accuracy": 1.0, "false_positives": 0, "mean_iou": 1.0}
    assert per[class_name(7)]["found"] == 0 and per[class_name(7)]["objects"] == 1 and per[class_name(2)]["accuracy"] == 0.0
    assert per[class_name(3)]["false_positives"] == 2 and per[class_name(3)]["objects"] == 0
    assert sum(m["objects"] for m in per.values()) == score.objects and sum(m["found"] for m in per.values()) == score.detected
    assert sum(m["false_positives"] for m in per.values()) == score.false_positives
    assert {c: m["found"] for c, m in score.as_dict()["per_class"].items()} == {c: m["found"] for c, m in per.items()}
    assert score.objects == 5 and score.detected == 3 and score.false_positives == 2


def test_draw_marks_each_detection():
    sim = TableTop(sample_scene(2, split="eval"))
    try:
        image = sim.render()
        _, detections = DETECTOR.object_table(image)
        drawn = draw(image, detections)
        assert drawn.shape == image.shape and drawn.dtype == np.uint8
        assert (drawn != image).any(axis=2).sum() > 100 * len(detections)
    finally:
        sim.close()
