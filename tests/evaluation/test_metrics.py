"""Evaluation: metric arithmetic on hand-made outcomes, and small real runs."""

import json
import math

import pytest

from lcil.evaluation.metrics import METRIC_KEYS, blame, failure_module, summarize
from lcil.perception.scoring import DetectionScore
from lcil.evaluation.scoring import CommandOutcome, SubTaskOutcome


def _outcome(kind, ok_pick=(True,), ok_place=(True,), strict=(True,), attention=True, generation=True, objects=3):
    o = CommandOutcome(seed=0, kind=kind, command="put the cup in the bin", subtask_generation=generation)
    o.expected_subtasks = 2 * len(ok_pick)
    o.detection = DetectionScore(objects=objects, detected=objects)
    for p, q, r in zip(ok_pick, ok_place, strict):
        o.subtasks.append(SubTaskOutcome("pick", "pick up the cup", attention_correct=attention, success=p))
        o.subtasks.append(SubTaskOutcome("place", "place it in the bin", attention_correct=True, success=q, success_strict=r))
    return o


def test_metric_arithmetic_on_hand_made_outcomes():
    outcomes = [
        _outcome("sorting"),  # all good
        _outcome("sorting", ok_pick=(True, True), ok_place=(True, True), strict=(True, False)),  # a cup fell out
        _outcome("kitting", ok_pick=(False,), ok_place=(False,), strict=(False,), attention=False),
        _outcome("kitting", generation=False),
    ]
    m = summarize(outcomes)
    assert set(METRIC_KEYS) <= set(m["overall"]) and set(m) == {"sorting", "kitting", "overall"}
    s, k, o = m["sorting"], m["kitting"], m["overall"]
    assert s["task_completion"] == 0.5 and s["task_completion_lenient"] == 1.0
    assert s["pick"] == 1.0 and s["place"] == 1.0 and s["place_strict"] == pytest.approx(2 / 3)
    assert s["pick_place"] == 1.0 and s["pick_place_strict"] == pytest.approx(2 / 3)
    assert k["subtask_generation"] == 0.5 and k["task_completion"] == 0.0
    assert o["pick"] == pytest.approx(4 / 5) and o["counts"]["pick_attempted"] == 5
    assert o["attention"] == pytest.approx(9 / 10)
    assert o["detection"] == 1.0 and o["counts"]["objects"] == 12
    assert o["task_completion"] == 0.25
    assert blame(outcomes[2]) == "attention" and blame(outcomes[3]) == "parser (sub-task generation)"
    assert blame(outcomes[0]) == "none"
    # Table 4.3 as commands: all required picks (places, strictly) of a command succeeded.
    assert s["counts"]["commands_picks_ok"] == 2 and s["counts"]["commands_places_ok"] == 1
    assert k["counts"]["commands_picks_ok"] == 1  # the failed pick, and the command the parser missed (its pick ran)
    crashed = CommandOutcome(seed=5, kind="sorting", command="put all the cups in the bin", failure="error: KeyError: 3")
    assert blame(crashed) == "error (the runner raised)"


def test_blame_puts_a_detection_slip_after_a_bad_place_on_the_place():
    # Two pairs: the first place leaves the cup lying in the bin, and the detector
    # misses it at the second pick start; the place is the cause, not the detector.
    o = _outcome("sorting", ok_pick=(True, True), ok_place=(True, True), strict=(False, True))
    o.subtasks[1].reason = "place: the cup is not standing in the bin at the end (at [0.5, 0.1])"
    o.failure = "control: " + o.subtasks[1].reason
    o.detection_pick_starts = DetectionScore(objects=3, detected=2)
    o.pick_starts_clean = [False]  # the second pick's start (the first pick starts on the first frame)
    assert blame(o) == "control: place (cup not in the bin at the end)"
    # The same slip before a later failure (the second place) is the detector's.
    o.subtasks[1].success_strict, o.subtasks[1].reason = True, None
    o.subtasks[3].success_strict = False
    o.subtasks[3].reason = "place: the cup is not standing in the bin at the end (at [0.4, 0.0])"
    o.failure = "control: " + o.subtasks[3].reason
    assert blame(o) == "detection (pick start)"
    m = summarize([o])["overall"]
    assert m["detection_pick_start"] == pytest.approx(2 / 3) and m["counts"]["pick_start_false_positives"] == 0


def test_blame_names_a_misread_free_slot_before_the_failed_place():
    # Two pairs; at the second pick start the detector read the bin's next free slot one
    # slot over (where the first cup stands), and the second place failed: the detector's.
    o = _outcome("sorting", ok_pick=(True, True), ok_place=(True, True), strict=(True, False))
    o.subtasks[3].reason = "place: the cup is not standing in the bin at the end (at [0.5, 0.1])"
    o.failure = "control: " + o.subtasks[3].reason
    o.pick_starts_clean = [True]
    o.pick_start_slot_errors = [[0.002, 0.075]]  # two bins, one misread
    assert blame(o) == "detection (a bin's free slot at a pick start)"
    m = summarize([o])["overall"]
    assert m["slot_reading_pick_start"] == 0.5
    assert (m["counts"]["pick_start_bin_slots"], m["counts"]["pick_start_slot_misreads"]) == (2, 1)
    # Read within half a slot pitch, the failed place is the place's own.
    o.pick_start_slot_errors = [[0.002, 0.030]]
    assert blame(o) == "control: place (cup not in the bin at the end)"
    assert summarize([o])["overall"]["slot_reading_pick_start"] == 1.0


def test_failure_modules_name_a_short_command_and_an_added_cup():
    short = "control: 4 of the 6 sub-tasks the command requires were carried out"
    assert failure_module(short) == "control: command left short (sub-tasks missing)"
    grown = "control: add: the cup that appeared mid-command is not in a bin at the end"
    assert failure_module(grown) == "control: added cup (not in a bin)"
    left = "control: add: the cup the command does not cover was moved 0.041 m"
    assert failure_module(left) == "control: added cup (moved, not covered)"
    assert failure_module("control: something new") == "control"
    assert failure_module("control: add: something new") == "control"


def test_empty_groups_are_nan_not_errors():
    m = summarize([_outcome("sorting")])
    assert math.isnan(m["kitting"]["pick"]) and m["kitting"]["counts"] == {}


def test_expert_evaluation_writes_a_well_formed_report(tmp_path):
    from lcil.evaluation.run import evaluate
    from lcil.evaluation.scenes import command_for, scene_plan
    from lcil.scene.commands import expand

    metrics = evaluate(tmp_path, scenes=4, first_seed=50, policy=None, workers=1, videos=0, progress=False)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    # The oracle does every sub-task the commands expand to, on every object the scenes hold.
    plan = [command_for(seed, kind) for seed, kind in scene_plan(4, 50)]
    subtasks = sum(len(expand(command, scene)) for scene, command in plan)
    objects = sum(len(scene.objects) for scene, _ in plan)
    c = saved["overall"]["counts"]
    assert (c["commands"], c["completed"], c["completed_lenient"], c["generation_ok"]) == (4, 4, 4, 4)
    assert (c["required_subtasks"], c["pick_attempted"], c["pick_ok"]) == (subtasks, subtasks // 2, subtasks // 2)
    assert (c["place_attempted"], c["place_ok"], c["place_strict_ok"]) == (subtasks // 2,) * 3
    assert (c["objects"], c["objects_detected"], c["false_positives"]) == (objects, objects, 0)
    assert "attention_measured" not in c and saved["overall"]["attention"] is None  # the oracle has none: null, not NaN
    json.loads((tmp_path / "metrics.json").read_text(), parse_constant=lambda name: pytest.fail(f"{name} in metrics.json"))
    assert set(saved) >= {"sorting", "kitting", "overall"}
    assert saved["sorting"]["counts"]["commands"] == saved["kitting"]["counts"]["commands"] == 2
    assert metrics["overall"]["task_completion"] == 1.0  # the oracle
    assert metrics["overall"]["subtask_generation"] == 1.0 and metrics["overall"]["detection"] == 1.0
    for name in ("report.md", "modules.png", "attention.png", "attention_confusion.png", "failures.json"):
        assert (tmp_path / name).exists(), name
    assert "Model performance summary" in (tmp_path / "report.md").read_text()
