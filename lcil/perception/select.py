"""Which detector reads a scene: the hue detector, a trained one, or none."""

from __future__ import annotations

import functools

from lcil.perception.detector import ColorDetector


def scene_detector(detector: bool | str, calibration):
    """The detector for one scene's camera: the hue detector (True or "hue"), a trained
    one (its folder; loaded once per process), or none (False: ground-truth tables)."""
    if detector is False:
        return None
    if detector is True or detector == "hue":
        return ColorDetector(calibration=calibration)
    return _learned(str(detector)).with_calibration(calibration)


@functools.lru_cache(maxsize=2)
def _learned(folder: str):
    from lcil.perception.learned import LearnedDetector

    return LearnedDetector.load(folder)


def detector_name(detector: bool | str) -> str:
    """How metrics name a detector choice: "hue", "truth" (ground-truth tables) or the folder."""
    return "hue" if detector is True else "truth" if detector is False else str(detector)
