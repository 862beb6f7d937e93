"""The object table is in the nominal camera's image whatever the world does to the camera:
the recorder's ground truth, the detector's table and the runner's positions agree on it,
the thesis world converts nothing, and the log's boxes are drawn where the image shows them."""

from dataclasses import replace

import numpy as np
import pytest

from lcil.control.world import scene_objects
from lcil.demos.rollout import DemoSettings, record_command
from lcil.perception.detector import ColorDetector
from lcil.perception.scoring import iou
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.table_frame import move_points, move_table, same_camera
from lcil.scene.world import WorldConfig
from lcil.sim.table_top import CameraConfig, TableTop

CAMERA = CameraConfig()  # the detector's own image size: boxes a few pixels wide at 96 x 128
MOVED = SceneConfig(world=WorldConfig.preset("varied", "camera"))


def _matches(truth: np.ndarray, table: np.ndarray):
    """(truth row, best row of the same class) for every truth row found at IoU >= 0.5."""
    out = []
    for row in truth[truth[:, 0] > 0]:
        same = [r for r in table if r[0] == row[0]]
        if same:
            best = max(same, key=lambda r: iou(row[1:5], r[1:5]))
            if iou(row[1:5], best[1:5]) >= 0.5:
                out.append((row, best))
    return out


@pytest.mark.parametrize("seed", [1, 4])
def test_a_moved_cameras_ground_truth_table_is_the_nominal_cameras(seed):
    """Same layout with and without the jitter: the same table, though the images (and the
    objects' image boxes) differ."""
    moved, nominal = TableTop(sample_scene(seed, MOVED, "eval"), CAMERA), None
    try:
        assert moved.scene.world.camera is not None
        nominal = TableTop(replace(moved.scene, world=None), CAMERA)
        a, objects_a = moved.object_table()
        b, objects_b = nominal.object_table()
        assert objects_a == objects_b and np.allclose(a, b, atol=1e-5)
        image_boxes = np.array([o.bbox for _, o in moved.free_objects()])
        nominal_boxes = np.array([o.bbox for _, o in nominal.free_objects()])
        assert np.abs(image_boxes - nominal_boxes).max() * CAMERA.width > 2.0  # the image did move
    finally:
        moved.close()
        if nominal is not None:
            nominal.close()


def test_the_detectors_table_under_a_moved_camera_is_the_ground_truths():
    """The hue detector reads the moved camera's image through its calibration: its table's
    action points land within a pixel of the ground truth's, where the image's own would be
    several pixels (a bin's slot up to tens) away."""
    errors, image_errors, ious = {"cup": [], "bin": []}, [], []
    for seed in range(6):
        sim = TableTop(sample_scene(seed, MOVED, "eval"), CAMERA)
        try:
            detector = ColorDetector(calibration=sim.calibration())
            image = sim.render()
            truth, _ = sim.object_table()
            table, found = detector.object_table(image)
            pairs = _matches(truth, table)
            assert len(pairs) >= (truth[:, 0] > 0).sum() - 1  # the hue detector may miss one
            for row, best in pairs:
                kind = "cup" if row[0] <= 6 else "bin"
                errors[kind].append(np.hypot((row[5] - best[5]) * CAMERA.width, (row[6] - best[6]) * CAMERA.height))
                ious.append(iou(row[1:5], best[1:5]))
            raw = {d.class_id: d for d in detector.detect(image)}
            for row, _ in pairs:
                d = raw.get(int(row[0]))
                if d is not None and row[0] > 6:
                    image_errors.append(np.hypot((row[5] - d.point[0]) * CAMERA.width, (row[6] - d.point[1]) * CAMERA.height))
            assert [d.class_id for d in found] == [int(r[0]) for r in table[: len(found)]]  # slot order
        finally:
            sim.close()
    assert max(errors["cup"]) < 1.5 and max(errors["bin"]) < 1.0, errors
    assert min(ious) > 0.7
    assert np.median(image_errors) > 3.0  # what the table would be off by without the conversion


def test_under_the_nominal_camera_nothing_is_converted():
    sim = TableTop(sample_scene(3, split="eval"), CAMERA)
    try:
        detector = ColorDetector(calibration=sim.calibration())
        image = sim.render()
        assert same_camera(sim.calibration(), sim.table_calibration())
        assert detector.table_detections(image) == detector.detect(image)
        table = sim.object_table()[0]
        assert np.array_equal(move_table(table, sim.calibration(), sim.table_calibration()), table)
    finally:
        sim.close()


def test_moving_points_through_the_table_plane_goes_back_exactly():
    sim = TableTop(sample_scene(2, MOVED, "eval"), CAMERA)
    try:
        moved, nominal = sim.calibration(), sim.table_calibration()
        assert not same_camera(moved, nominal)
        points = np.random.default_rng(0).uniform(0.1, 0.9, size=(20, 2))
        there = move_points(points, 0.0, nominal, moved)
        assert np.allclose(move_points(there, 0.0, moved, nominal), points, atol=1e-9)
        assert np.abs(there - points).max() * CAMERA.width > 2.0
    finally:
        sim.close()


def test_the_runner_places_the_objects_through_the_nominal_camera():
    """The parser's positions from the table: within the cup's parallax of where the
    objects stand, under a moved camera as under the nominal one."""
    for seed in (0, 6):
        sim = TableTop(sample_scene(seed, MOVED, "eval"), CAMERA)
        try:
            table, objects = sim.object_table()
            seen = scene_objects(table, sim.table_calibration())
            for obj, k in zip(seen, objects):
                spec = sim.scene.objects[k]
                assert np.hypot(obj.xy[0] - spec.x, obj.xy[1] - spec.y) < 0.02, (seed, spec)
        finally:
            sim.close()


def test_the_logs_boxes_are_drawn_where_the_moved_image_shows_the_objects(tmp_path):
    from mcap.reader import make_reader

    from recorders.mcap_log import decode_message, write_log

    settings = DemoSettings(scene=MOVED, camera=CameraConfig(96, 128), split="eval")
    record = record_command(6, settings)  # a scene whose camera moved by several pixels
    assert record.scene.world.camera is not None
    path = write_log(record, tmp_path / "scene.mcap", encoding="json")
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if channel.topic == "/camera/top/objects":
                boxes = decode_message(schema, channel, message.data)["points"]
                break
    # The first frame's boxes against the objects' boxes in the image itself.
    sim = settings.table_top(record.scene)
    try:
        truth = [o.bbox * np.array([128, 96, 128, 96]) for _, o in sim.free_objects()]
    finally:
        sim.close()
    drawn = [(min(p["x"] for p in b["points"]), min(p["y"] for p in b["points"]),
              max(p["x"] for p in b["points"]), max(p["y"] for p in b["points"])) for b in boxes]
    assert len(drawn) == len(truth)
    centre = lambda b: np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])  # noqa: E731
    for box in truth:
        assert min(np.abs(centre(box) - centre(d)).max() for d in drawn) < 0.5  # pixels


def test_a_varied_recording_gives_the_policy_what_the_thesis_world_does():
    """An axis changes how a scene looks, never its layout or the expert's motion, and the
    table no longer moves with the camera: every column the policy reads is the thesis
    world's, bit for bit (so 2,000 varied episodes train the thesis world's checkpoint)."""
    camera = CameraConfig(96, 128)
    for seed in (0, 3):
        varied = record_command(seed, DemoSettings(scene=SceneConfig(world=WorldConfig.preset("varied", "looks")), camera=camera))
        thesis = record_command(seed, DemoSettings(camera=camera))
        assert varied.scene.world.camera is not None and varied.command == thesis.command
        assert len(varied.episodes) == len(thesis.episodes) > 0
        for a, b in zip(varied.episodes, thesis.episodes):
            assert np.array_equal(a.object_table, b.object_table)
            assert np.array_equal(a.states, b.states) and np.array_equal(a.actions, b.actions)
            assert a.target_slot == b.target_slot and np.array_equal(a.target_mask, b.target_mask)
            assert not np.array_equal(a.images, b.images)
