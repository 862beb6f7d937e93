import math

import pytest

from lcil.scene.objects import BIN_CAPACITY, BIN_OUTER_HALF, CUP_RADIUS, WORKSPACE_X, WORKSPACE_Y, SceneError
from lcil.scene.sampler import (
    MIN_CUP_BIN_CLEARANCE,
    MIN_CUP_CUP_DISTANCE,
    PREFILL_JITTER,
    SceneConfig,
    _bin_corners,
    point_to_bin_distance,
    sample_scene,
)


@pytest.mark.parametrize("seed", range(400))
def test_scenes_follow_the_thesis_constraints(seed):
    scene = sample_scene(seed)
    cups = [scene.objects[i] for i in scene.graspables]
    bins = [scene.objects[i] for i in scene.bins]
    assert 1 <= len(cups) <= 4 and 1 <= len(bins) <= 3 and len(scene.objects) <= 6
    assert len({b.color for b in bins}) == len(bins), "bin colours must be distinct"
    for c in cups:
        assert WORKSPACE_X[0] + CUP_RADIUS <= c.x <= WORKSPACE_X[1] - CUP_RADIUS
        assert WORKSPACE_Y[0] + CUP_RADIUS <= c.y <= WORKSPACE_Y[1] - CUP_RADIUS
        for b in bins:
            assert point_to_bin_distance(c.x, c.y, b) >= MIN_CUP_BIN_CLEARANCE
    for i, a in enumerate(cups):
        for b in cups[i + 1 :]:
            assert math.hypot(a.x - b.x, a.y - b.y) >= MIN_CUP_CUP_DISTANCE
    for b in bins:
        for x, y in _bin_corners(b):
            assert WORKSPACE_X[0] - 1e-9 <= x <= WORKSPACE_X[1] + 1e-9
            assert WORKSPACE_Y[0] - 1e-9 <= y <= WORKSPACE_Y[1] + 1e-9
    for i, a in enumerate(bins):
        for b in bins[i + 1 :]:
            # Centres at least one footprint apart: the squares cannot overlap.
            assert math.hypot(a.x - b.x, a.y - b.y) >= 2 * BIN_OUTER_HALF


def test_same_seed_same_scene_and_splits_differ():
    assert sample_scene(11) == sample_scene(11)
    assert sample_scene(11) != sample_scene(12)
    assert sample_scene(11, split="train") != sample_scene(11, split="eval")


def test_all_count_combinations_occur():
    seen = {(len(s.graspables), len(s.bins)) for s in (sample_scene(i) for i in range(300))}
    assert seen == set(SceneConfig().counts())


def test_config_restricts_counts_and_colours():
    cfg = SceneConfig(min_cups=2, max_cups=2, min_bins=1, max_bins=1, cup_colors=("red",), bin_colors=("blue",))
    for seed in range(20):
        s = sample_scene(seed, cfg)
        assert [s.objects[i].color for i in s.graspables] == ["red", "red"]
        assert [s.objects[i].color for i in s.bins] == ["blue"]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"cup_colors": ("red", "teal")}, "unknown colour 'teal'"),
        ({"max_cups": 5}, "cups must satisfy"),
        ({"min_cups": 0}, "cups must satisfy"),
        ({"max_bins": 4}, "bins must satisfy"),
        ({"min_cups": 4, "min_bins": 3}, "exceed the limit"),
        ({"max_bins": 3, "bin_colors": ("red", "blue")}, "3 bins need as many distinct bin colours"),
        ({"cup_colors": ()}, "no cup colours"),
        ({"bin_colors": ("red", "red")}, "must not repeat"),
        ({"prefill": 1.5}, "prefill is a probability"),
        ({"prefill": -0.1}, "prefill is a probability"),
    ],
)
def test_impossible_configs_are_clear_errors(kwargs, message):
    with pytest.raises(SceneError, match=message):
        SceneConfig(**kwargs)


def test_bad_seed_and_split():
    with pytest.raises(SceneError, match="non-negative"):
        sample_scene(-1)
    with pytest.raises(SceneError, match="unknown split"):
        sample_scene(1, split="valid")


def test_prefilled_bins_add_standing_cups_and_leave_the_rest_of_the_scene_as_it_was():
    """Each bin starts with 1-3 cups (prefill 1), in distinct slots a few mm off their
    centres; the loose objects of every seed are the scene without prefill, object for
    object, and the sampler's default (prefill 0) is the thesis's empty bins."""
    full, seen = SceneConfig(prefill=1.0), set()
    for seed in range(60):
        plain, filled = sample_scene(seed), sample_scene(seed, full)
        assert all(plain.room(b) == BIN_CAPACITY for b in plain.bins) and plain.loose_graspables == plain.graspables
        assert [filled.objects[i] for i in filled.loose_graspables + filled.bins] == [plain.objects[i] for i in plain.graspables + plain.bins]
        for b in filled.bins:
            spec = filled.objects[b]
            inside = [filled.objects[i] for i in filled.graspables if spec.holds(filled.objects[i].x, filled.objects[i].y)]
            assert 1 <= len(inside) <= BIN_CAPACITY - 1 and filled.room(b) == BIN_CAPACITY - len(inside)
            slots = [min(range(4), key=lambda k: math.dist(spec.bin_slot_xy(k), (c.x, c.y))) for c in inside]
            assert len(set(slots)) == len(slots)
            assert all(math.dist(spec.bin_slot_xy(k), (c.x, c.y)) <= PREFILL_JITTER + 1e-9 for k, c in zip(slots, inside))
            seen.update(slots)
    assert seen == {0, 1, 2, 3}
    half = [sample_scene(seed, SceneConfig(prefill=0.5)) for seed in range(200)]
    share = sum(s.room(b) < BIN_CAPACITY for s in half for b in s.bins) / sum(len(s.bins) for s in half)
    assert 0.4 < share < 0.6
