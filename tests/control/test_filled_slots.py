"""The world's memory of the cups its run put away: a bin whose next free slot the
detector reads where the run let go of a cup is sent on to its next free slot.

A detector blind to a bin's contents (every slot read free, as the learned detector
reads a cup it labels background in a dim bin) and a controller that, like the
policy, places where the object table's bin point says, in the real simulator."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import lcil.control.world as world_module
from lcil.control.controllers import ExpertController
from lcil.control.runner import run_command
from lcil.control.world import SimWorld, xy_from_pixels
from lcil.perception.detector import ColorDetector, Detection, nearest_free, slot_centres
from lcil.scene.objects import DEFAULT_SIZE, ObjectSpec, SceneSpec, decode_class
from lcil.sim import checks
from lcil.sim.expert import pick_waypoints, place_waypoints
from lcil.sim.table_top import TableTop

BIN = 2
SCENE = SceneSpec(
    (ObjectSpec("cup", "red", 0.40, 0.20), ObjectSpec("cup", "blue", 0.40, -0.20), ObjectSpec("bin", "green", 0.58, 0.05)),
    seed=0,
    split="eval",
)
COMMAND = "put one red cup and one blue cup in the green bin"


class BlindToBinContents(ColorDetector):
    """The hue detector, reading every slot of a bin as free whatever stands in it."""

    @staticmethod
    def _next_free_slot(hull, labels, hsv, color_index, camera, size=DEFAULT_SIZE["bin"]):
        floor, slots, _ = slot_centres(hull, camera, size)
        return nearest_free(floor, slots, [True] * len(slots), camera)


class TableTrusting(ExpertController):
    """The expert's controller, but its places go where the object table's bin point
    says, as the policy's do (its picks: the cup the words fit, from the simulator)."""

    def start(self, subtask, observation):
        if subtask.action == "pick":
            cup = checks.fitting_objects(self.sim, subtask.type, subtask.color)[0]
            waypoints = pick_waypoints(*(float(v) for v in self.sim.object_state(cup).position[:2]))
        else:
            (row,) = [r for r in observation["table"] if decode_class(r[0]) == ("bin", subtask.color)]
            x, y = xy_from_pixels(float(row[5]), float(row[6]), self.sim.table_calibration())
            b = self.sim.scene.objects[BIN]
            waypoints = place_waypoints(x, y, math.atan2(y - b.y, x - b.x))
        self.actions, self.t = self.expert.plan_waypoints(waypoints).actions, 0


def _run():
    sim = TableTop(SCENE)
    world = SimWorld(sim, BlindToBinContents(calibration=sim.calibration()))
    run = run_command(COMMAND, world, TableTrusting(sim))
    assert run.sequence.completed  # the FSM's own verdict: each state ended as it should
    sim.settle(1.0)
    return sim, world


def test_the_second_cup_goes_to_the_next_free_slot_not_onto_the_first():
    sim, world = _run()
    try:
        assert len(world.filled) == 2 and world.slot_corrections == 1
        assert checks.place_failure(sim, 0, BIN) is None and checks.place_failure(sim, 1, BIN) is None
        red, blue = (sim.object_state(i).position[:2] for i in (0, 1))
        assert np.hypot(*(red - blue)) > 0.06  # a slot apart
    finally:
        sim.close()


def test_without_the_memory_the_blind_reading_stacks_the_cups(monkeypatch):
    monkeypatch.setattr(world_module, "FILLED_RADIUS", 0.0)
    sim, world = _run()
    try:
        assert world.slot_corrections == 0
        assert checks.place_failure(sim, 1, BIN) is not None or checks.place_failure(sim, 0, BIN) is not None
    finally:
        sim.close()


def test_a_reading_away_from_every_filled_slot_is_kept():
    sim = TableTop(SCENE)
    try:
        world = SimWorld(sim, ColorDetector(calibration=sim.calibration()))
        found = world.detector.table_detections(sim.render())
        (b,) = [d for d in found if d.type == "bin"]
        assert len(b.free_slots) == 4 and b.free_slots[0] == b.point
        assert world._past_filled(b) is b  # nothing filled yet
        camera = sim.table_calibration()
        at = [np.array(xy_from_pixels(*p, camera)) for p in b.free_slots]
        world.filled = [at[0]]
        moved = world._past_filled(b)
        assert moved.point == b.free_slots[1] and moved.free_slots == b.free_slots[1:]
        world.filled = [at[1]]  # a filled slot that is not the one read: the reading stands
        assert world._past_filled(b) is b
        world.filled = at  # every slot read free is one the run filled: the detector's reading stands
        assert world._past_filled(b) is b
        cup = next(d for d in found if d.type == "cup")
        assert world._past_filled(cup) is cup
        assert world.slot_corrections == 1
    finally:
        sim.close()


@pytest.mark.parametrize("free", [[True, False, True, False], [False] * 4])
def test_nearest_free_orders_the_free_slots_from_the_base(free):
    from lcil.sim.camera import top_camera

    camera = top_camera(240, 320)
    floor = np.array([160.0, 60.0])
    slots = [floor + d for d in (np.array([10.0, 10.0]), np.array([10.0, -10.0]), np.array([-10.0, 10.0]), np.array([-10.0, -10.0]))]
    point, ordered = nearest_free(floor, slots, free, camera)
    assert len(ordered) == sum(free)
    if ordered:
        base = camera.project(np.zeros((1, 3)))[0] / [camera.width, camera.height]
        d = [np.hypot(*(np.array(p) - base)) for p in ordered]
        assert d == sorted(d) and point == ordered[0]
    else:
        assert point == (floor[0] / 320, floor[1] / 240)


def test_detections_keep_their_free_slots_through_the_table_frame():
    from lcil.perception.detector import in_frame
    from lcil.scene.table_frame import move_points
    from lcil.sim.camera import top_camera

    nominal = top_camera(240, 320)
    moved = dataclasses.replace(nominal, position=nominal.position + np.array([0.02, 0.0, 0.03]))
    d = Detection("bin", "green", (0.5, 0.2, 0.7, 0.4), 100, (0.6, 0.3), free_slots=((0.6, 0.3), (0.65, 0.35)))
    out = in_frame(d, moved, nominal)
    assert out.point == out.free_slots[0]
    np.testing.assert_allclose(out.free_slots, move_points(d.free_slots, 0.0, moved, nominal))
