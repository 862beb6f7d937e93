"""The command parser: grammar, errors, sub-task expansion, extensions."""

import numpy as np
import pytest

from lcil.scene.commands import expand, satisfiable_commands
from lcil.language import generator as G
from lcil.language.parser import (
    CommandSyntaxError,
    ParseError,
    SceneFileError,
    UnsatisfiableError,
    load_scene,
    parse,
    spec_objects,
)
from lcil.scene.sampler import sample_scene

SCENE = load_scene(
    {
        "objects": [
            {"type": "cup", "color": "red", "position": [0.40, 0.20]},
            {"type": "cup", "color": "blue", "position": [0.35, -0.10]},
            {"type": "cup", "color": "blue", "position": [0.60, 0.25]},
            {"type": "bin", "color": "green", "position": [0.55, -0.20]},
            {"type": "bin", "color": "yellow", "position": [0.60, 0.00]},
        ]
    }
)


def steps(command, scene=SCENE):
    return [(s.action, s.color, s.target) for s in parse(command, scene)]


def test_the_issue_example_expands_in_stated_order():
    assert steps("put two blue cups and one red cup in the green bin") == [
        ("pick", "blue", 1), ("place", "green", 3),
        ("pick", "blue", 2), ("place", "green", 3),
        ("pick", "red", 0), ("place", "green", 3),
    ]
    texts = [s.text for s in parse("put two blue cups and one red cup in the green bin", SCENE)]
    assert texts[:2] == ["pick up the blue cup", "place it in the green bin"]


@pytest.mark.parametrize(
    "command, expected",
    [
        ("put all the blue cups in the yellow bin", [("pick", "blue", 1), ("place", "yellow", 4), ("pick", "blue", 2), ("place", "yellow", 4)]),
        ("pick up the red cup and place it in the green bin", [("pick", "red", 0), ("place", "green", 3)]),
        ("pick up the red cup", [("pick", "red", 0)]),
        ("place it in the yellow bin", [("place", "yellow", 4)]),
        ("put one red cup and one blue cup in the green bin", [("pick", "red", 0), ("place", "green", 3), ("pick", "blue", 1), ("place", "green", 3)]),
        # Beyond the thesis: capitals, full stop, particle after the object, synonyms.
        ("Pick the red cup up.", [("pick", "red", 0)]),
        ("grab the red mug", [("pick", "red", 0)]),
        ("take the red cup and drop it into the yellow box", [("pick", "red", 0), ("place", "yellow", 4)]),
        ("move every blue mug into the green basket", [("pick", "blue", 1), ("place", "green", 3), ("pick", "blue", 2), ("place", "green", 3)]),
        ("put the blue cups in the green bin", [("pick", "blue", 1), ("place", "green", 3), ("pick", "blue", 2), ("place", "green", 3)]),
        ("put 2 blue cups in the yellow bin", [("pick", "blue", 1), ("place", "yellow", 4), ("pick", "blue", 2), ("place", "yellow", 4)]),
        ("pick up the red cup then put it in the green bin", [("pick", "red", 0), ("place", "green", 3)]),
        # Spatial references, resolved with positions (y is the robot's left).
        ("pick up the leftmost cup", [("pick", None, 2)]),
        ("grab the rightmost blue cup", [("pick", "blue", 1)]),
        ("take the nearest cup", [("pick", None, 1)]),
        ("put the cup nearest the green bin in the yellow bin", [("pick", None, 1), ("place", "yellow", 4)]),
        ("put the cup closest to the green bin in the yellow bin", [("pick", None, 1), ("place", "yellow", 4)]),
        ("put the cup farthest from the green bin in the yellow bin", [("pick", None, 2), ("place", "yellow", 4)]),
    ],
)
def test_commands_expand(command, expected):
    assert steps(command) == expected


@pytest.mark.parametrize(
    "command, error, message",
    [
        ("put the red cup", CommandSyntaxError, "expected a location such as 'in the blue bin' after 'cup'"),
        ("put all the red cup in the green bin", CommandSyntaxError, "expected a plural noun such as 'cups', got 'cup'"),
        ("the red cup in the green bin", CommandSyntaxError, "expected a verb such as 'put' or 'pick up' at the start"),
        ("put the red cup in blue bin", CommandSyntaxError, "after 'in' expected 'the', got 'blue'"),
        ("put the red cup in the green bin the blue cup", CommandSyntaxError, "unexpected 'the blue cup' after 'bin'"),
        ("put in the green bin", CommandSyntaxError, "expected an object such as 'the red cup'"),
        ("put the red cup and in the green bin", CommandSyntaxError, "after 'and'"),
        ("", CommandSyntaxError, "empty command"),
        ("put it", CommandSyntaxError, "expected a location such as 'in the blue bin' after 'it'"),
        ("put the shiny cup in the green bin", CommandSyntaxError, "unknown word 'shiny'; colours are: red"),
        ("put the red plate in the green bin", CommandSyntaxError, "unknown word 'plate'; objects are: cup"),
        ("put the red bowl in the green bin", CommandSyntaxError, "'bowl' is not an object"),
        ("put the red cup in the green cup", CommandSyntaxError, "a location must be a bin"),
        ("put the leftmost cups in the green bin", CommandSyntaxError, "'leftmost' picks one object"),
        ("put the red cup in the bin", UnsatisfiableError, "could be any of 2 bins (green, yellow)"),
        ("put two red cups in the green bin", UnsatisfiableError, "asks for 2 but the scene has 1 red cup"),
        ("put all the yellow cups in the green bin", UnsatisfiableError, "no yellow cups"),
        ("put the teal cup in the green bin", UnsatisfiableError, "0 teal cups"),
        ("put the red cup in the purple bin", UnsatisfiableError, "no purple bin"),
        ("pick up the green bin", UnsatisfiableError, "only cups can be picked up"),
        ("pick up two cups", UnsatisfiableError, "holds one at a time"),
        ("pick up the red cup and put the blue cup in the green bin", UnsatisfiableError, "must place it"),
    ],
)
def test_bad_commands_name_the_problem(command, error, message):
    with pytest.raises(error) as info:
        parse(command, SCENE)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_a_cup_is_picked_once_even_when_two_phrases_fit_it():
    # "one blue cup" takes the nearer blue cup, "all the cups" the rest.
    assert [t for _, _, t in steps("put one blue cup and all the cups in the green bin")][::2] == [1, 0, 2]
    with pytest.raises(UnsatisfiableError, match="left"):
        parse("put two blue cups and one blue cup in the green bin", SCENE)


def test_without_positions_order_follows_the_scene_and_spatial_words_need_positions():
    scene = load_scene({"objects": [{"type": "cup", "color": "red"}, {"type": "cup", "color": "red"}, {"type": "bin", "color": "blue"}]})
    assert steps("put all the red cups in the blue bin", scene) == [("pick", "red", 0), ("place", "blue", 2), ("pick", "red", 1), ("place", "blue", 2)]
    assert steps("put the cups in the bin", scene)[1] == ("place", None, 2)  # the only bin
    with pytest.raises(SceneFileError, match="needs object positions"):
        parse("pick up the leftmost cup", scene)


def test_bounding_boxes_give_positions():
    scene = load_scene(
        {"objects": [{"type": "cup", "color": "red", "bbox": [0.1, 0.4, 0.2, 0.5]}, {"type": "cup", "color": "red", "bbox": [0.7, 0.4, 0.8, 0.5]}]}
    )
    assert steps("pick up the leftmost cup", scene) == [("pick", None, 0)]  # left in the image


@pytest.mark.parametrize(
    "scene, message",
    [
        ({"things": []}, "a scene is"),
        ({"objects": [{"type": "plate", "color": "red"}]}, "'type' must be one of cup, bin, block, cylinder"),
        ({"objects": [{"type": "cup", "color": "chartreuse"}]}, "unknown colour 'chartreuse'"),
        ({"objects": [{"type": "cup", "color": "red", "position": ["a"]}]}, "unreadable position"),
    ],
)
def test_bad_scene_descriptions(scene, message):
    with pytest.raises(SceneFileError, match=message):
        load_scene(scene)


def _expected(command, scene):
    return [(s.action, s.phrase.type, s.phrase.color, s.target, s.matches) for s in expand(command, scene)]


def _got(text, objects):
    return [(s.action, s.type, s.color, s.target, s.matches) for s in parse(text, objects)]


@pytest.mark.parametrize("seed", range(120))
def test_generated_commands_parse_to_their_known_expansions(seed):
    """Every sorting and kitting command the scene allows, canonical and reworded."""
    scene = sample_scene(seed)
    objects = spec_objects(scene)
    rng = np.random.default_rng(seed)
    for kind in ("sorting", "kitting"):
        for command in satisfiable_commands(scene, kind):
            expected = _expected(command, scene)
            assert _got(command.text, objects) == expected, command.text
            wording = G.surface(G.command_wording(command, rng), rng)
            assert _got(wording, objects) == expected, wording


@pytest.mark.parametrize("seed", range(40))
def test_sub_task_wordings_parse_to_the_sub_task(seed):
    scene = sample_scene(seed)
    objects = spec_objects(scene)
    rng = np.random.default_rng(seed)
    command = satisfiable_commands(scene, "kitting")[0]
    for sub in expand(command, scene)[:2]:
        for _ in range(10):
            text = G.paraphrase_subtask(sub, rng)
            (got,) = parse(text, objects)
            assert (got.action, got.type, got.color) == (sub.action, sub.phrase.type, sub.phrase.color), text
            assert got.text == sub.text


def test_parse_rejects_non_text():
    with pytest.raises(ParseError):
        parse(None, SCENE)
