"""Whole-command episodes with exact sub-task annotations in LeRobot's language schema.

Recorded once, with the real scene, expert, LeRobot writer and aggregation; every
check reads the result back with LeRobot's own code.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from lcil.demos.rollout import DemoSettings, plan_scene, record_command
from lcil.language.parser import parse, spec_objects
from lcil.sim.table_top import CameraConfig
from lcil.training.recipe import action_windows, lerobot_train_args, training_copy
from recorders.annotations import persistent_rows, plan_text
from recorders.convert import convert
from recorders.layout import RecordError
from recorders.lerobot_sink import LeRobotSink
from recorders.record import RecordRequest, record

SETTINGS = DemoSettings(camera=CameraConfig(height=48, width=64))
COMMANDS = 5


def _load(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"lcil/{root.name}", root=root, video_backend="pyav")


def _frames(root: Path) -> dict[str, list]:
    """Every data column as Python values, in dataset order."""
    tables = [pq.read_table(p) for p in sorted((root / "data").glob("*/*.parquet"))]
    return {c: sum((t.column(c).to_pylist() for t in tables), []) for c in tables[0].column_names}


@pytest.fixture(scope="module")
def commands(tmp_path_factory):
    """Five command episodes recorded by two workers (two shards merged by LeRobot's aggregation)."""
    root = tmp_path_factory.mktemp("cmd") / "lcil" / "commands"
    summary = record(RecordRequest(out=root, episodes=COMMANDS, seed=0, workers=2, settings=SETTINGS, progress=False,
                                   episode_form="command"))
    assert summary.episodes == COMMANDS
    assert summary.text(root).startswith(f"recorded {COMMANDS} command episodes (")
    return root


def _by_episode(cols: dict[str, list]) -> dict[int, list[int]]:
    rows: dict[int, list[int]] = {}
    for i, ep in enumerate(cols["episode_index"]):
        rows.setdefault(ep, []).append(i)
    return rows


def test_each_episode_is_a_whole_command_whose_annotations_agree_with_its_frames(commands):
    from lerobot.datasets.language_render import active_at

    info = json.loads((commands / "meta" / "info.json").read_text())
    assert info["features"]["language_persistent"]["dtype"] == "language"
    assert info["features"]["language_events"]["dtype"] == "language"
    cols = _frames(commands)
    episodes = _by_episode(cols)
    assert len(episodes) == COMMANDS
    annotations = persistent_rows(commands)
    for ep, idx in episodes.items():
        seed = cols["lcil.scene_seed"][idx[0]]
        _, command, subtasks, _ = plan_scene(seed, SETTINGS)
        rows = annotations[ep]
        # The same list on every frame (the writer's invariant), and no events.
        assert all(cols["language_persistent"][i] == rows for i in idx)
        assert all(cols["language_events"][i] == [] for i in idx)
        assert {cols["lcil.command"][i] for i in idx} == {command.text}
        # One sub-task row per sub-task, at the first frame of that sub-task.
        sub_rows = [r for r in rows if r["style"] == "subtask"]
        assert len(sub_rows) == len(subtasks) == cols["lcil.subtask_count"][idx[0]]
        starts = [i for i in idx if i == idx[0] or cols["lcil.subtask_index"][i] != cols["lcil.subtask_index"][i - 1]]
        assert [cols["lcil.subtask_index"][i] for i in starts] == list(range(len(subtasks)))
        assert [r["timestamp"] for r in sub_rows] == pytest.approx([cols["timestamp"][i] for i in starts], abs=1e-6)
        assert [cols["lcil.canonical_task"][i] for i in starts] == [s.text for s in subtasks]
        plan = [r for r in rows if r["style"] == "plan"]
        assert len(plan) == 1 and plan[0]["timestamp"] == 0.0
        assert plan[0]["content"] == plan_text([r["content"] for r in sub_rows])
        aug = [r for r in rows if r["style"] == "task_aug"]
        assert aug[0]["content"] == command.text and all(r["role"] == "user" and r["timestamp"] == 0.0 for r in aug)
        # Frame by frame, LeRobot's resolver and lcil's per-frame columns name the same sub-task.
        for i in idx:
            active = active_at(cols["timestamp"][i], persistent=rows, style="subtask")
            assert active["content"] == cols["lcil.subtask"][i]
            assert active["timestamp"] == pytest.approx(cols["lcil.subtask_start"][i], abs=1e-6)
            assert cols["lcil.phase"][i] == pytest.approx(0.0) if i in starts else cols["lcil.phase"][i] > 0


def test_the_card_describes_command_episodes_and_their_annotations(commands):
    card = (commands / "README.md").read_text()
    assert "**each episode is one whole command**" in card and "`lcil record --episode command`" in card
    assert f"- episodes (commands): {COMMANDS}, holding " in card
    assert "## Annotations" in card and '"style": "subtask"' in card and "active_at(" in card
    assert "| `language_persistent` | language |" in card and "| `lcil.subtask_start` | float32 |" in card


def test_lerobot_dataset_serves_the_annotations_and_the_command_as_task(commands):
    from lerobot.datasets.language_render import active_at

    ds = _load(commands)
    assert ds.meta.total_episodes == COMMANDS
    for k in (0, len(ds) // 2, len(ds) - 1):
        item = ds[k]
        assert item["task"] == item["lcil.command"]
        t = float(item["timestamp"])
        assert active_at(t, persistent=item["language_persistent"], style="subtask")["content"] == item["lcil.subtask"]


def test_render_sample_renders_the_active_subtask_into_messages(commands):
    from lerobot.configs.recipe import MessageTurn, TrainingRecipe
    from lerobot.datasets.language_render import render_sample

    recipe = TrainingRecipe(
        messages=[
            MessageTurn(role="user", content="${task}", stream="high_level"),
            MessageTurn(role="assistant", content="Plan:\n${plan}", stream="high_level", if_present="plan"),
            MessageTurn(role="assistant", content="${subtask}", stream="low_level", target=True, if_present="subtask"),
        ]
    )
    ds = _load(commands)
    item = ds[len(ds) - 1]  # the last frame: the command's last sub-task
    rows = item["language_persistent"]
    out = render_sample(recipe=recipe, persistent=rows, events=item["language_events"], t=float(item["timestamp"]),
                        sample_idx=len(ds) - 1, dataset_ctx={"task": item["task"]})
    user, plan, target = out["messages"]
    assert user["content"] in {r["content"] for r in rows if r["style"] == "task_aug"}
    assert plan["content"].startswith("Plan:\n1. ")
    assert target["content"] == item["lcil.subtask"] == [r for r in rows if r["style"] == "subtask"][-1]["content"]
    assert out["target_message_indices"] == [2]


def test_paraphrases_expand_to_the_commands_own_subtasks():
    """Every task_aug wording means the command: the parser expands it to the same targets."""
    checked = 0
    for seed in range(150):
        scene, command, subtasks, _ = plan_scene(seed, SETTINGS)
        from lcil.demos.rollout import command_paraphrases

        wordings = command_paraphrases(command, seed, SETTINGS.split)
        assert command.text not in wordings and len(set(wordings)) == len(wordings)
        for text in wordings:
            got = [(s.action, s.target) for s in parse(text, spec_objects(scene))]
            assert got == [(s.action, s.target) for s in subtasks], text
            checked += 1
    assert checked > 400


def test_resume_appends_commands_and_keeps_earlier_annotations(commands, tmp_path):
    root = tmp_path / "lcil" / "resumed"
    shutil.copytree(commands, root)
    shutil.copytree(commands.with_name(commands.name + ".mcap"), root.with_name(root.name + ".mcap"))
    before = persistent_rows(root)
    summary = record(RecordRequest(out=root, episodes=2, workers=1, settings=SETTINGS, progress=False))  # form: the dataset's
    assert summary.episodes == 2 and summary.first_seed == COMMANDS
    after = persistent_rows(root)
    assert len(after) == COMMANDS + 2
    assert {k: after[k] for k in before} == before
    assert all(any(r["style"] == "subtask" for r in after[k]) for k in (COMMANDS, COMMANDS + 1))
    assert _load(root).meta.total_episodes == COMMANDS + 2


def test_one_dataset_holds_one_form_and_a_refusal_changes_nothing(commands, tmp_path):
    root = tmp_path / "lcil" / "kept"
    shutil.copytree(commands, root)
    files = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    with pytest.raises(RecordError, match="holds command episodes.*--episode command"):
        record(RecordRequest(out=root, episodes=1, workers=1, settings=SETTINGS, progress=False, episode_form="subtask"))
    assert {p: p.read_bytes() for p in root.rglob("*") if p.is_file()} == files
    proc = subprocess.run([str(Path(sys.executable).parent / "lcil"), "record", "--episode", "whole", "--out", str(root)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "--episode: invalid choice: 'whole'" in proc.stderr


def test_convert_from_the_logs_gives_the_same_annotations(commands, tmp_path):
    logs = commands.with_name(commands.name + ".mcap")
    out = tmp_path / "lcil" / "converted"
    assert convert([logs], out, form="command") == COMMANDS
    assert persistent_rows(out) == persistent_rows(commands)
    a, b = _frames(out), _frames(commands)
    for key in ("lcil.subtask", "lcil.subtask_start", "lcil.subtask_index", "timestamp", "task_index"):
        assert a[key] == b[key]


def test_remove_feature_keeps_the_annotations(commands, tmp_path):
    from lerobot.datasets.dataset_tools import remove_feature

    edited = tmp_path / "lcil" / "edited"
    remove_feature(_load(commands), feature_names=["lcil.canonical_task"], output_dir=edited, repo_id="lcil/edited")
    info = json.loads((edited / "meta" / "info.json").read_text())
    assert "lcil.canonical_task" not in info["features"] and "language_persistent" in info["features"]
    assert persistent_rows(edited) == persistent_rows(commands)
    assert _load(edited)[3]["language_persistent"] == _load(commands)[3]["language_persistent"]


def test_a_command_with_a_failed_subtask_is_not_saved(tmp_path):
    record_ = record_command(3, SETTINGS)
    assert record_.complete()
    record_.episodes[-1].success, record_.episodes[-1].failure = False, "place: the cup fell over"
    sink = LeRobotSink(tmp_path / "ds", "lcil/ds", SETTINGS.fps, 48, 64, form="command")
    assert sink.add(record_) == 0
    record_.episodes[-1].success = True
    assert sink.add(record_) == 1
    sink.finalize()
    assert len(persistent_rows(tmp_path / "ds")) == 1


def test_old_ros2_logs_without_paraphrases_still_decode():
    from recorders import mcap_ros2

    new = mcap_ros2.msgdef("lcil_msgs/msg/Scene")
    old = new.replace("\nstring[] command_paraphrases", "")
    assert old != new
    header = {"scene": {"seed": 4, "split": "train", "objects": []}, "command": "put all the cups in the bin",
              "command_kind": "sorting", "subtask_count": 2, "fps": 10, "robot_type": "franka_panda",
              "timeline_origin_ns": 0, "log_images": "h264", "settings": {}}
    from mcap_ros2._dynamic import serialize_dynamic

    data = serialize_dynamic("lcil_msgs/msg/Scene", old)["lcil_msgs/msg/Scene"](mcap_ros2._to_ros("lcil.Scene", header))
    back = mcap_ros2.decode("lcil_msgs/msg/Scene", data, old)
    assert back["command"] == header["command"] and "command_paraphrases" not in back


def test_windows_stop_at_the_subtask_boundary_in_the_copy_and_in_the_policy(commands):
    from lerobot_policy_lcil.modeling_lcil import _within_subtask

    cols = _frames(commands)
    actions = np.asarray(cols["action"], dtype=np.float32)
    subtask = np.asarray(cols["lcil.subtask_index"])
    episode = np.asarray(cols["episode_index"])
    segments = np.concatenate([[0], np.cumsum((np.diff(episode) != 0) | (np.diff(subtask) != 0))])
    window, pad = action_windows(actions, segments, 16)
    # The policy's own cut, from the phase labels, over LeRobot's episode-only padding.
    raw, raw_pad = action_windows(actions, episode, 16)
    phase = torch.tensor(np.asarray(cols["lcil.phase"], dtype=np.float32))
    step = torch.tensor(np.asarray(cols["lcil.phase_step"], dtype=np.float32))
    cut, cut_pad = _within_subtask(torch.from_numpy(raw), torch.from_numpy(raw_pad), phase, step)
    assert torch.equal(cut_pad, torch.from_numpy(pad)) and torch.equal(cut, torch.from_numpy(window))
    crossing = (raw_pad != pad).any(axis=1)
    assert crossing.sum() >= 15 * (COMMANDS - 1)  # the last frames of every sub-task but a command's last
    for i in np.flatnonzero(crossing)[:50]:
        first_out = int(np.argmax(pad[i]))
        assert subtask[i + first_out - 1] == subtask[i] and (window[i, first_out:] == window[i, first_out - 1]).all()


def _train(dataset: Path, out: Path, *extra: str, policy_type: str = "lcil"):
    args = lerobot_train_args(dataset, f"lcil/{dataset.name}", out, policy_type=policy_type, steps=3, batch_size=4,
                              num_workers=0, save_freq=3, log_freq=1)
    return subprocess.run([str(Path(sys.executable).parent / "lerobot-train"), *args, *extra],
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("window", ["delta", "column"])
def test_lcil_trains_on_command_episodes_with_stock_lerobot_train(commands, tmp_path, window):
    dataset = training_copy(commands, 16) if window == "column" else commands
    proc = _train(dataset, tmp_path / "train", f"--policy.action_window={window}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "loss:" in proc.stderr or "loss:" in proc.stdout
    assert (tmp_path / "train" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").exists()


def test_the_policy_reads_the_subtask_not_the_command(commands):
    """In a command episode the words the policy encodes are the active sub-task's."""
    from lerobot.processor import TransitionKey
    from lerobot_policy_lcil.configuration_lcil import SUBTASK_TEXT
    from lerobot_policy_lcil.processor_lcil import OBS_WORD_VECTORS, WordVectorsProcessorStep

    ds = _load(commands)
    item = ds[5]
    step = WordVectorsProcessorStep()
    obs = {"observation.state": item["observation.state"][None]}
    with_subtask = {TransitionKey.COMPLEMENTARY_DATA: {"task": [item["task"]], SUBTASK_TEXT: [item["lcil.subtask"]]}}
    plain = {TransitionKey.COMPLEMENTARY_DATA: {"task": [item["lcil.subtask"]]}}
    step._current_transition = with_subtask
    a = step.observation(obs)[OBS_WORD_VECTORS]
    step._current_transition = plain
    b = step.observation(obs)[OBS_WORD_VECTORS]
    assert item["task"] != item["lcil.subtask"] and torch.equal(a, b)


def test_stock_act_trains_on_command_episodes(commands, tmp_path):
    act = ["--policy.pretrained_backbone_weights=null", "--policy.dim_model=64", "--policy.dim_feedforward=128",
           "--policy.chunk_size=10", "--policy.n_action_steps=10"]
    proc = _train(commands, tmp_path / "act", *act, policy_type="act")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "act" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").exists()
