"""The shapes read from the depth image, in real scenes of the varied world with every
axis on (held-out looks, the shapes axis's objects, 7-10 objects): each graspable's
type, size class and a block's yaw from its top face's heights; balls, capsules and
ellipsoids no graspable; and the learned detector, given the simulator's own labels or
labels that get every graspable's type wrong, reading the true table."""

import math

import numpy as np
import pytest
import torch

from lcil.perception.depth import DOME, cup_rims, dome, heights, model_box, read_graspable
from lcil.perception.footprint import TopFace
from lcil.perception.learned import LearnedDetector, NetConfig, PixelNet, class_map
from lcil.perception.scoring import DetectionScore, iou
from lcil.scene.objects import GRASPABLE_TYPES, class_id
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim.table_top import TableTop

VARIED = WorldConfig.preset("varied")  # every axis


def _yaw_error_deg(measured: float, true: float, period: float) -> float:
    return abs(math.degrees(math.remainder(measured - true, period)))


@pytest.fixture(scope="module")
def frames():
    """Segmentation, height map, rims and calibration of 12 seeded evaluation scenes."""
    out = []
    for seed in range(12):
        scene = sample_scene(seed, SceneConfig(world=VARIED), "eval")
        sim = TableTop(scene)
        try:
            camera = sim.calibration()
            height_map = heights(sim.depth(), camera)
            out.append((scene, sim.segmentation(), height_map, cup_rims(height_map, camera), camera))
        finally:
            sim.close()
    return out


def test_every_graspable_reads_its_type_size_and_yaw_from_its_heights(frames):
    seen, yaw_errors = set(), []
    for scene, seg, height_map, rims, camera in frames:
        for i, o in enumerate(scene.objects):
            if not o.graspable:
                continue
            pixels = np.argwhere(seg == i)[:, ::-1]
            read = read_graspable(height_map, pixels, rims, camera)
            assert read is not None, (scene.seed, o)
            kind, size, face = read
            assert (kind, size) == (o.type, o.size), (scene.seed, o)
            seen.add((kind, size))
            assert math.hypot(face.centre[0] - o.x, face.centre[1] - o.y) < 0.006
            if o.type == "block":  # a rectangle repeats every half turn
                yaw_errors.append(_yaw_error_deg(face.yaw, o.yaw, math.pi))
    assert seen == {(t, s) for t in GRASPABLE_TYPES for s in ("small", "large")}
    assert len(yaw_errors) >= 10 and max(yaw_errors) < 6.0, yaw_errors


def test_no_distractor_reads_as_a_graspable(frames):
    """Balls (their cap as wide as a cylinder's top, but domed), lying capsules and
    ellipsoids (lower than any graspable)."""
    shapes = set()
    for scene, seg, height_map, rims, camera in frames:
        for k, d in enumerate(scene.world.clutter):
            pixels = np.argwhere(seg == -2 - k)[:, ::-1]
            if len(pixels) < 10:
                continue
            shapes.add(d.shape)
            assert read_graspable(height_map, pixels, rims, camera) is None, (scene.seed, d)
    assert shapes >= {"sphere", "ellipsoid"}


def test_a_dome_is_told_from_a_flat_top():
    rows, cols = np.mgrid[0:21, 0:21]
    rows, cols = rows.ravel(), cols.ravel()
    reach = np.hypot(cols - 10, rows - 10)
    keep = reach <= 10
    flat = np.full(keep.sum(), 0.06) + np.random.default_rng(0).normal(0, 0.004, keep.sum())
    ball = 0.06 - 0.012 * (reach[keep] / 10) ** 2
    assert abs(dome(flat, cols[keep], rows[keep])) < DOME / 2
    assert dome(ball, cols[keep], rows[keep]) > DOME
    assert dome(np.array([0.06]), np.array([3]), np.array([4])) == 0.0  # one pixel: no middle and rim to compare


def _detector(camera, labels, probabilities=None):
    net = NetConfig(4, 2)
    detector = LearnedDetector(PixelNet(net), net, camera, shapes=True)
    detector.labels = lambda image, m=labels: m
    if probabilities is not None:  # the logits a network sure of these classes gives
        one_hot = torch.nn.functional.one_hot(torch.from_numpy(probabilities), net.classes).permute(2, 0, 1).float()
        detector.logits = lambda image, m=one_hot: 10 * m
    return detector


def test_a_graspables_model_box_is_the_simulators_box():
    """The box :func:`model_box` draws for an object's type, size and pose is the one the
    simulator's ground truth gives (the same outline, projected through the calibration),
    at any yaw and under the moved cameras of the varied world."""
    checked = 0
    for seed in range(4):
        scene = sample_scene(seed, SceneConfig(world=VARIED), "eval")
        sim = TableTop(scene)
        try:
            camera = sim.calibration()
            for o in sim.objects():
                if not o.spec.graspable:
                    continue
                face = TopFace((float(o.position[0]), float(o.position[1])), 0.0, 0.0, o.spec.yaw)
                assert np.allclose(model_box(o.spec.type, o.spec.size, face, camera), o.bbox, atol=2e-3), (seed, o.spec)
                checked += 1
        finally:
            sim.close()
    assert checked >= 20


def _half_hidden(truth_map: np.ndarray, seg: np.ndarray, objects) -> np.ndarray:
    """The label map with each block and cylinder's far half (the rows below its middle)
    called background: the network's partial outline of a solid under a held-out light."""
    out = truth_map.copy()
    for i, o in enumerate(objects):
        if o.type in ("block", "cylinder"):
            rows, cols = np.nonzero(seg == i)
            lower = rows > np.median(rows)
            out[rows[lower], cols[lower]] = 0
    return out


@pytest.mark.parametrize("labels", ["truth", "every graspable a cylinder", "a ball a red block", "blocks and cylinders missed",
                                    "half of each block and cylinder missed"])
def test_the_learned_detector_reads_the_shapes_through_the_depth_image(labels):
    """Given the simulator's labels the detector finds every object with its type and
    size class; given labels that call every graspable a cylinder of its colour (the
    network's type wrong), a ball a red block, every block and cylinder background (its
    second choice there their true class), or half of each, the depth image still puts
    each right, boxed whole."""
    score, sizes, yaws, overlaps = DetectionScore(), [], [], []
    for seed in range(6):
        scene = sample_scene(seed, SceneConfig(world=VARIED), "eval")
        sim = TableTop(scene)
        try:
            ids = {i: o.class_id for i, o in enumerate(scene.objects)}
            if labels == "every graspable a cylinder":
                ids = {i: class_id("cylinder", o.color) if o.graspable else o.class_id for i, o in enumerate(scene.objects)}
            seg = sim.segmentation()
            truth_map = class_map(seg, ids)
            if labels == "a ball a red block":
                truth_map[seg <= -2] = class_id("block", "red")
            second = None
            if labels == "blocks and cylinders missed":
                second = truth_map.copy()
                solid = np.isin(seg, [i for i, o in enumerate(scene.objects) if o.type in ("block", "cylinder")])
                truth_map[solid] = 0
            if labels == "half of each block and cylinder missed":
                second = truth_map.copy()
                truth_map = _half_hidden(truth_map, seg, scene.objects)
            detector = _detector(sim.calibration(), truth_map, second)
            detections = detector.detect(sim.render(), sim.depth())
            truth = [(o.spec.class_id, tuple(o.bbox), tuple(sim.action_point(i))) for i, o in sim.free_objects()]
            score.add(truth, [(d.class_id, d.bbox, d.point) for d in detections], (sim.camera.height, sim.camera.width))
            for i, o in sim.free_objects():
                spec = o.spec
                match = [d for d in detections if d.class_id == spec.class_id and d.type == spec.type
                         and abs((d.bbox[0] + d.bbox[2]) / 2 - (o.bbox[0] + o.bbox[2]) / 2) < 0.03
                         and abs((d.bbox[1] + d.bbox[3]) / 2 - (o.bbox[1] + o.bbox[3]) / 2) < 0.03]
                assert match, (seed, spec)
                sizes.append(match[0].size == spec.size)
                overlaps.append(iou(match[0].bbox, tuple(o.bbox)))
                if spec.type == "block":
                    yaws.append(_yaw_error_deg(match[0].yaw, spec.yaw, math.pi))
        finally:
            sim.close()
    assert score.accuracy == 1.0 and score.false_positives == 0, score.confusion
    assert all(sizes) and len(sizes) >= 25
    assert min(overlaps) > 0.8, sorted(overlaps)[:5]
    assert yaws and max(yaws) < 6.0
