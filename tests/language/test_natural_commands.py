"""Commands beyond the thesis grammar: each construction, both command sets, typos, fuzz."""

import io
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lcil.cli import main
from lcil.language import generator as G
from lcil.language import natural as N
from lcil.language import vocabulary as V
from lcil.language.bench import natural_set_score, read_command_set, score_command_set
from lcil.language.parser import CommandSyntaxError, ParseError, UnknownWordError, UnsatisfiableError, load_scene, parse
from lcil.language.tagger import normalise
from lcil.scene.commands import expand, satisfiable_commands
from lcil.scene.sampler import sample_scene

HANDWRITTEN = Path(__file__).parent / "data" / "handwritten_commands.txt"

# cups 0 red, 1 blue, 2 blue, 5 green; bins 3 green, 4 yellow. Nearest the gripper's
# home first: 5, 1, 0, 2.
SCENE = load_scene(
    {
        "objects": [
            {"type": "cup", "color": "red", "position": [0.40, 0.20]},
            {"type": "cup", "color": "blue", "position": [0.35, -0.10]},
            {"type": "cup", "color": "blue", "position": [0.60, 0.25]},
            {"type": "bin", "color": "green", "position": [0.55, -0.20]},
            {"type": "bin", "color": "yellow", "position": [0.60, 0.00]},
            {"type": "cup", "color": "green", "position": [0.30, 0.10]},
        ]
    }
)


def steps(command, scene=SCENE):
    return [(s.action[:2], s.color, s.target) for s in parse(command, scene)]


RED_TO_GREEN = [("pi", "red", 0), ("pl", "green", 3)]


@pytest.mark.parametrize(
    "command",
    [
        "please put the red cup in the green bin",
        "can you put the red cup in the green bin, thanks",
        "Could you please put the red cup in the green bin?",
        "would you kindly put the red cup into the green bin",
        "put the red cup in the green bin please",
        "hey robot, put the red cup in the green bin",
        "i want you to put the red cup in the green bin",
        "put the red cup in the green bin, thank you very much",
        "grab me the red cup and put it in the green bin",
    ],
)
def test_polite_frames_around_a_command(command):
    assert steps(command) == RED_TO_GREEN


@pytest.mark.parametrize(
    "command, expected",
    [
        ("put the green and blue cups in the yellow bin", [("pi", "green", 5), ("pl", "yellow", 4), ("pi", "blue", 1), ("pl", "yellow", 4), ("pi", "blue", 2), ("pl", "yellow", 4)]),
        ("put the red, green and blue cups in the yellow bin", [("pi", "red", 0), ("pl", "yellow", 4), ("pi", "green", 5), ("pl", "yellow", 4), ("pi", "blue", 1), ("pl", "yellow", 4), ("pi", "blue", 2), ("pl", "yellow", 4)]),
        ("put one red and two blue cups in the green bin", [("pi", "red", 0), ("pl", "green", 3), ("pi", "blue", 1), ("pl", "green", 3), ("pi", "blue", 2), ("pl", "green", 3)]),
        ("put a red and a green cup in the yellow bin", [("pi", "red", 0), ("pl", "yellow", 4), ("pi", "green", 5), ("pl", "yellow", 4)]),
        ("put both the red and the green cup in the yellow bin", [("pi", "red", 0), ("pl", "yellow", 4), ("pi", "green", 5), ("pl", "yellow", 4)]),
    ],
)
def test_colours_coordinated_before_one_noun(command, expected):
    assert steps(command) == expected


@pytest.mark.parametrize(
    "command",
    [
        "put the blue cup in the green bin and the red cup in the yellow bin",
        "put the blue cup in the green bin, then the red cup in the yellow bin",
        "put the blue cup in the green bin then put the red cup in the yellow bin",
        "put the blue cup in the green bin. Put the red cup in the yellow bin.",
        "pick up the blue cup and place it in the green bin, then pick up the red cup and put it in the yellow bin",
    ],
)
def test_several_destinations(command):
    assert steps(command) == [("pi", "blue", 1), ("pl", "green", 3), ("pi", "red", 0), ("pl", "yellow", 4)]


def test_a_part_without_verb_or_location_goes_where_the_last_went():
    assert steps("put the blue cups in the yellow bin, then the red one") == [
        ("pi", "blue", 1), ("pl", "yellow", 4), ("pi", "blue", 2), ("pl", "yellow", 4), ("pi", "red", 0), ("pl", "yellow", 4),
    ]
    assert steps("put the red cup in the green bin and the rest in the yellow bin") == [
        ("pi", "red", 0), ("pl", "green", 3), ("pi", None, 5), ("pl", "yellow", 4), ("pi", None, 1), ("pl", "yellow", 4), ("pi", None, 2), ("pl", "yellow", 4),
    ]


@pytest.mark.parametrize(
    "command",
    [
        "sort the cups by colour",
        "sort them by color",
        "sort the cups into the bins",
        "put every cup into the bin that matches its colour",
        "put each cup in the bin of its colour",
        "put the cups in the bins of the same colour",
        "put every cup in the matching bin",
        "put each cup into its matching bin",
        "put the cups in their bins",
        "put every cup in the bin that has the same colour",
    ],
)
def test_sorting_by_property_sends_each_cup_to_its_own_colour(command):
    # Only the green cup has a bin of its colour: the others stay, and its pick names it.
    assert steps(command) == [("pi", "green", 5), ("pl", "green", 3)]


def test_sorting_by_colour_needs_a_cup_with_a_bin_of_its_colour():
    scene = load_scene({"objects": [{"type": "cup", "color": "red"}, {"type": "bin", "color": "blue"}]})
    with pytest.raises(UnsatisfiableError, match="no cup has a bin of its colour"):
        parse("sort the cups by colour", scene)
    with pytest.raises(CommandSyntaxError, match="its own bin"):
        parse("sort the cups into the green bin", SCENE)


@pytest.mark.parametrize(
    "command, expected",
    [
        ("put every cup except the blue ones in the yellow bin", [5, 0]),
        ("put all but the green cup in the yellow bin", [1, 0, 2]),
        ("put all the cups other than the red one in the yellow bin", [5, 1, 2]),
        ("put everything except the red and blue cups in the yellow bin", [5]),
        ("put every cup in the yellow bin except the blue ones", [5, 0]),
        ("put all the cups apart from the green one into the yellow bin", [1, 0, 2]),
        ("put every cup that is not blue in the yellow bin", [5, 0]),
        ("put the cups that aren't red or green in the yellow bin", None),
        ("put the cups that aren't red in the yellow bin", [5, 1, 2]),
        ("put all the non-red cups in the yellow bin", [5, 1, 2]),
        ("put every non-blue cup in the yellow bin", [5, 0]),
    ],
)
def test_exclusion_names_each_picked_cups_colour(command, expected):
    if expected is None:  # "or" joins no colours here: refused, never guessed
        with pytest.raises(ParseError):
            parse(command, SCENE)
        return
    out = parse(command, SCENE)
    picks = [s for s in out if s.action == "pick"]
    assert [s.target for s in picks] == expected
    # The policy reads only the words: each pick must name its cup's colour, so that
    # the cups left out are never among the objects the words fit.
    assert all(s.color == SCENE[s.target].color and all(SCENE[m].color == s.color for m in s.matches) for s in picks)


@pytest.mark.parametrize(
    "command, expected",
    [
        ("put a blue cup in the green bin", [("pi", "blue", 1), ("pl", "green", 3)]),
        ("pick up a cup", [("pi", None, 5)]),
        ("put both blue cups in the green bin", [("pi", "blue", 1), ("pl", "green", 3), ("pi", "blue", 2), ("pl", "green", 3)]),
        ("put both of the blue mugs in the green bin", [("pi", "blue", 1), ("pl", "green", 3), ("pi", "blue", 2), ("pl", "green", 3)]),
        ("put 2 cups in the green bin", [("pi", None, 5), ("pl", "green", 3), ("pi", None, 1), ("pl", "green", 3)]),
        ("put three of the cups in the green bin", [("pi", None, 5), ("pl", "green", 3), ("pi", None, 1), ("pl", "green", 3), ("pi", None, 0), ("pl", "green", 3)]),
        ("put the two blue cups on the green bin", [("pi", "blue", 1), ("pl", "green", 3), ("pi", "blue", 2), ("pl", "green", 3)]),
        ("put the red cup onto the yellow bin", [("pi", "red", 0), ("pl", "yellow", 4)]),
        ("put the red cup inside the yellow box", [("pi", "red", 0), ("pl", "yellow", 4)]),
        ("put the blue cups in the green bin", [("pi", "blue", 1), ("pl", "green", 3), ("pi", "blue", 2), ("pl", "green", 3)]),
        ("put blue cups in the green bin", [("pi", "blue", 1), ("pl", "green", 3), ("pi", "blue", 2), ("pl", "green", 3)]),
        ("set the red mug down in the green box", [("pi", "red", 0), ("pl", "green", 3)]),
    ],
)
def test_articles_both_numerals_prepositions_and_plural_definites(command, expected):
    assert steps(command) == expected


@pytest.mark.parametrize(
    "command, message",
    [
        ("put both cups in the green bin", "means exactly 2 but the scene has 4 cups"),
        ("put the two red cups in the green bin", "asks for 2 but the scene has 1 red cup"),
        ("put the two blue cups and the green cup in the yellow bin", ""),
        ("put eleven cups in the green bin", "unknown word 'eleven'"),
        ("put 11 cups in the green bin", "'11' is not a number lcil reads; use one to ten"),
        ("pick up the red cup and the blue cup", "holds one at a time"),
        ("put the red cup in the green bin and put it in the yellow bin", "the gripper holds nothing then"),
    ],
)
def test_what_the_new_constructions_refuse(command, message):
    if not message:  # a control: the same words where the scene fits them
        assert parse(command, SCENE)
        return
    with pytest.raises(ParseError) as info:
        parse(command, SCENE)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert "1 red cups" not in str(info.value)


@pytest.mark.parametrize(
    "command, message",
    [
        ("put the bleu cup in the green bin", "unknown word 'bleu': did you mean 'blue'?"),
        ("pikc up the red cup", "unknown word 'pikc': did you mean 'pick'?"),
        ("put teh red cup in the green bin", "unknown word 'teh': did you mean 'the'?"),
        ("put the red cpu in the green bin", "unknown word 'cpu': did you mean 'cup'?"),
        ("put the red cup in the gren bin", "unknown word 'gren': did you mean 'green'?"),
        ("put the red cup in the green bni", "unknown word 'bni': did you mean 'bin'?"),
        ("plaec the red cup in the green bin", "unknown word 'plaec': did you mean 'place'?"),
        ("put the red cup in the green bin quickly", "unknown word 'quickly'"),
        ("put the red plate in the green bin", "unknown word 'plate'; objects are: cup"),
    ],
)
def test_unknown_words_are_named_with_the_closest_known_word(command, message):
    with pytest.raises(UnknownWordError) as info:
        parse(command, SCENE)
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


def test_a_typo_exits_2_with_one_line_from_the_cli(tmp_path, capsys):
    scene = tmp_path / "scene.json"
    scene.write_text('{"objects": [{"type": "cup", "color": "blue"}, {"type": "bin", "color": "red"}]}')
    assert main(["parse", "put the bleu cup in the red bin", "--scene", str(scene)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "lcil parse: error: unknown word 'bleu': did you mean 'blue'?"


def test_the_generators_phrasings_of_every_construction_all_parse_to_their_meaning():
    total, _, misses = natural_set_score(scenes=300)
    assert sum(total.values()) >= 2000
    assert set(total) == set(N.CONSTRUCTIONS) and min(total.values()) >= 60, total
    assert not misses, misses[:5]


def test_the_hand_written_set_scores_at_least_its_floor():
    score = score_command_set(HANDWRITTEN)
    assert score.cases >= 200
    # BENCHMARKS.md reports the score and the misses; a change that parses fewer of
    # them fails here.
    assert score.accuracy >= 0.95, [(c.text, got) for c, got in score.wrong]


def test_the_hand_written_set_is_not_generated():
    """No hand-written command is a phrasing lcil's generators produce."""
    _, cases = read_command_set(HANDWRITTEN)
    hand = {" ".join(normalise(c.text)) for c in cases}
    seen = set()
    for seed in range(1500):
        scene = sample_scene(seed)
        for k, construction in enumerate(N.CONSTRUCTIONS):
            for r in range(2):
                command = N.draw(scene, np.random.default_rng([seed, k, r]), construction)
                if command is not None:
                    seen.add(" ".join(normalise(command.text)))
        rng = np.random.default_rng(seed)
        for kind in ("sorting", "kitting"):
            for command in satisfiable_commands(scene, kind)[:10]:
                seen.add(" ".join(normalise(G.surface(G.command_wording(command, rng)))))
                seen |= {" ".join(normalise(G.surface(G.subtask_wording(s, rng)))) for s in expand(command, scene)}
    assert not hand & seen, sorted(hand & seen)


def test_the_hand_written_set_reader_names_a_bad_line(tmp_path):
    bad = tmp_path / "set.txt"
    bad.write_text("scene A: cup red 0.3 0.0; bin blue 0.5 0.1\nB | put the red cup in the blue bin | p0 P1\n")
    with pytest.raises(ValueError, match="scene 'B' is not defined"):
        read_command_set(bad)


TOKENS = sorted(V.known_words() | {"xyzzy", "7", "0", "42", ",", ".", "?", "bleu", "Red", "the", "and"})


@settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(TOKENS), min_size=0, max_size=14), st.integers(0, 1))
def test_random_token_strings_give_a_result_or_one_line_parse_error(tokens, k):
    scene = SCENE if k == 0 else load_scene({"objects": [{"type": "cup", "color": "red"}, {"type": "bin", "color": None}]})
    try:
        out = parse(" ".join(tokens), scene)
    except ParseError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert out and all(s.action in ("pick", "place") for s in out)
    for s in out:
        assert s.target is None or scene[s.target].type == s.type


def test_natural_commands_fit_their_scene_and_name_their_kind():
    for seed in range(50):
        scene = sample_scene(seed)
        for k, construction in enumerate(N.CONSTRUCTIONS):
            command = N.draw(scene, np.random.default_rng([seed, k]), construction)
            if command is None:
                continue
            assert command.construction == construction and command.kind in ("sorting", "kitting")
            subtasks = command.subtasks(scene)
            assert subtasks and [s.action for s in subtasks[:2]] == ["pick", "place"]
    with pytest.raises(ValueError, match="unknown construction 'shouting'"):
        N.draw(sample_scene(0), np.random.default_rng(0), "shouting")


def test_cli_main_runs_in_process_for_a_handful_of_phrasings(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text('{"objects": [{"type": "cup", "color": "blue"}, {"type": "cup", "color": "red"}, {"type": "bin", "color": "red"}, {"type": "bin", "color": "blue"}]}')
    for text in ("please sort the cups by colour", "put the red cup in the blue bin and the blue cup in the red bin"):
        err = io.StringIO()
        with redirect_stderr(err):
            assert main(["parse", text, "--scene", str(scene), "--compact"]) == 0, err.getvalue()


@pytest.mark.parametrize(
    "command, expected",
    [
        ("would you mind putting the red cup in the green bin", RED_TO_GREEN),
        ("organise the cups by colour", [("pi", "green", 5), ("pl", "green", 3)]),
        ("place all cups into bins of matching colour", [("pi", "green", 5), ("pl", "green", 3)]),
        ("put the cups into the bins matching their colours", [("pi", "green", 5), ("pl", "green", 3)]),
        ("sort the cups by colour except the green one", []),
        ("put every cup except red and blue in the yellow bin", [("pi", "green", 5), ("pl", "yellow", 4)]),
        ("put one of the blue cups in the green bin and the other one in the yellow bin", [("pi", "blue", 1), ("pl", "green", 3), ("pi", "blue", 2), ("pl", "yellow", 4)]),
        ("put the red cup in the green bin and leave the rest", RED_TO_GREEN),
    ],
)
def test_gerunds_sort_synonyms_bare_exclusions_the_other_one_and_leave(command, expected):
    if not expected:  # the only cup with a bin of its colour is left out
        with pytest.raises(UnsatisfiableError, match="no cup has a bin of its colour"):
            parse(command, SCENE)
        return
    assert steps(command) == expected


@pytest.mark.parametrize(
    "command, expected",
    [
        ("can you help me put the red cup in the green bin", RED_TO_GREEN),
        ("put the red cup in the green bin, if there is one", RED_TO_GREEN),
        ("put the cup that is red in the green bin", RED_TO_GREEN),
        ("put all the cups that are blue in the green bin", [("pi", "blue", 1), ("pl", "green", 3), ("pi", "blue", 2), ("pl", "green", 3)]),
        ("put everything except the green cup and the red one in the yellow bin", [("pi", "blue", 1), ("pl", "yellow", 4), ("pi", "blue", 2), ("pl", "yellow", 4)]),
        ("put a cup of each colour in the yellow bin", [("pi", "green", 5), ("pl", "yellow", 4), ("pi", "blue", 1), ("pl", "yellow", 4), ("pi", "red", 0), ("pl", "yellow", 4)]),
    ],
)
def test_help_me_relative_colours_coordinated_exclusions_and_one_of_each_colour(command, expected):
    assert steps(command) == expected


def test_a_relative_colour_that_contradicts_the_phrase_is_refused():
    with pytest.raises(CommandSyntaxError, match="name the colour once"):
        parse("put the red cup that is blue in the green bin", SCENE)
