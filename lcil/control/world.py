"""The simulator as the FSM's world: seen through the detector (or ground truth).

The world looks at the table at the start of every pick (the thesis's choice: the
arm is home then and hides nothing) and gives the controller that object table
for the whole sub-task; the place that follows uses the same view.

It also remembers where the run let go of each cup it placed (the arm's own
kinematics), so a bin whose next free slot the detector reads where this run has
already put a cup (a cup the camera misses in a dim bin, or one in the bin's own
colour) is sent on to its next free slot, not onto that cup.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from lcil.control.sequencer import RELEASED_OPENING
from lcil.language.parser import SceneObject
from lcil.perception.detector import ColorDetector, Detection, table_of
from lcil.perception.scoring import match_detection
from lcil.scene.object_table import SLOT_FEATURES, SLOTS
from lcil.scene.objects import BIN_SLOT_OFFSET, decode_class
from lcil.sim.table_top import TableTop

# Called on every look with (true table, scene object per true slot, detections in slot order).
LookHook = Callable[[np.ndarray, list[int], list[Detection]], None]

# Tracking (recovery on): how far an object may have moved between two looks, in image
# widths (about 9 cm: a displaced cup slides at most 8), the least shift that counts as a move (about 2 cm: not box
# jitter), and how much a box's width and height may differ to be the same whole object
# (a box the arm covers part of is not trusted).
TRACK_RADIUS = 0.13
TRACK_MIN_SHIFT = 0.03
TRACK_SIZE = 0.1
RETREAT_STEPS = 10  # 1 s back home before a retry
# A slot read as free this close (table plane, metres) to where the run let go of a cup
# holds that cup: half the small bin's slot pitch (a release lands ~1 cm from its slot).
FILLED_RADIUS = BIN_SLOT_OFFSET

def box_centre(row: np.ndarray) -> np.ndarray:
    """The centre of an object table row's box, in normalised image coordinates."""
    return np.array([(row[1] + row[3]) / 2, (row[2] + row[4]) / 2])


def _nearest(row: np.ndarray, table: np.ndarray, candidates) -> int | None:
    """The candidate row of ``table`` of ``row``'s class whose box centre is nearest."""
    same = [j for j in candidates if table[j][0] == row[0]]
    return min(same, key=lambda j: float(np.hypot(*(box_centre(table[j]) - box_centre(row)))), default=None)


def _same_size(a: np.ndarray, b: np.ndarray) -> bool:
    """Boxes of the same width and height (within TRACK_SIZE): the whole object seen both
    times, not one the arm covers part of."""
    wa, ha, wb, hb = a[3] - a[1], a[4] - a[2], b[3] - b[1], b[4] - b[2]
    return bool(abs(wa - wb) <= TRACK_SIZE * wb and abs(ha - hb) <= TRACK_SIZE * hb)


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
        self.slot_sizes: list[str | None] | None = None  # the size class the detector measured per filled slot
        self._stepped_since_look = True
        self.filled: list[np.ndarray] = []  # table-plane xy where each place let go of its cup
        self.slot_corrections = 0  # bins sent past a slot the detector read free and the run had filled
        self._action: str | None = None  # the current sub-task's action
        self._let_go = False  # the current place has opened the hand

    def look(self, report: bool = True) -> None:
        """Detect objects in the current frame, once per frame: a second look at the same
        frame (the first pick starts where the command's first look was) sees the same.
        ``report``: tell ``on_look`` (the scorer judges detection at a command's first
        frame and at pick starts; a recovery's extra looks are not those)."""
        if not self._stepped_since_look:
            return
        self._stepped_since_look = False
        self.table, self.slot_objects, truth, truth_objects, detections = self._detect()
        self.slot_sizes = None if detections is None else [d.size for d in detections]
        if report and self.on_look is not None and detections is not None:
            self.on_look(truth, truth_objects, detections)

    def _detect(self):
        truth, truth_objects = self.sim.object_table()
        if self.detector is None:
            return truth, list(truth_objects), truth, truth_objects, None
        depth = self.sim.depth() if self.detector.uses_depth else None
        found = [self._past_filled(d) for d in self.detector.table_detections(self.sim.render(), depth)[:SLOTS]]
        table, order = table_of(found)
        detections = [found[i] for i in order]
        return table, [match_detection(d, truth, truth_objects) for d in detections], truth, truth_objects, detections

    def _past_filled(self, d: Detection) -> Detection:
        """A bin ``d`` whose next free slot is where this run let go of a cup: its next free
        slot that is not (the detector's reading where none is left)."""
        if d.type != "bin" or not self.filled or not d.free_slots:
            return d
        camera = self.sim.table_calibration()
        filled = np.array(self.filled)

        def holds_a_cup(point) -> bool:
            return bool(np.min(np.hypot(*(filled - xy_from_pixels(*point, camera)).T)) < FILLED_RADIUS)

        if not holds_a_cup(d.point):
            return d
        left = [p for p in d.free_slots if not holds_a_cup(p)]
        if not left:
            return d
        self.slot_corrections += 1
        return dataclasses.replace(d, point=left[0], free_slots=tuple(left))

    def track(self, kinds: tuple[int, ...] | None = None) -> list[int]:
        """Closed-loop perception within a sub-task: look again and move each known object
        to where it is seen now; returns the slots that moved (empty: none).

        An object is matched to the nearest new detection of its own class within
        ``TRACK_RADIUS``; one not seen (the arm hides it), or seen smaller than it was (the
        arm covers part of it), keeps its last confident estimate. Only the classes in
        ``kinds`` are followed (None: all). Slots stay as they are, so the controller's
        view of which object is which does not reshuffle."""
        new, new_objects, *_ = self._detect()
        moved: list[int] = []
        rows = [k for k, row in enumerate(self.table) if row[0] and (kinds is None or int(row[0]) in kinds)]
        for k in rows:
            row = self.table[k]
            best = _nearest(row, new, range(len(new)))
            # Mutual nearest of its class: with two red cups, the arm hiding one must not
            # hand its row the other one's place.
            if best is None or _nearest(new[best], self.table, rows) != k:
                continue
            dist = float(np.hypot(*(box_centre(new[best]) - box_centre(row))))
            if dist < TRACK_MIN_SHIFT or dist > TRACK_RADIUS or not _same_size(new[best], row):
                continue
            # The object moved as a whole: shift its box and action point by the box's move
            # (the detector's own point for a bin, its next free slot, changes as a cup is
            # lowered into it; the move is what the new look adds).
            delta = box_centre(new[best]) - box_centre(row)
            self.table = self.table.copy()
            self.table[k, [1, 3, 5]] += delta[0]
            self.table[k, [2, 4, 6]] += delta[1]
            if k < len(self.slot_objects) and best < len(new_objects):
                self.slot_objects[k] = new_objects[best]
            moved.append(k)
        return moved

    def retreat(self, steps: int = RETREAT_STEPS) -> int:
        """Move the arm back home, gripper open, in ``steps`` control steps: a retry starts
        where the camera sees the table and where the demonstrations start. Returns the
        steps taken."""
        from lcil.scene.robot import MAX_OPENING

        start = self.sim.command.astype(float)
        home = np.concatenate([self.sim.home_q, [MAX_OPENING]])
        for k in range(1, steps + 1):
            self.step((start + (home - start) * (k / steps)).astype(np.float32))
        return steps

    def fresh_table(self) -> np.ndarray:
        """The object table of the current frame, without changing what the controller sees."""
        return self._detect()[0]

    def observe(self, subtask, first: bool) -> dict:
        if first:
            self._action, self._let_go = subtask.action, False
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
        if self._action == "place" and not self._let_go and self.gripper_opening() >= RELEASED_OPENING:
            self._let_go = True
            self.filled.append(np.asarray(self.sim.tcp_position()[:2], float))
        if self.record:
            self.frames.append(self.sim.render())
            self.frame_labels.append(self.current_text)

    def gripper_opening(self) -> float:
        return float(self.sim.state()[7])

    def scene_objects(self) -> list[SceneObject]:
        """The parser's view of the last look: type, colour, table position per object
        (the table's boxes are the nominal camera's, :mod:`lcil.scene.table_frame`)
        and each object's size class, which the table does not carry: the simulator's
        with ground-truth tables (no detector), else the detector's where it measures one
        (an object without takes its type's thesis size)."""
        sizes = self.slot_sizes
        if self.detector is None:
            sizes = [self.sim.scene.objects[i].size for i in self.slot_objects]
        return scene_objects(self.table, self.sim.table_calibration(), sizes)


def scene_objects(table: np.ndarray, camera, sizes: list[str] | None = None) -> list[SceneObject]:
    """Parser input from an object table: type, colour, position from the box (and the
    size class of each filled slot, where ``sizes`` gives them)."""
    out = []
    for row in table:
        decoded = decode_class(row[0])
        if decoded is None:
            continue
        obj_type, color = decoded
        size = sizes[len(out)] if sizes is not None else None
        out.append(SceneObject(obj_type, color, xy_from_pixels(*box_centre(row), camera), size))
    return out


def xy_from_pixels(u: float, v: float, camera) -> tuple[float, float]:
    """Table-plane robot coordinates of a normalised image point, through the camera's
    calibration (:class:`lcil.sim.camera.Calibration`)."""
    x, y, _ = camera.to_table([[u * camera.width, v * camera.height]])[0]
    return float(x), float(y)
