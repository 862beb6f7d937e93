"""The hierarchical runner and the evaluation driven by a (tiny) trained lcil policy."""

import json

import pytest

from lcil.scene.commands import satisfiable_commands
from lcil.control.controllers import PolicyController
from lcil.evaluation.scoring import score_command
from lcil.scene.sampler import sample_scene


def test_runner_drives_the_policy_through_the_fsm(tiny_checkpoint):
    scene = sample_scene(5, split="eval")
    command = satisfiable_commands(scene, "kitting")[0]
    outcome = score_command(scene, command, PolicyController(tiny_checkpoint), max_steps=12, record=True)
    # An untrained policy will not finish, but every module ran and reported.
    assert outcome.subtask_generation and outcome.detection.accuracy == 1.0
    first = outcome.subtasks[0]
    assert isinstance(first.attention_correct, bool)
    # The confusion covers exactly the detected objects' slots.
    assert sum(map(sum, first.attention_confusion)) == len(scene.objects)
    assert outcome.completed or (outcome.failure.startswith("control: ") and "\n" not in outcome.failure)
    assert len(outcome.frames) == len(outcome.frame_labels) > 0


@pytest.mark.parametrize("axis", ["lighting", "table", "camera", "clutter", "looks", "all"])
def test_the_policy_runs_a_command_in_every_look_axis(axis, tiny_checkpoint):
    """A smoke test: a varied scene of each axis (the looks together, and every axis:
    the shapes and the crowd too) compiles with its look, the runner expands its command
    and the tiny policy acts in it until the FSM stops."""
    from lcil.evaluation.scenes import command_for
    from lcil.scene.world import WorldConfig

    scene, command = command_for(4, "sorting", WorldConfig.preset("varied", axis))
    assert scene.world is not None and scene.world.axes
    outcome = score_command(scene, command, PolicyController(tiny_checkpoint), max_steps=8, detector=False)
    assert outcome.subtask_generation and outcome.attempts and outcome.attempts[0].steps > 0
    assert outcome.completed or (outcome.failure.startswith("control: ") and "\n" not in outcome.failure)


def test_small_policy_evaluation_writes_metrics(tiny_checkpoint, tmp_path):
    from lcil.evaluation.run import evaluate

    from lcil.evaluation.scenes import command_for, scene_plan

    evaluate(tmp_path, scenes=2, first_seed=3, policy=str(tiny_checkpoint), workers=1, videos=1, progress=False)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    o, c = metrics["overall"], metrics["overall"]["counts"]
    scenes = [command_for(seed, kind)[0] for seed, kind in scene_plan(2, 3)]
    assert c["commands"] == 2 and c["objects"] == c["objects_detected"] == sum(len(s.objects) for s in scenes)
    # Every figure is the ratio of its own counts (whatever the tiny policy managed).
    assert o["pick"] == c["pick_ok"] / c["pick_attempted"] and c["pick_attempted"] >= 2
    assert o["attention"] == c["attention_ok"] / c["attention_measured"] and c["attention_measured"] >= 2
    assert o["task_completion"] == c.get("completed", 0) / 2
    assert metrics["controller"] == str(tiny_checkpoint)
    videos = list((tmp_path / "videos").glob("*.mp4")) if (tmp_path / "videos").exists() else []
    assert metrics["failures"] == {} or len(videos) == 1
