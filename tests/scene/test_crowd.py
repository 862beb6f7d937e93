"""The crowd axis as plain data: 7-10 objects a scene, laid out with the thesis world's
free space, commands no bin is too small for, counts the axis owns (issue 15)."""

import math
from collections import Counter

import numpy as np
import pytest

from lcil.scene.commands import draw_command, expand, satisfiable_commands
from lcil.scene.object_table import SLOTS
from lcil.scene.objects import SceneError, point_to_bin_distance
from lcil.scene.sampler import (
    CROWD_BINS,
    CROWD_GRASPABLES,
    CROWD_OBJECTS,
    MIN_BIN_GAP,
    MIN_GAP,
    SceneConfig,
    bin_fits,
    sample_scene,
)
from lcil.scene.world import ALL_AXES, WorldConfig, in_world

CROWD = SceneConfig(world=WorldConfig.preset("varied", "crowd"))


def test_crowd_scenes_hold_seven_to_ten_objects_with_room_around_each():
    sizes = Counter()
    for seed in range(120):
        scene = sample_scene(seed, CROWD, "eval")
        objects, graspables, bins = scene.objects, scene.graspables, scene.bins
        assert CROWD_OBJECTS[0] <= len(objects) <= CROWD_OBJECTS[1] <= SLOTS
        assert CROWD_GRASPABLES[0] <= len(graspables) <= CROWD_GRASPABLES[1] and CROWD_BINS[0] <= len(bins) <= CROWD_BINS[1]
        assert len({objects[i].color for i in bins}) == len(bins)
        sizes[len(objects)] += 1
        for k, i in enumerate(graspables):
            a = objects[i]
            for j in graspables[k + 1:]:
                b = objects[j]
                assert math.hypot(a.x - b.x, a.y - b.y) >= a.shape.radius + b.shape.radius + MIN_GAP - 1e-9
            for j in bins:
                assert point_to_bin_distance(a.x, a.y, objects[j]) >= a.shape.radius + MIN_BIN_GAP - 1e-9
        for j in bins:
            assert bin_fits(objects[j], [objects[b] for b in bins if b != j])
    assert set(sizes) == set(range(CROWD_OBJECTS[0], CROWD_OBJECTS[1] + 1)), sizes  # every count is drawn


def test_crowd_commands_move_no_more_than_their_bin_holds():
    crowded = 0
    for seed in range(60):
        scene = sample_scene(seed, CROWD, "eval")
        rng = np.random.default_rng(seed)
        crowded += len(scene.loose_graspables) > max(scene.room(i) for i in scene.bins)
        for kind in ("sorting", "kitting"):
            for command in satisfiable_commands(scene, kind):
                (bin_index,) = [i for i in scene.bins if command.bin.matches(scene, i)]
                picks = [s for s in expand(command, scene) if s.action == "pick"]
                assert 1 <= len(picks) <= scene.room(bin_index), command.text
        assert draw_command(scene, rng).text
    assert crowded  # scenes with more graspables than any bin holds are drawn


def test_the_crowd_axis_owns_its_counts_and_draws_its_own_layout():
    with pytest.raises(SceneError, match="crowd axis sets its own counts"):
        SceneConfig(max_cups=3, world=WorldConfig.preset("varied", "crowd"))
    with pytest.raises(SceneError, match="draws its own objects"):
        in_world(sample_scene(3, split="eval"), WorldConfig.preset("varied", "crowd"))
    assert "crowd" in ALL_AXES  # `--axis all` and the varied preset hold the crowd too
    assert WorldConfig.preset("varied", "crowd").new_objects and not WorldConfig.preset("varied", "table").new_objects
    assert max(len(sample_scene(s, split="eval").objects) for s in range(200)) <= 6  # the thesis world as it was
