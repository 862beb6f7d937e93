"""Scenes that start with cups in their bins: the expert fills the free slots around
them, and the object table shows each bin's next free slot, not its contents."""

from __future__ import annotations

import numpy as np
import pytest

from lcil.demos.rollout import DemoSettings, plan_scene, record_command
from lcil.scene.object_table import SLOT_FEATURES
from lcil.scene.objects import BIN_CAPACITY
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.sim import checks
from lcil.sim.table_top import CameraConfig

SETTINGS = DemoSettings(scene=SceneConfig(prefill=1.0), camera=CameraConfig(48, 64))
SEEDS = (1, 3, 8)  # seeded scenes whose commands place into a bin that starts with cups


@pytest.mark.parametrize("seed", SEEDS)
def test_the_expert_places_around_the_cups_a_bin_starts_with(seed):
    scene = sample_scene(seed, SETTINGS.scene)
    inside = [i for i in scene.graspables if i not in scene.loose_graspables]
    assert inside
    _, _, subtasks, _ = plan_scene(seed, SETTINGS)
    assert any(scene.room(s.target) < BIN_CAPACITY for s in subtasks if s.action == "place")
    record = record_command(seed, SETTINGS, images=False)
    assert record.episodes and all(e.success for e in record.episodes)
    places = [e for e in record.episodes if e.action == "place"]
    sim = SETTINGS.table_top(scene)
    try:
        sim.settle(0.5)
        assert all(any(checks.cup_in_bin(sim, i, b) for b in scene.bins) for i in inside)  # they stand there
        table, objects = sim.object_table()
        assert not set(objects) & set(inside)  # a bin's contents are not table objects
        assert int((table[:, 0] > 0).sum()) == len(scene.loose_graspables) + len(scene.bins)
        for row, obj in zip(table, objects):
            spec = scene.objects[obj]
            if spec.type == "bin":
                slot = sim.free_slot(obj)
                point = sim.action_point(obj)
                assert np.allclose(row[5:7], point)
                x, y = spec.bin_slot_xy(slot)
                # the free slot is none of the prefilled cups' slots
                assert all(np.hypot(scene.objects[i].x - x, scene.objects[i].y - y) > 0.02 for i in inside)
    finally:
        sim.close()
    assert len(places) == len(subtasks) // 2 and all(e.object_table.shape[1] == SLOT_FEATURES for e in places)
