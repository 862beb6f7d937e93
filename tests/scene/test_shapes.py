"""The shapes axis as plain data: sizes, the scene description's new keys, the layout and
the commands that name types and sizes (issue 15's world; no simulator)."""

import json
import math

import pytest

from lcil.scene.commands import ObjectPhrase, draw_command, expand, satisfiable_commands
from lcil.scene.objects import (
    BIN_CAPACITY,
    CUP_RADIUS,
    DEFAULT_SIZE,
    GRASPABLE_TYPES,
    SHAPES,
    SIZES,
    ObjectSpec,
    SceneError,
    SceneSpec,
    class_id,
    decode_class,
)
from lcil.scene.sampler import MIN_BIN_GAP, MIN_GAP, SceneConfig, bin_fits, point_to_bin_distance, sample_scene
from lcil.scene.world import ALL_AXES, WorldConfig

SHAPES_WORLD = SceneConfig(world=WorldConfig.preset("varied", "shapes"))


def test_every_type_comes_in_both_sizes_and_the_thesis_objects_keep_theirs():
    for t in (*GRASPABLE_TYPES, "bin"):
        small, large = SHAPES[(t, "small")], SHAPES[(t, "large")]
        assert small.half_x * small.half_y < large.half_x * large.half_y  # the large one covers more table
    # Without a size, an object is the thesis's cup or bin, as a scene file from before sizes says.
    assert ObjectSpec("cup", "red", 0.4, 0.0).shape.radius == CUP_RADIUS
    assert ObjectSpec("bin", "red", 0.4, 0.0).shape == SHAPES[("bin", DEFAULT_SIZE["bin"])]
    with pytest.raises(SceneError, match="unknown size 'huge'"):
        ObjectSpec("cup", "red", 0.4, 0.0, size="huge")


def test_graspables_fit_the_hand_and_the_slots():
    for t in GRASPABLE_TYPES:
        for size in SIZES:
            s = SHAPES[(t, size)]
            assert s.width <= 0.05  # the hand's 8 cm stroke leaves 1.5 cm each side
            assert s.height >= 0.06  # held above a bin's 4 cm walls, as the thesis's cup
            # Placed with its closing axis along a slot's diagonal, it stays inside the slot.
            corner = max(abs(s.half_x * math.cos(a) - s.half_y * math.sin(a)) for a in (math.pi / 4, -math.pi / 4))
            assert (s.radius if s.round else corner) < SHAPES[("bin", "small")].slot_offset


def test_new_types_get_new_class_ids_and_the_thesis_ids_stay():
    assert class_id("cup", "red") == 1 and class_id("bin", "purple") == 12
    ids = {class_id(t, c) for t in ("block", "cylinder") for c in ("red", "green", "blue", "yellow", "orange", "purple")}
    assert min(ids) == 13 and max(ids) == 24
    assert decode_class(class_id("block", "blue")) == ("block", "blue")


def test_scene_description_gains_size_and_yaw_additively():
    scene = sample_scene(4, SHAPES_WORLD, "eval")
    d = json.loads(scene.to_json())
    for o, spec in zip(d["objects"], scene.objects, strict=True):
        assert {"type", "color", "x", "y", "yaw", "size"} <= set(o)
        assert o["size"] == spec.size and o["yaw"] == spec.yaw
    assert SceneSpec.from_dict(d).objects == scene.objects
    # A description without sizes (written before them) reads as the thesis's objects.
    old = {"objects": [{"type": "cup", "color": "red", "x": 0.4, "y": 0.1}, {"type": "bin", "color": "blue", "x": 0.5, "y": -0.2}]}
    assert [o.size for o in SceneSpec.from_dict(old).objects] == [DEFAULT_SIZE["cup"], DEFAULT_SIZE["bin"]]


def test_the_thesis_world_and_the_look_axes_hold_only_thesis_cups_and_bins():
    looks = SceneConfig(world=WorldConfig("varied", tuple(a for a in ALL_AXES if a not in ("shapes", "crowd"))))
    for config in (SceneConfig(), looks):
        for seed in range(40):
            for o in sample_scene(seed, config, "eval").objects:
                assert (o.type, o.size) in (("cup", DEFAULT_SIZE["cup"]), ("bin", DEFAULT_SIZE["bin"]))


def test_shapes_layouts_draw_every_type_and_size_without_collisions():
    seen = set()
    for seed in range(150):
        scene = sample_scene(seed, SHAPES_WORLD, "train")
        objects = scene.objects
        seen |= {(o.type, o.size) for o in objects}
        graspables = [objects[i] for i in scene.graspables]
        bins = [objects[i] for i in scene.bins]
        for k, a in enumerate(graspables):
            for b in graspables[k + 1:]:
                assert math.hypot(a.x - b.x, a.y - b.y) >= a.shape.radius + b.shape.radius + MIN_GAP - 1e-9
            for b in bins:
                assert not b.holds(a.x, a.y)
        for k, b in enumerate(bins):
            assert bin_fits(b, bins[:k] + bins[k + 1:])
            for a in graspables:  # room for the open hand beside every wall
                assert point_to_bin_distance(a.x, a.y, b) >= a.shape.radius + MIN_BIN_GAP - 1e-9
    assert seen == set(SHAPES)


def test_shapes_draw_from_a_stream_of_their_own():
    """The counts and colours are the thesis scene's: only the kinds (and so the layout) change."""
    for seed in range(30):
        plain, shaped = sample_scene(seed, SceneConfig(), "eval"), sample_scene(seed, SHAPES_WORLD, "eval")
        assert sorted(o.color for o in plain.objects if o.type == "bin") == sorted(o.color for o in shaped.objects if o.type == "bin")
        assert sorted(o.color for o in plain.objects if o.graspable) == sorted(o.color for o in shaped.objects if o.graspable)
        assert sample_scene(seed, SHAPES_WORLD, "eval") == shaped  # reproducible from the seed
        assert shaped != plain and all(o.graspable == (o.type != "bin") for o in shaped.objects)


def _scene(*objects):
    return SceneSpec(objects=tuple(objects), seed=0)


def test_commands_name_types_and_sizes_where_the_scene_needs_them():
    scene = _scene(
        ObjectSpec("block", "red", 0.40, 0.20, 0.3, "large"),
        ObjectSpec("block", "red", 0.40, 0.05, 1.0, "small"),
        ObjectSpec("cup", "blue", 0.60, 0.25, 0.0, "small"),
        ObjectSpec("bin", "green", 0.50, -0.20, 0.0, "large"),
        ObjectSpec("bin", "yellow", 0.40, -0.25, 0.0, "small"),
    )
    texts = {c.text for kind in ("sorting", "kitting") for c in satisfiable_commands(scene, kind)}
    assert "put all the large blocks in the green bin" in texts
    assert "put all the red blocks in the large bin" in texts  # the only large bin
    assert "put one blue cup and one red block in the small bin" in texts
    assert not any("small cup" in t for t in texts)  # one cup size on the table: no size to name
    (command,) = [c for c in satisfiable_commands(scene, "sorting") if c.text == "put all the large blocks in the green bin"]
    subtasks = expand(command, scene)
    assert [s.text for s in subtasks] == ["pick up the large block", "place it in the green bin"]
    assert subtasks[0].target == 0 and subtasks[0].matches == (0,)
    assert ObjectPhrase("block", "red", 2, "small").describe() == "two small red blocks"


def test_commands_respect_a_bins_room_and_draw_reproducibly():
    import numpy as np

    for seed in range(60):
        scene = sample_scene(seed, SHAPES_WORLD, "train")
        for kind in ("sorting", "kitting"):
            for command in satisfiable_commands(scene, kind):
                subtasks = expand(command, scene)
                (bin_index,) = {s.target for s in subtasks[1::2]}
                assert len(subtasks) // 2 <= scene.room(bin_index) <= BIN_CAPACITY
                for s in subtasks[::2]:
                    o = scene.objects[s.target]
                    assert o.type == s.phrase.type and s.phrase.size in (None, o.size)
        a = draw_command(scene, np.random.default_rng(seed))
        assert a == draw_command(scene, np.random.default_rng(seed))


def test_only_a_block_has_a_grasp_that_turns_with_it():
    """One predicate serves the recorder's yaw, the detectors' and the table's turn columns."""
    from lcil.scene.objects import SHAPES, grasp_turns

    assert {t for (t, _), s in SHAPES.items() if s.turns} == {"block"}
    assert [t for t in ("cup", "cylinder", "block", "bin") if grasp_turns(t)] == ["block"]
