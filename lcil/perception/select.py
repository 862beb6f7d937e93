"""Which detector reads a scene: the hue detector, a trained one, or none."""

from __future__ import annotations

import functools

from lcil.perception.detector import ColorDetector


def scene_detector(detector: bool | str, calibration, world=None):
    """The detector for one scene's camera: the hue detector (True or "hue"), a trained
    one (its folder; loaded once per process), or none (False: ground-truth tables).
    ``world`` (the scene's :class:`lcil.scene.look.WorldSpec` or a
    :class:`lcil.scene.world.WorldConfig`; None: the thesis world) tells the hue detector
    whether to read shapes and sizes, as its axes name them (a trained one alike)."""
    if detector is False:
        return None
    shapes = world is not None and "shapes" in world.axes
    if detector is True or detector == "hue":
        return ColorDetector(calibration=calibration, shapes=shapes)
    return _learned(str(detector)).with_calibration(calibration, shapes)


@functools.lru_cache(maxsize=2)
def _learned(folder: str):
    from lcil.perception.learned import LearnedDetector

    return LearnedDetector.load(folder)


def detector_name(detector: bool | str) -> str:
    """How metrics name a detector choice: "hue", "truth" (ground-truth tables) or the folder."""
    return "hue" if detector is True else "truth" if detector is False else str(detector)
