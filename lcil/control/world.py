"""The simulator as the FSM's world: seen through the detector (or ground truth).

The world looks at the table at the start of every pick (the thesis's choice: the
arm is home then and hides nothing) and gives the controller that object table
for the whole sub-task; the place that follows uses the same view.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lcil.language.parser import SceneObject
from lcil.perception.detector import ColorDetector, Detection
from lcil.perception.scoring import match_detection
from lcil.scene.object_table import SLOT_FEATURES, SLOTS
from lcil.scene.objects import decode_class
from lcil.sim.table_top import CameraConfig, TableTop

# Called on every look with (true table, scene object per true slot, detections in slot order).
LookHook = Callable[[np.ndarray, list[int], list[Detection]], None]


class SimWorld:
    """The world the :class:`~lcil.control.sequencer.Sequencer` acts in."""

    def __init__(
        self,
        sim: TableTop,
        detector: ColorDetector | None,
        record: bool = False,
        on_look: LookHook | None = None,
        perturber=None,
    ):
        """``perturber``: a :class:`lcil.sim.perturb.Perturber` acting in the simulator
        (on objects or the actuation) as the command runs; the controller only sees it."""
        self.sim = sim
        self.perturber = perturber
        self.detector = detector
        self.record = record
        self.on_look = on_look
        self.frames: list[np.ndarray] = []
        self.frame_labels: list[str] = []  # the sub-task each recorded frame belongs to
        self.current_text = ""
        self.table = np.zeros((SLOTS, SLOT_FEATURES), np.float32)
        self.slot_objects: list[int | None] = []  # the scene object each filled slot shows (None: spurious)
        self._stepped_since_look = True

    def look(self) -> None:
        """Detect objects in the current frame, once per frame: a second look at the same
        frame (the first pick starts where the command's first look was) sees the same."""
        if not self._stepped_since_look:
            return
        self._stepped_since_look = False
        truth, truth_objects = self.sim.object_table()
        if self.detector is None:
            self.table, self.slot_objects = truth, list(truth_objects)
            return
        table, detections = self.detector.object_table(self.sim.render())
        self.table = table
        self.slot_objects = [match_detection(d, truth, truth_objects) for d in detections]
        if self.on_look is not None:
            self.on_look(truth, truth_objects, detections)

    def observe(self, subtask, first: bool) -> dict:
        if first and self.perturber is not None:
            self.perturber.start(subtask, self.sim)
        if first and subtask.action == "pick":
            self.look()
        self.current_text = subtask.text
        return {"state": self.sim.state(), "table": self.table, "text": subtask.text}

    def step(self, action: np.ndarray) -> None:
        if self.perturber is not None:
            action = self.perturber.actuate(action, self.sim)
        self.sim.step(action)
        if self.perturber is not None:
            self.perturber.after_step(self.sim)
        self._stepped_since_look = True
        if self.record:
            self.frames.append(self.sim.render())
            self.frame_labels.append(self.current_text)

    def gripper_opening(self) -> float:
        return float(self.sim.state()[7])

    def scene_objects(self) -> list[SceneObject]:
        """The parser's view of the last look: type, colour, table position per object."""
        return scene_objects(self.table, self.sim.camera)


def scene_objects(table: np.ndarray, camera: CameraConfig) -> list[SceneObject]:
    """Parser input from an object table: type, colour, position from the box."""
    out = []
    for row in table:
        decoded = decode_class(row[0])
        if decoded is None:
            continue
        obj_type, color = decoded
        out.append(SceneObject(obj_type, color, _xy_from_pixels((row[1] + row[3]) / 2, (row[2] + row[4]) / 2, camera)))
    return out


def _xy_from_pixels(u: float, v: float, camera: CameraConfig) -> tuple[float, float]:
    """Table-plane robot coordinates of a normalised image point (top-down camera)."""
    from lcil.perception.detector import CAMERA_X, pixels_per_metre

    ppm = pixels_per_metre(camera.height)
    col, row = u * camera.width, v * camera.height
    return CAMERA_X - (row - camera.height / 2) / ppm, -(col - camera.width / 2) / ppm
