"""The world presets as plain data: what each axis draws, what stays put, what is held out."""

import json
import math

import pytest

from lcil.scene import world as W
from lcil.scene.objects import CUP_RADIUS, SHAPES, WORKSPACE_X, WORKSPACE_Y, SceneError, SceneSpec
from lcil.scene.sampler import SceneConfig, point_to_bin_distance, sample_scene
from lcil.scene.world import ALL_AXES, LOOK_AXES, WorldConfig, in_world


def varied(axis=None) -> SceneConfig:
    return SceneConfig(world=WorldConfig.preset("varied", axis))


def test_the_thesis_world_adds_nothing_to_a_scene():
    scene = sample_scene(7)
    assert scene.world is None and "world" not in scene.to_dict()  # the scene JSON as before
    assert WorldConfig.preset("thesis") == WorldConfig() and WorldConfig().label == "thesis"


def looks() -> SceneConfig:
    """Every look axis together, the thesis's objects."""
    return SceneConfig(world=WorldConfig("varied", LOOK_AXES))


@pytest.mark.parametrize("axis", [*LOOK_AXES, "looks"])
@pytest.mark.parametrize("split", ["train", "eval"])
def test_an_axis_changes_the_look_but_not_the_layout(axis, split):
    config = looks() if axis == "looks" else varied(axis)
    for seed in range(5):
        plain, dressed = sample_scene(seed, split=split), sample_scene(seed, config, split)
        assert dressed.objects == plain.objects  # same objects, poses, so the same command
        assert dressed.world == sample_scene(seed, config, split).world  # a function of the seed
        on = LOOK_AXES if axis == "looks" else (axis,)
        assert dressed.world.axes == on
        for name in LOOK_AXES:
            value = getattr(dressed.world, name)
            assert (bool(value) if name == "clutter" else value is not None) == (name in on), name
        assert len(dressed.world.shades) == len(dressed.objects)  # every look axis jitters the shades


def test_an_object_axis_alone_keeps_the_thesis_look():
    for axis in ("shapes", "crowd"):
        for seed in range(5):
            world = sample_scene(seed, varied(axis), "eval").world
            assert world.axes == (axis,) and world.shades == () and world.unseen == ()
            assert world.lighting is None and world.table is None and world.camera is None and not world.clutter


def test_each_axis_draws_the_same_values_whichever_other_axes_are_on():
    for seed in range(5):
        alone = {a: sample_scene(seed, varied(a), "eval").world for a in LOOK_AXES}
        both = sample_scene(seed, looks(), "eval").world
        assert both.lighting == alone["lighting"].lighting
        assert both.table == alone["table"].table
        assert both.camera == alone["camera"].camera
        assert both.clutter == alone["clutter"].clutter
        assert both.shades == alone["lighting"].shades
        # with the object axes on too, the objects are new, the light, table and camera not
        every = sample_scene(seed, varied(), "eval").world
        assert every.axes == ALL_AXES
        assert (every.lighting, every.table, every.camera) == (both.lighting, both.table, both.camera)


def test_the_varied_preset_holds_every_axis_and_its_scenes_lay_out():
    assert set(ALL_AXES) == set(W.AXES) and WorldConfig.preset("varied") == WorldConfig.preset("varied", "all")
    assert WorldConfig.preset("varied", "looks") == WorldConfig("varied", LOOK_AXES)
    assert WorldConfig.preset("varied").label == "varied" and WorldConfig("varied", LOOK_AXES).label == "varied/" + "+".join(LOOK_AXES)
    kinds, sizes = set(), []
    for seed in range(300):  # crowded tables of large bins and graspables included
        scene = sample_scene(seed, varied(), "eval")
        n = len(scene.objects)
        assert 7 <= n <= 10 and 2 <= len(scene.bins) <= 3 and 4 <= len(scene.graspables) <= 7, seed
        kinds |= {(o.type, o.size) for o in scene.objects}
        sizes.append(n)
        assert scene.world.lighting is not None and scene.world.table is not None and scene.world.camera is not None
    assert kinds == set(SHAPES)  # every type in both sizes
    assert set(sizes) == {7, 8, 9, 10}


def test_clutter_beside_the_shapes_axis_is_round_only():
    """A box or a standing cylinder there would be a block or a cylinder no command names."""
    seen = set()
    for seed in range(300):
        for split in ("train", "eval"):
            seen |= {d.shape for d in sample_scene(seed, varied(), split).world.clutter}
    assert seen == {"sphere", "capsule", "ellipsoid"}
    alone = set()
    for seed in range(100):
        alone |= {d.shape for d in sample_scene(seed, varied("clutter"), "eval").world.clutter}
    assert {"box", "cylinder"} <= alone  # the clutter axis alone keeps its lookalikes


def _inside(value, lo_hi):
    return lo_hi[0] <= value <= lo_hi[1]


def test_training_scenes_never_draw_a_held_out_value_and_evaluation_scenes_do():
    train = [sample_scene(s, varied(), "train").world for s in range(150)]
    assert all(w.unseen == () for w in train)
    for w in train:
        light, table = w.lighting, w.table
        assert _inside(light.elevation_deg, W.ELEVATION_DEG[0]) and _inside(light.kelvin, W.KELVIN[0])
        assert _inside(light.intensity, W.INTENSITY[0])
        assert table.texture in W.TABLE_TEXTURES[0]
        for name, bound in W.CAMERA_BOUNDS.items():
            assert abs(getattr(w.camera, name)) <= bound / 2 + 1e-12
        for d in w.clutter:
            assert d.shape in W.CLUTTER_SHAPES[0] and d.colour not in W.HELD_OUT_COLOURS
    evaluation = [sample_scene(s, varied(), "eval").world for s in range(150)]
    unseen = {name for w in evaluation for name in w.unseen}
    for name in ("lighting.kelvin", "lighting.elevation", "table.texture", "table.colour", "camera.dx",
                 "clutter.shape", "clutter.colour"):
        assert name in unseen, name
    assert {w.table.texture for w in evaluation} & set(W.TABLE_TEXTURES[1])
    assert any(W.KELVIN[1][0] <= w.lighting.kelvin < W.KELVIN[1][1] for w in evaluation)
    assert any(d.shape in W.CLUTTER_SHAPES[1] for w in evaluation for d in w.clutter)
    # each recorded "unseen" name is true of its value
    for w in evaluation:
        if "lighting.kelvin" in w.unseen:
            assert _inside(w.lighting.kelvin, W.KELVIN[1])
        if "table.texture" in w.unseen:
            assert w.table.texture in W.TABLE_TEXTURES[1]


def test_distractors_leave_the_gripper_room_around_every_cup_and_bin():
    counts = []
    for seed in range(120):
        scene = sample_scene(seed, varied("clutter"), "eval")
        clutter = scene.world.clutter
        counts.append(len(clutter))
        for d in clutter:
            r = d.reach
            assert WORKSPACE_X[0] + r <= d.x <= WORKSPACE_X[1] - r and WORKSPACE_Y[0] + r <= d.y <= WORKSPACE_Y[1] - r
            for o in scene.objects:
                if o.type == "cup":
                    assert math.hypot(d.x - o.x, d.y - o.y) >= r + CUP_RADIUS + W.CLUTTER_CUP_GAP
                else:
                    assert point_to_bin_distance(d.x, d.y, o) >= r + W.CLUTTER_BIN_GAP
            for e in clutter:
                if e is not d:
                    assert math.hypot(d.x - e.x, d.y - e.y) >= r + e.reach + W.CLUTTER_GAP - 1e-12
    # a table full of bins may have no room left (1 of the 600 evaluation scenes)
    assert counts.count(0) <= 1 and max(counts) == W.CLUTTER_COUNT[1] and min(counts) >= 0


def test_shades_stay_inside_their_colour_name():
    import colorsys

    from lcil.scene.objects import COLORS

    for seed in range(60):
        scene = sample_scene(seed, varied("table"), "eval")
        for obj, rgb in zip(scene.objects, scene.world.shades):
            h0 = colorsys.rgb_to_hsv(*COLORS[obj.color])[0]
            h = colorsys.rgb_to_hsv(*rgb)[0]
            assert min(abs(h - h0), 1 - abs(h - h0)) * 360 <= W.SHADE_HUE_DEG[1][1] + 1e-6


def test_a_world_round_trips_through_the_scene_json():
    for config in (looks(), varied()):
        scene = sample_scene(3, config, "eval")
        again = SceneSpec.from_dict(json.loads(scene.to_json()))
        assert again.world == scene.world and again.objects == scene.objects
    assert in_world(sample_scene(3, split="eval"), WorldConfig("varied", LOOK_AXES)).world == sample_scene(3, looks(), "eval").world


def test_the_light_colour_follows_its_temperature():
    warm, daylight, cool = W.kelvin_rgb(3000), W.kelvin_rgb(6600), W.kelvin_rgb(9000)
    assert warm[0] == 1.0 and warm[2] < 0.6  # red-orange
    assert min(daylight) > 0.95  # near white
    assert cool[2] == 1.0 and cool[0] < 0.95  # blue-ish


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: WorldConfig.preset("shiny"), "unknown world 'shiny'; choose from thesis, varied"),
        (lambda: WorldConfig.preset("varied", "weather"), "unknown world axis 'weather'"),
        (lambda: WorldConfig.preset("thesis", "lighting"), "--axis lighting needs --world varied"),
        (lambda: WorldConfig("thesis", ("table",)), "the thesis world has no axes to vary"),
    ],
)
def test_a_bad_world_is_a_clear_error(make, message):
    with pytest.raises(SceneError, match=message.replace("(", r"\(")):
        make()


def test_a_malformed_world_in_a_scene_file_is_a_clear_error():
    scene = sample_scene(3, varied(), "eval").to_dict()
    del scene["world"]["preset"]
    with pytest.raises(SceneError, match="its world has a missing or invalid 'preset'"):
        SceneSpec.from_dict(scene)
