"""The hierarchical runner and the evaluation driven by a (tiny) trained lcil policy."""

import json
import math

from lcil.commands import satisfiable_commands
from lcil.evaluation.metrics import METRIC_KEYS
from lcil.runner import PolicyController, run_command
from lcil.sampler import sample_scene


def test_runner_drives_the_policy_through_the_fsm(tiny_checkpoint):
    scene = sample_scene(5, split="eval")
    command = satisfiable_commands(scene, "kitting")[0]
    outcome = run_command(scene, command, PolicyController(tiny_checkpoint), max_steps=12, record=True)
    # An untrained policy will not finish, but every module ran and reported.
    assert outcome.subtask_generation and outcome.detection.accuracy == 1.0
    assert outcome.subtasks and outcome.subtasks[0].attention_correct is not None
    assert outcome.completed or (outcome.failure.startswith("control: ") and "\n" not in outcome.failure)
    assert len(outcome.frames) == len(outcome.frame_labels) > 0


def test_small_policy_evaluation_writes_metrics(tiny_checkpoint, tmp_path):
    from lcil.evaluation.run import evaluate

    evaluate(tmp_path, scenes=2, first_seed=3, policy=str(tiny_checkpoint), workers=1, videos=1, progress=False)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in METRIC_KEYS:
        v = metrics["overall"][key]
        assert math.isnan(v) or 0.0 <= v <= 1.0
    assert metrics["overall"]["counts"]["commands"] == 2
    assert metrics["controller"] == str(tiny_checkpoint)
    videos = list((tmp_path / "videos").glob("*.mp4")) if (tmp_path / "videos").exists() else []
    assert metrics["failures"] == {} or len(videos) == 1
