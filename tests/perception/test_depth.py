"""The depth camera and what the learned detector reads from it, in real scenes: heights
through the calibration, the sensor's noise, open rims (cups) against distractors, slots
taken where something stands, and the network's misses and false cups mended."""

import numpy as np
import pytest

from lcil.perception.depth import OPENING, cup_rims, heights, opening
from lcil.perception.learned import CLASSES, LearnedDetector, NetConfig, PixelNet, class_map
from lcil.perception.scoring import DetectionScore, iou
from lcil.scene.objects import COLOR_NAMES, CUP_HEIGHT, class_id
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim.table_top import DEPTH_NOISE, TableTop

CLUTTER = WorldConfig.preset("varied", "clutter")


def _sim(seed: int, world=None, prefill: float = 0.0) -> TableTop:
    config = SceneConfig(prefill=prefill) if world is None else SceneConfig(prefill=prefill, world=world)
    return TableTop(sample_scene(seed, config, "eval"))


def test_heights_put_the_table_at_zero_and_a_cup_rim_at_its_height():
    sim = _sim(0, WorldConfig.preset("varied", "camera"))  # a moved camera: its own calibration, no constants
    try:
        camera = sim.calibration()
        h = heights(sim.depth(noise=False), camera)
        seg = sim.segmentation()
        assert abs(float(np.median(h[seg == -1]))) < 0.002  # the table (and nothing else) is most of the background
        for i, o in sim.free_objects():
            if o.spec.type == "cup":
                assert float(h[seg == i].max()) == pytest.approx(CUP_HEIGHT, abs=0.003)
        with pytest.raises(ValueError, match="depth image 120x160 does not match the camera's calibration 240x320"):
            heights(np.zeros((120, 160)), camera)
    finally:
        sim.close()


def test_the_depth_cameras_noise_is_a_sensors_seeded_by_the_scene():
    a, b = _sim(4), _sim(4)
    try:
        exact = a.depth(noise=False)
        first, again = a.depth(), b.depth()
        assert np.array_equal(first, again)  # the same scene seed: the same readings
        assert not np.array_equal(first, a.depth())  # each look draws afresh
        error = (first - exact).astype(np.float64)
        expected = DEPTH_NOISE * float(np.median(exact)) ** 2
        assert np.std(error) == pytest.approx(expected, rel=0.2)  # ~3.9 mm at 1.4 m
        assert np.allclose(first * 1000, np.round(first * 1000), atol=1e-3)  # millimetre steps
    finally:
        a.close()
        b.close()


def test_every_standing_cup_is_an_open_rim_and_no_distractor_is_open():
    cups = rims_outside_cups = distractors = 0
    for seed in range(6):
        sim = _sim(seed, CLUTTER)
        try:
            camera, seg = sim.calibration(), sim.segmentation()
            h = heights(sim.depth(), camera)
            rims = cup_rims(h, camera)
            boxes = [np.array(o.bbox) * [320, 240, 320, 240] for o in sim.objects() if o.spec.type == "cup"]
            for box in boxes:  # exactly one rim's centre in every cup's box (cups in bins too)
                inside = [r for r in rims if box[0] <= r.centre[0] <= box[2] and box[1] <= r.centre[1] <= box[3]]
                assert len(inside) == 1, (seed, box)
                cups += 1
            rims_outside_cups += len(rims) - len(boxes)
            for k in range(len(sim.scene.world.clutter)):
                rows, cols = np.nonzero(seg == -2 - k)
                if len(rows) < 20:
                    continue
                centre, radius = (cols.mean() + 0.5, rows.mean() + 0.5), 0.5 * max(np.ptp(cols), np.ptp(rows)) + 0.5
                assert opening(h, centre, radius) < OPENING, (seed, k, sim.scene.world.clutter[k])
                distractors += 1
        finally:
            sim.close()
    assert cups >= 12 and distractors >= 6 and rims_outside_cups == 0


def _truth_logits(truth_map: np.ndarray):
    """Logits a fully trained network would give: 2 for the true class of every pixel,
    0 for the rest."""
    import torch

    out = np.zeros((CLASSES, *truth_map.shape), np.float32)
    rows, cols = np.indices(truth_map.shape)
    out[truth_map, rows, cols] = 2.0
    return torch.from_numpy(out)


CUP_CLASSES = [class_id("cup", c) for c in COLOR_NAMES]


@pytest.mark.parametrize("seed", [1, 3])
def test_depth_finds_the_cups_a_network_calls_background_and_drops_its_false_cups(seed, monkeypatch):
    """A network that labels every cup background (a held-out light) and a distractor a
    red cup: from the colour image alone the cups are lost and a false cup is read;
    with the depth image every cup is found, in the colour the network rated likeliest
    among cups, and the distractor is no cup."""
    import torch

    sim = _sim(seed, CLUTTER)
    try:
        seg = sim.segmentation()
        truth_map = class_map(seg, {i: o.class_id for i, o in enumerate(sim.scene.objects)})
        cup_pixels = torch.from_numpy(np.isin(truth_map, CUP_CLASSES))
        logits = _truth_logits(truth_map)
        logits[0][cup_pixels] = 5.0  # background above every cup's true class, which stays second
        false_cup = torch.from_numpy(seg == -2)  # the first distractor, labelled a red cup
        logits[class_id("cup", "red")][false_cup] = 9.0
        detector = LearnedDetector(PixelNet(NetConfig(4, 2)), NetConfig(4, 2), sim.calibration())
        monkeypatch.setattr(detector, "logits", lambda image: logits)
        truth = [(o.spec.class_id, tuple(o.bbox), tuple(sim.action_point(i))) for i, o in sim.free_objects()]
        image, size = sim.render(), (sim.camera.height, sim.camera.width)
        colour_only, with_depth = DetectionScore(), DetectionScore()
        colour_only.add(truth, [(d.class_id, d.bbox, d.point) for d in detector.detect(image)], size)
        found = detector.detect(image, sim.depth())
        with_depth.add(truth, [(d.class_id, d.bbox, d.point) for d in found], size)
        cups = sum(1 for t in truth if t[0] in CUP_CLASSES)
        assert cups >= 2
        assert colour_only.accuracy < 1.0 and colour_only.false_positives >= 1
        assert with_depth.accuracy == 1.0 and with_depth.false_positives == 0, with_depth.confusion
        for d in found:  # a found cup's box is its silhouette's
            if d.type == "cup":
                assert max(iou(d.bbox, t[1]) for t in truth if t[0] == d.class_id) >= 0.7
    finally:
        sim.close()


def test_a_slot_holding_a_cup_in_the_bins_own_colour_reads_taken_through_depth(monkeypatch):
    """Bins prefilled with cups that the label map shows as the bin's floor (a cup in
    its bin's colour, a dim bin): by labels the filled slots read free, by depth the bin's
    next free slot is the true one."""
    wrong = right = 0
    for seed in range(3):
        sim = _sim(seed, prefill=1.0)
        try:
            seg = sim.segmentation()
            objects = sim.scene.objects
            ids = {i: o.class_id for i, o in enumerate(objects)}
            for i, o in enumerate(objects):  # a cup in a bin takes the bin's class
                for b in sim.scene.bins:
                    if o.graspable and i != b and _in_bin(sim, i, b):
                        ids[i] = objects[b].class_id
            labels = class_map(seg, ids)
            detector = LearnedDetector(PixelNet(NetConfig(4, 2)), NetConfig(4, 2), sim.calibration())
            monkeypatch.setattr(detector, "labels", lambda image, m=labels: m)
            image = sim.render()
            by_labels = {d.class_id: d.point for d in detector.detect(image) if d.type == "bin"}
            by_depth = {d.class_id: d.point for d in detector.detect(image, sim.depth()) if d.type == "bin"}
            for b in sim.scene.bins:
                true = sim.action_point(b)
                if sim.free_slot(b) is None or np.hypot(*((np.array(by_labels[objects[b].class_id]) - true) * [320, 240])) <= 3:
                    assert np.hypot(*((np.array(by_depth[objects[b].class_id]) - true) * [320, 240])) <= 3
                    continue  # a full bin (its centre), or one whose next free slot the labels read right too
                wrong += int(np.hypot(*((np.array(by_labels[objects[b].class_id]) - true) * [320, 240])) > 3)
                right += int(np.hypot(*((np.array(by_depth[objects[b].class_id]) - true) * [320, 240])) <= 3)
                assert np.hypot(*((np.array(by_depth[objects[b].class_id]) - true) * [320, 240])) <= 3
        finally:
            sim.close()
    assert right >= 2 and wrong >= 2


def _in_bin(sim: TableTop, cup: int, bin_index: int) -> bool:
    from lcil.sim import checks

    return checks.cup_within_bin(sim, cup, bin_index)
