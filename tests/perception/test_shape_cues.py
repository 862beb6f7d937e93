"""The hue detector on the shapes axis (lcil.perception.shape_cues): a graspable's type from
its top face's proportions and a cup's inner wall, its size class and a block's yaw, and a
bin's size and slots, on real renders of seeded scenes."""

import math

import numpy as np
import pytest

from lcil.perception.detector import ColorDetector, DetectorInputError
from lcil.perception.select import scene_detector
from lcil.perception.shape_cues import read_graspable
from lcil.scene.objects import ObjectSpec, SceneSpec
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim.table_top import CameraConfig, TableTop

CAMERA = CameraConfig(240, 320)


def _detect(scene, detector=None):
    sim = TableTop(scene, CAMERA)
    try:
        reader = detector or ColorDetector(calibration=sim.calibration(), shapes=True)
        return sim, reader.detect(sim.render()), [sim.object_state(i) for i in range(len(scene.objects))], \
            [sim.action_point(i) for i in range(len(scene.objects))]
    finally:
        sim.close()


def _match(found, state):
    """The detection whose box centre lies nearest the object's projected box centre."""
    cx, cy = (state.bbox[0] + state.bbox[2]) / 2, (state.bbox[1] + state.bbox[3]) / 2
    return min(found, key=lambda d: math.hypot((d.bbox[0] + d.bbox[2]) / 2 - cx, (d.bbox[1] + d.bbox[3]) / 2 - cy))


@pytest.mark.parametrize("x, y", [(0.5, 0.0), (0.34, 0.3), (0.64, -0.3)])
def test_every_shape_and_size_reads_as_itself_below_and_far_from_the_camera(x, y):
    """(0.5, 0) lies straight below the camera, where a cup's inner wall is seen edge-on;
    the corners see a 6 cm object's side from 25 degrees off its axis."""
    for t in ("cup", "cylinder", "block"):
        for size in ("small", "large"):
            yaw = 0.7 if t == "block" else 0.0
            _, found, (state,), _ = _detect(SceneSpec(objects=(ObjectSpec(t, "blue", x, y, yaw, size),), seed=0))
            assert len(found) == 1, (t, size, found)
            d = found[0]
            assert (d.type, d.color, d.size) == (t, "blue", size)
            if t == "block":
                true_yaw = math.atan2(state.xmat[1, 0], state.xmat[0, 0])
                assert abs(math.degrees(math.remainder(d.yaw - true_yaw, math.pi))) < 4
                assert math.dist(d.xy, state.position[:2]) < 0.003
            else:
                assert d.yaw is None and d.xy is None


def test_a_large_block_lying_diagonally_is_no_thin_bin():
    """Its outline spans as far as a bin's gate; its width tells it is no bin."""
    scene = SceneSpec(objects=(ObjectSpec("block", "red", 0.45, 0.31, math.pi / 4, "large"),), seed=0)
    _, found, _, _ = _detect(scene)
    assert [(d.type, d.size) for d in found] == [("block", "large")]


def test_seeded_shapes_scenes_find_every_object_at_its_size():
    world = WorldConfig("varied", ("shapes",))
    n, yaw_errors = 0, []
    for seed in range(8):
        scene = sample_scene(seed, SceneConfig(world=world), "eval")
        _, found, states, _ = _detect(scene)
        assert len(found) == len(scene.objects), seed
        for o, state in zip(scene.objects, states):
            d = _match(found, state)
            assert (d.type, d.color, d.size) == (o.type, o.color, o.size), (seed, o, d)
            if o.type == "block":
                yaw_errors.append(abs(math.degrees(math.remainder(d.yaw - state.yaw, math.pi))))
            n += 1
    assert n >= 30 and yaw_errors and max(yaw_errors) < 6


@pytest.mark.parametrize("size", ["small", "large"])
def test_a_bins_next_free_slot_lies_where_its_size_has_it(size):
    """A large bin's slots lie 7.5 mm further out than a small one's; with a cup in the
    slot nearest the base the next one is chosen."""
    bin_ = ObjectSpec("bin", "green", 0.5, 0.1, 0.3, size)
    sim = TableTop(SceneSpec(objects=(bin_,), seed=0), CAMERA)
    try:
        slot_xy = bin_.bin_slot_xy(sim.free_slot(0))
    finally:
        sim.close()
    cup = ObjectSpec("cup", "red", *slot_xy, 0.0, "small")
    for objects in ((bin_,), (bin_, cup)):
        sim, found, _, points = _detect(SceneSpec(objects=objects, seed=0))
        (d,) = [d for d in found if d.type == "bin"]
        assert d.size == size
        px = np.array(d.point) * [CAMERA.width, CAMERA.height]
        assert np.linalg.norm(px - np.array(points[0]) * [CAMERA.width, CAMERA.height]) < 1.5


def test_the_thesis_world_reads_the_same_with_or_without_the_shape_cues():
    """Its cups are large cups and its bins small bins to the shape cues too; without them
    (the thesis world's detector) every detection carries no measured size."""
    for seed in range(6):
        scene = sample_scene(seed, split="eval")
        sim, plain, _, _ = _detect(scene, ColorDetector())
        _, sized, _, _ = _detect(scene)
        assert [(d.type, d.color, d.bbox, d.point) for d in plain] == [(d.type, d.color, d.bbox, d.point) for d in sized]
        assert {d.size for d in plain} == {None}
        assert {(d.type, d.size) for d in sized} <= {("cup", "large"), ("bin", "small")}


def test_the_scenes_world_switches_the_cues_on():
    assert not scene_detector(True, None).shapes
    assert not scene_detector("hue", None, WorldConfig.preset("varied", "lighting")).shapes
    assert scene_detector(True, None, WorldConfig("varied", ("shapes",))).shapes
    assert scene_detector(True, None, sample_scene(0, SceneConfig(world=WorldConfig("varied", ("shapes",))), "eval").world).shapes


def test_mismatched_pixels_and_values_are_a_clear_error():
    from lcil.sim.camera import top_camera

    with pytest.raises(ValueError, match="3 pixels but 2 values"):
        read_graspable(np.zeros((3, 2)), np.zeros(2), top_camera(240, 320))


def test_a_strip_of_colour_or_an_outline_of_no_size_is_no_object():
    """A strip too thin for a bin (a bin's wall the arm leaves in view) fits no graspable's
    size either; nor do two same-colour objects merged into one outline."""
    from lcil.sim.camera import top_camera

    camera = top_camera(240, 320)
    image = np.full((240, 320, 3), 190, dtype=np.uint8)
    image[100:104, 60:100] = (230, 20, 20)  # 40 x 4 px: ~10 x 1 cm
    image[150:170, 200:250] = (20, 20, 230)  # 20 x 50 px: ~5 x 12 cm
    assert ColorDetector(calibration=camera, shapes=True).detect(image) == []
    assert [d.type for d in ColorDetector(calibration=camera).detect(image)] == []  # the thesis world's neither


def test_images_too_coarse_for_the_cues_are_refused_and_finer_ones_read():
    scene = SceneSpec(objects=(ObjectSpec("cup", "red", 0.5, 0.0, 0.0, "small"),
                               ObjectSpec("cylinder", "red", 0.4, 0.2, 0.0, "large")), seed=0)
    for size, readable in (((120, 160), False), ((480, 640), True)):
        sim = TableTop(scene, CameraConfig(*size))
        try:
            detector = ColorDetector(calibration=sim.calibration(), shapes=True)
            if readable:
                assert sorted((d.type, d.size) for d in detector.detect(sim.render())) == [("cup", "small"), ("cylinder", "large")]
            else:
                with pytest.raises(DetectorInputError, match="too coarse to tell the shapes apart"):
                    detector.detect(sim.render())
        finally:
            sim.close()


def test_lcil_detect_writes_the_shapes_types_sizes_and_yaws(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    lcil = str(Path(sys.executable).with_name("lcil"))
    proc = subprocess.run([lcil, "detect", "--world", "varied", "--axis", "shapes", "--seed", "3", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (found,) = tmp_path.glob("detect-eval-3.json")
    shot = json.loads(found.read_text())
    key = lambda o: (o["type"], o["color"], o["size"])  # noqa: E731
    assert sorted(map(key, shot["detections"])) == sorted(map(key, shot["ground_truth"]))
    assert all((d["yaw"] is None) == (d["type"] != "block") for d in shot["detections"])
    refused = subprocess.run([lcil, "detect", "--detector", "truth", "--out", str(tmp_path / "no")],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "shows what a detector finds" in refused.stderr
