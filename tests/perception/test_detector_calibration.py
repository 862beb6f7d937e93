"""The hue detector reads pixels through the scene camera's calibration, not constants."""

import numpy as np
import pytest

from lcil.perception.detector import ColorDetector, DetectorInputError
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim.camera import top_camera
from lcil.sim.table_top import TableTop


def _bin_point_errors(sim, detector) -> list[float]:
    """Table distance (m) from each found bin's action point to the bin's true next free slot."""
    cal, errors = sim.calibration(), []
    found = {d.color: d for d in detector.detect(sim.render()) if d.type == "bin"}
    for i in sim.scene.bins:
        spec = sim.scene.objects[i]
        if spec.color not in found:
            continue
        x, y = spec.bin_slot_xy(sim.free_slot(i))
        u, v = found[spec.color].point
        seen = cal.to_table([[u * cal.width, v * cal.height]])[0]
        errors.append(float(np.hypot(seen[0] - x, seen[1] - y)))
    return errors


def test_a_moved_cameras_bin_slots_are_found_through_its_calibration():
    calibrated, nominal = [], []
    for seed in range(8):
        sim = TableTop(sample_scene(seed, SceneConfig(world=WorldConfig.preset("varied", "camera")), "eval"))
        try:
            calibrated += _bin_point_errors(sim, ColorDetector(calibration=sim.calibration()))
            # the same image read as if the camera stood at its nominal pose
            wrong = ColorDetector()
            found = {d.color: d for d in wrong.detect(sim.render()) if d.type == "bin"}
            cal = top_camera(sim.camera.height, sim.camera.width)
            for i in sim.scene.bins:
                spec = sim.scene.objects[i]
                if spec.color in found:
                    x, y = spec.bin_slot_xy(sim.free_slot(i))
                    u, v = found[spec.color].point
                    seen = cal.to_table([[u * cal.width, v * cal.height]])[0]
                    nominal.append(float(np.hypot(seen[0] - x, seen[1] - y)))
        finally:
            sim.close()
    assert len(calibrated) >= 10
    assert max(calibrated) < 0.004, calibrated  # a cup has 12.5 mm to its slot's wall
    assert np.mean(nominal) > 3 * np.mean(calibrated)


def test_an_image_of_another_size_than_the_calibration_is_refused():
    detector = ColorDetector(calibration=top_camera(64, 80))
    with pytest.raises(DetectorInputError, match="image 240x320 does not match the camera's calibration 64x80"):
        detector.detect(np.zeros((240, 320, 3), np.uint8))


def test_a_long_thin_strip_of_colour_is_no_bin():
    image = np.full((240, 320, 3), 190, np.uint8)
    image[100:106, 40:200] = (216, 25, 25)  # bin-long, a few pixels wide: a shadow's edge or a stripe
    image[150:205, 230:285] = (216, 25, 25)  # a bin-sized square
    found = ColorDetector().detect(image)
    assert [(d.type, d.color) for d in found] == [("bin", "red")]
    assert found[0].bbox[0] > 0.7
