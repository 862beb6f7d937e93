import numpy as np
import pytest

from lcil.scene.commands import (
    Command,
    ObjectPhrase,
    UnsatisfiableCommand,
    draw_command,
    expand,
    satisfiable_commands,
)
from lcil.scene.objects import ObjectSpec, SceneSpec
from lcil.scene.sampler import sample_scene

SCENE = SceneSpec(
    objects=(
        ObjectSpec("cup", "red", 0.40, 0.20),
        ObjectSpec("cup", "blue", 0.35, -0.10),
        ObjectSpec("cup", "red", 0.60, 0.25),
        ObjectSpec("bin", "green", 0.55, -0.20),
        ObjectSpec("bin", "yellow", 0.60, 0.00),
    )
)


def test_sorting_expands_one_pair_per_matching_cup_nearest_first():
    cmd = Command("sorting", (ObjectPhrase("cup", "red", None),), ObjectPhrase("bin", "green"))
    assert cmd.text == "put all the red cups in the green bin"
    subs = expand(cmd, SCENE)
    assert [s.text for s in subs] == ["pick up the red cup", "place it in the green bin"] * 2
    assert [s.target for s in subs] == [0, 3, 2, 3]  # cup 0 is nearer the gripper's home
    assert subs[0].matches == (0, 2) and subs[2].matches == (2,)


def test_kitting_with_two_colours_keeps_the_stated_order():
    cmd = Command(
        "kitting", (ObjectPhrase("cup", "blue", 1), ObjectPhrase("cup", "red", 2)), ObjectPhrase("bin", "yellow")
    )
    assert cmd.text == "put one blue cup and two red cups in the yellow bin"
    subs = expand(cmd, SCENE)
    assert [s.target for s in subs if s.action == "pick"] == [1, 0, 2]
    assert all(s.target == 4 for s in subs if s.action == "place")


def test_colourless_phrases_match_every_cup():
    cmd = Command("kitting", (ObjectPhrase("cup", None, 2),), ObjectPhrase("bin", "green"))
    subs = expand(cmd, SCENE)
    assert subs[0].text == "pick up the cup"
    assert subs[0].matches == (0, 1, 2)


@pytest.mark.parametrize(
    "cups, bin_phrase, message",
    [
        ((ObjectPhrase("cup", "blue", 2),), ObjectPhrase("bin", "green"), "asks for two blue cups"),
        ((ObjectPhrase("cup", "yellow", None),), ObjectPhrase("bin", "green"), "all the yellow cups"),
        ((ObjectPhrase("cup", "red", 1),), ObjectPhrase("bin", None), "2 matching bins"),
        ((ObjectPhrase("cup", "red", 1),), ObjectPhrase("bin", "red"), "0 matching bins"),
    ],
)
def test_unsatisfiable_commands_are_errors(cups, bin_phrase, message):
    with pytest.raises(UnsatisfiableCommand, match=message):
        expand(Command("kitting", cups, bin_phrase), SCENE)


@pytest.mark.parametrize("seed", range(150))
def test_every_generated_command_is_satisfiable(seed):
    scene = sample_scene(seed)
    for kind in ("sorting", "kitting"):
        options = satisfiable_commands(scene, kind)
        assert options
        for cmd in options:
            subs = expand(cmd, scene)
            picks = [s.target for s in subs if s.action == "pick"]
            assert len(set(picks)) == len(picks), "a cup is picked twice"
            assert len(subs) == 2 * len(picks)
    cmd = draw_command(scene, np.random.default_rng(seed))
    assert cmd.kind in ("sorting", "kitting")


# Two loose cups and a green bin that starts with three cups in it (one free slot).
FULLISH = SceneSpec(
    objects=(
        ObjectSpec("cup", "red", 0.40, 0.20),
        ObjectSpec("cup", "red", 0.35, -0.10),
        *(ObjectSpec("cup", "blue", 0.55 + dx, -0.20 + dy) for dx, dy in ((0.0375, 0.0375), (-0.0375, 0.0375), (0.0375, -0.0375))),
        ObjectSpec("bin", "green", 0.55, -0.20),
        ObjectSpec("bin", "yellow", 0.60, 0.10),
    )
)


def test_commands_move_only_loose_cups_and_only_as_many_as_the_bin_has_room_for():
    assert FULLISH.loose_graspables == [0, 1] and [FULLISH.room(b) for b in FULLISH.bins] == [1, 4]
    for kind in ("sorting", "kitting"):
        for cmd in satisfiable_commands(FULLISH, kind):
            subs = expand(cmd, FULLISH)
            assert {s.target for s in subs if s.action == "pick"} <= {0, 1}  # never a cup in a bin
            assert all(set(s.matches) <= {0, 1} for s in subs if s.action == "pick")
            if cmd.bin.color == "green":
                assert len(subs) == 2  # one free slot: one cup
    texts = {c.text for c in satisfiable_commands(FULLISH, "sorting")}
    assert texts == {"put all the red cups in the yellow bin", "put all the cups in the yellow bin"}
    kitting = {c.text for c in satisfiable_commands(FULLISH, "kitting")}
    assert "put one red cup in the green bin" in kitting and "put two red cups in the green bin" not in kitting


def test_a_drawn_kind_with_no_command_falls_back_to_the_other_and_a_named_one_is_an_error():
    one_bin = SceneSpec(objects=tuple(o for o in FULLISH.objects if o.color != "yellow"), seed=7)
    assert satisfiable_commands(one_bin, "sorting") == []  # two red cups, room for one
    for seed in range(10):
        assert draw_command(one_bin, np.random.default_rng(seed)).kind == "kitting"
    with pytest.raises(UnsatisfiableCommand, match="scene 7 allows no sorting command"):
        draw_command(one_bin, np.random.default_rng(0), "sorting")


@pytest.mark.parametrize("seed", range(60))
def test_every_command_of_a_prefilled_scene_fits_its_bin(seed):
    from lcil.scene.sampler import SceneConfig

    scene = sample_scene(seed, SceneConfig(prefill=1.0))
    cmd = draw_command(scene, np.random.default_rng(seed))
    subs = expand(cmd, scene)
    bin_index = subs[1].target
    assert len(subs) // 2 <= scene.room(bin_index)
    assert {s.target for s in subs if s.action == "pick"} <= set(scene.loose_graspables)
