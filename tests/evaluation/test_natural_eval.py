"""``lcil eval --commands natural``: the plan, the groups, and a small real run."""

import json

from lcil.cli import main
from lcil.evaluation.metrics import METRIC_KEYS, summarize
from lcil.evaluation.scenes import NATURAL, command_for, natural_plan
from lcil.evaluation.scoring import CommandOutcome, SubTaskOutcome
from lcil.language import natural as N
from lcil.language.parser import parse, spec_objects
from lcil.perception.scoring import DetectionScore


def test_the_plan_takes_the_constructions_in_turn_on_unique_fitting_scenes():
    plan = natural_plan(40, first_seed=7)
    seeds = [s for s, _ in plan]
    assert len(set(seeds)) == 40
    assert [k for _, k in plan[:10]] == [NATURAL + c for c in N.CONSTRUCTIONS]
    for seed, kind in plan:
        scene, command = command_for(seed, kind)
        assert (seed - 7) % 40 == seeds.index(seed)  # the scene of entry k keeps its residue
        want = [(s.action, s.phrase.color, s.target) for s in command.subtasks(scene)]
        assert [(s.action, s.color, s.target) for s in parse(command.text, spec_objects(scene))] == want
        assert command_for(seed, kind)[1] == command  # the failure videos re-run the same command


def _outcome(kind, construction, ok=True):
    o = CommandOutcome(seed=0, kind=kind, command="sort the cups by colour", subtask_generation=True, construction=construction)
    o.expected_subtasks = 2
    o.detection = DetectionScore(objects=3, detected=3)
    o.subtasks = [SubTaskOutcome("pick", "pick up the red cup", success=ok), SubTaskOutcome("place", "place it in the red bin", success=ok, success_strict=ok)]
    return o


def test_each_construction_is_a_group_beside_sorting_kitting_and_overall():
    m = summarize([_outcome("sorting", "by_colour"), _outcome("sorting", "by_colour", ok=False), _outcome("kitting", "both")])
    assert m["constructions"] == ["both", "by_colour"]
    assert set(METRIC_KEYS) <= set(m["by_colour"]) and m["by_colour"]["task_completion"] == 0.5
    assert m["both"]["counts"]["commands"] == 1 and m["overall"]["counts"]["commands"] == 3
    assert m["sorting"]["counts"]["commands"] == 2 and m["kitting"]["task_completion"] == 1.0
    assert "constructions" not in summarize([_outcome("sorting", None)])


def test_a_natural_evaluation_with_the_expert_runs_every_construction(tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["eval", "--out", str(out), "--expert", "--scenes", "10", "--commands", "natural", "--videos", "0", "--workers", "2", "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["commands"] == "natural" and metrics["constructions"] == sorted(N.CONSTRUCTIONS)
    for group in ("sorting", "kitting", "overall", *N.CONSTRUCTIONS):
        assert set(METRIC_KEYS) <= set(metrics[group])
    assert metrics["overall"]["counts"]["commands"] == 10
    assert metrics["overall"]["subtask_generation"] == 1.0
    assert metrics["overall"]["task_completion"] >= 0.9  # the oracle
    assert "Natural commands by construction" in (out / "report.md").read_text()
