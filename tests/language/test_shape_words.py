"""The shapes axis's words: nouns for the new types, size adjectives, and the parser's
``size`` (issue 15). Commands and wordings come from the recorder's own generator."""

import json
import subprocess
import sys

from pathlib import Path

import numpy as np
import pytest

from lcil.language import generator as G
from lcil.language.grammar import CommandSyntaxError
from lcil.language.parser import SceneObject, UnsatisfiableError, parse, spec_objects
from lcil.scene.commands import expand, satisfiable_commands
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig

LCIL = str(Path(sys.executable).parent / "lcil")
SHAPES = SceneConfig(world=WorldConfig.preset("varied", "shapes"))
TABLE = [
    SceneObject("block", "red", (0.40, 0.20), "large"),
    SceneObject("block", "red", (0.35, 0.05), "small"),
    SceneObject("cup", "blue", (0.60, 0.25), "small"),
    SceneObject("cup", "blue", (0.55, -0.05), "large"),
    SceneObject("cylinder", "green", (0.45, -0.10), "small"),
    SceneObject("bin", "green", (0.50, -0.25), "large"),
    SceneObject("bin", "yellow", (0.62, 0.0), "small"),
]


def _steps(text, objects=TABLE):
    return [(s.action, s.type, s.size, s.color, s.target) for s in parse(text, objects)]


def test_size_words_pick_the_object_of_that_size():
    assert _steps("put all the large blocks in the green bin") == [
        ("pick", "block", "large", None, 0), ("place", "bin", None, "green", 5)]
    assert _steps("pick up the small blue cup") == [("pick", "cup", "small", "blue", 2)]
    assert _steps("pick up the little blue mug and place it in the big bin")[1] == ("place", "bin", "large", None, 5)
    # Without a size, every blue cup fits the words; the nearest the hand is picked.
    (step,) = parse("pick up the blue cup", TABLE)
    assert step.matches == (2, 3) and "size" not in step.to_json()["object"]
    assert parse("take the large red brick", TABLE)[0].to_json()["object"] == {"type": "block", "color": "red", "size": "large"}
    assert _steps("put the cylinder in the small bin") == [("pick", "cylinder", None, None, 4), ("place", "bin", "small", None, 6)]


def test_phrases_without_a_noun_take_any_graspable():
    steps = parse("put everything in the yellow bin", TABLE)
    assert sorted(s.target for s in steps if s.action == "pick") == [0, 1, 2, 3, 4]
    assert {s.type for s in steps if s.action == "pick"} == {"block", "cup", "cylinder"}
    assert [s.target for s in parse("put the red ones in the green bin", TABLE) if s.action == "pick"] == [1, 0]


@pytest.mark.parametrize(
    "command, error, message",
    [
        ("put the cup large in the green bin", CommandSyntaxError, "'large' must stand before the noun"),
        ("pick up the small large block", CommandSyntaxError, "one object phrase names one size"),
        ("put the large cylinder in the green bin", UnsatisfiableError, "large cylinder"),
        # a phrase is quoted back as typed, its size word in its place
        ("put the big green cylinder in the yellow bin", UnsatisfiableError, "'the big green cylinder'"),
        ("put two little red blocks in the green bin", UnsatisfiableError, "'two little red blocks' asks for 2"),
        ("put the little green and yellow cylinders in the green bin", UnsatisfiableError, "'the little yellow cylinders'"),
        ("put the red block in the bin", UnsatisfiableError, "could be any of 2 bins"),
        ("pick up the large bin", UnsatisfiableError, "only cups can be picked up"),
    ],
)
def test_bad_size_words_name_the_problem(command, error, message):
    with pytest.raises(error) as info:
        parse(command, TABLE)
    assert message in str(info.value)


def _expected(command, scene):
    return [(s.action, s.phrase.type, s.phrase.size, s.phrase.color, s.target) for s in expand(command, scene)]


@pytest.mark.parametrize("seed", range(25))
def test_every_shapes_command_and_its_rewordings_parse_to_their_expansion(seed):
    scene = sample_scene(seed, SHAPES, "eval")
    objects = spec_objects(scene)
    rng = np.random.default_rng(seed)
    for kind in ("sorting", "kitting"):
        for command in satisfiable_commands(scene, kind):
            expected = _expected(command, scene)
            assert _steps(command.text, objects) == expected, command.text
            wording = G.surface(G.command_wording(command, rng), rng)
            assert _steps(wording, objects) == expected, wording
            for sub in expand(command, scene)[:2]:
                (got,) = parse(G.paraphrase_subtask(sub, rng), objects)
                assert got.text == sub.text


def test_parse_cli_reads_sizes_and_new_types(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"objects": [
        {"type": "block", "color": "red", "size": "small"}, {"type": "block", "color": "red", "size": "large"},
        {"type": "bin", "color": "blue"}]}))
    proc = subprocess.run([LCIL, "parse", "put the large red block in the blue bin", "--scene", str(scene)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)["subtasks"]
    assert out[0]["object"] == {"type": "block", "color": "red", "size": "large"} and out[0]["text"] == "pick up the large red block"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"objects": [{"type": "block", "color": "red", "size": "medium"}]}))
    proc = subprocess.run([LCIL, "parse", "pick up the block", "--scene", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2 and "unknown size 'medium'" in proc.stderr


def test_size_superlatives_choose_by_size_class():
    assert _steps("put the red block in the largest bin") == [("pick", "block", None, "red", 1), ("place", "bin", None, "green", 5)]
    assert _steps("pick up the smallest red block") == [("pick", "block", "small", "red", 1)]  # the step names the size
    assert _steps("put the biggest blue cup in the smallest bin")[0][-1] == 3
    # The bins' position superlatives read as a location too.
    assert _steps("put the cylinder in the leftmost bin")[1] == ("place", "bin", None, "yellow", 6)
    with pytest.raises(UnsatisfiableError, match="could be any of 2 small"):
        parse("pick up the smallest cup", [SceneObject("cup", "red", (0.4, 0.0), "small"), SceneObject("cup", "blue", (0.5, 0.1), "small")])


def test_sizes_reach_every_construction():
    table = [*TABLE, SceneObject("block", "blue", (0.45, 0.12), "large")]
    steps = parse("put the large red and blue blocks in the green bin", table)
    assert [(s.size, s.color, s.target) for s in steps if s.action == "pick"] == [("large", "red", 0), ("large", "blue", 7)]
    assert [s.target for s in parse("put the large non-red blocks in the green bin", table) if s.action == "pick"] == [7]
    assert _steps("pick up the large red one", table) == [("pick", "block", "large", "red", 0)]
    # The step names a size where the words' colour leaves both sizes on the table.
    (pick, _) = parse("put every block except the large ones in the green bin", table)
    assert (pick.target, pick.size, pick.text, pick.matches) == (1, "small", "pick up the small red block", (1,))
    assert parse("pick up the largest red block", table)[0].text == "pick up the large red block"
    # Recovery asks whether a command can grow; a size word must not break it.
    from lcil.language.parser import can_grow

    assert can_grow("put all the large blocks in the green bin") and not can_grow("put one large block in the green bin")
