"""``lcil train``'s training copy: the policy's columns, its labels and action window in one row.

It must give the policy exactly the numbers LeRobot's delta timestamps give, since the
recipe switched to it for speed alone.
"""

import contextlib
import json
import re
import shutil

import numpy as np
import pytest
import torch
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_policy, make_policy_config, make_pre_post_processors
from lerobot.utils.import_utils import register_third_party_plugins
from lerobot_policy_lcil.configuration_lcil import LcilConfig
from lerobot_policy_lcil.modeling_lcil import LcilPolicy, MalformedBatchError, label_layout
from train_helper import lerobot_train

from lcil.cli import main
from lcil.training.recipe import (
    ACTION_WINDOW,
    ACTION_WINDOW_PAD,
    INDEX_COLUMNS,
    KEPT_COLUMNS,
    KEY_ACTION,
    KEY_PHASE,
    LABELS,
    POLICY_COLUMNS,
    RECORDED_LABELS,
    Recipe,
    TrainError,
    action_windows,
    key_actions,
    train,
    training_copy,
)


@pytest.fixture(scope="module")
def copy(tiny_dataset):
    return training_copy(tiny_dataset, horizon=16)


@contextlib.contextmanager
def _dataset_twin(tiny_dataset, name):
    """The tiny dataset copied to a sibling folder (a dataset has one training copy,
    rebuilt when what it holds changes); the folder and its copy removed after."""
    other = tiny_dataset.with_name(name)
    shutil.copytree(tiny_dataset, other)
    try:
        yield other
    finally:
        shutil.rmtree(other)
        shutil.rmtree(other.with_name(f"{name}_train"), ignore_errors=True)


@pytest.fixture(scope="module")
def keyed_copy(tiny_dataset):
    """A copy with the key-action columns (``key_weight > 0``), of a second folder."""
    with _dataset_twin(tiny_dataset, "tiny_keyed") as other:
        yield training_copy(other, horizon=16, key_columns=True)


def _features(root):
    return json.loads((root / "meta" / "info.json").read_text())["features"]


def _layout(root):
    """{label: (start, end)} of a copy's label row, by the names its info.json gives."""
    return {key: (a, b) for key, a, b in label_layout(_features(root)[LABELS]["names"])}


def _widths(root):
    """{label: width} of a copy's label row, in the row's order."""
    return {key: b - a for key, (a, b) in _layout(root).items()}


def _split(row, layout):
    return {key: row[..., a:b] for key, (a, b) in layout.items()}


def test_a_window_repeats_the_episodes_last_action_and_marks_it_as_padding():
    actions = np.arange(7, dtype=np.float32)[:, None] * np.array([1.0, 10.0], dtype=np.float32)
    episodes = np.array([0, 0, 0, 1, 1, 2, 2])  # the last two frames: one more episode
    window, pad = action_windows(actions, episodes, 3)
    assert window.shape == (7, 3, 2) and pad.shape == (7, 3)
    np.testing.assert_array_equal(window[0, :, 0], [0, 1, 2])
    np.testing.assert_array_equal(pad[0], [False, False, False])
    np.testing.assert_array_equal(window[1, :, 0], [1, 2, 2])  # never reaches into episode 1
    np.testing.assert_array_equal(pad[1], [False, False, True])
    np.testing.assert_array_equal(window[4, :, 1], [40, 40, 40])
    np.testing.assert_array_equal(pad[4], [False, True, True])
    np.testing.assert_array_equal(window[5, :, 0], [5, 6, 6])
    with pytest.raises(ValueError, match="7 actions but 6 episode indices"):
        action_windows(actions, episodes[:-1], 3)


def test_every_frame_carries_its_sub_tasks_key_action_and_phase():
    # A pick (open, then closing from frame 4), a place (closed, opening from frame 8), and
    # a segment whose gripper never moves (its last action is its key).
    actions = np.zeros((13, 2), dtype=np.float32)
    actions[:, 0] = np.arange(13)
    actions[:, 1] = [0.08, 0.08, 0.08, 0.075, 0.06, 0.0, 0.0, 0.0, 0.03, 0.065, 0.02, 0.02, 0.02]
    segments = np.array([0] * 5 + [1] * 5 + [2] * 3)
    phases = np.r_[np.arange(5) / 4, np.arange(5) / 4, np.arange(3) / 2].astype(np.float32)
    steps = np.r_[np.full(10, 0.25), np.full(3, 0.5)].astype(np.float32)
    keys, key_phase = key_actions(actions, phases, steps, segments)
    np.testing.assert_array_equal(keys[:5, 0], 4)  # 7.5 cm is not yet closing: 6 cm is
    np.testing.assert_array_equal(keys[5:10, 0], 8)
    np.testing.assert_array_equal(keys[10:, 0], 12)
    np.testing.assert_allclose(key_phase, [1.25] * 5 + [1.0] * 5 + [1.5] * 3)  # phi*_k + dphi*


def test_the_copy_holds_what_lerobots_delta_window_reads_for_every_frame(tiny_dataset, copy, keyed_copy):
    delta = LeRobotDataset(
        "lcil/tiny", root=tiny_dataset, delta_timestamps={"action": [k / 10 for k in range(16)]}, video_backend="pyav"
    )
    rows = LeRobotDataset("lcil/tiny_train", root=copy, video_backend="pyav")
    layout = _layout(copy)
    assert len(rows) == len(delta) > 0
    for i in range(len(delta)):
        a, b = delta[i], rows[i]
        labels = _split(b[LABELS], layout)
        assert labels[ACTION_WINDOW].shape == (16 * a["action"].shape[1],)  # one flat row, step after step
        assert torch.equal(a["action"], labels[ACTION_WINDOW].view(16, -1)), i
        assert torch.equal(a["action_is_pad"], labels[ACTION_WINDOW_PAD].bool()), i
        for key in RECORDED_LABELS:  # the recorded labels, as numbers, unchanged
            assert torch.equal(a[key].float().reshape(-1), labels[key]), (i, key)
        assert torch.equal(a["observation.state"], b["observation.state"]) and a["task"] == b["task"]
    assert bool(_split(rows[len(rows) - 1][LABELS], layout)[ACTION_WINDOW_PAD][1:].all())  # the last window: all padding
    # Each frame's key action is its episode's first gripper move, at that action's phase.
    rows = LeRobotDataset("lcil/tiny_keyed_train", root=keyed_copy, video_backend="pyav")
    layout = _layout(keyed_copy)
    for e in range(rows.meta.total_episodes):
        ep = rows.meta.episodes[e]
        frames = [rows[i] for i in range(ep["dataset_from_index"], ep["dataset_to_index"])]
        labels = [_split(f[LABELS], layout) for f in frames]
        grip = np.array([float(f["action"][7]) for f in frames])
        k = int(np.argmax(np.abs(grip - grip[0]) > 0.01))
        for f in labels:
            assert torch.equal(f[KEY_ACTION], frames[k]["action"]), e
            key_phase = float(labels[k]["lcil.phase"]) + float(labels[k]["lcil.phase_step"])
            assert float(f[KEY_PHASE]) == pytest.approx(key_phase)


def test_the_copy_keeps_only_the_policys_columns_and_leaves_the_recording_alone(tiny_dataset, copy, keyed_copy):
    recorded, kept = _features(tiny_dataset), _features(copy)
    assert set(kept) == {*KEPT_COLUMNS, *INDEX_COLUMNS, LABELS}
    assert set(POLICY_COLUMNS) <= set(recorded)
    # The label row: each recorded label at its recorded width, then the window and its padding.
    dim, widths = recorded["action"]["shape"][0], _widths(copy)
    assert list(widths) == [*RECORDED_LABELS, ACTION_WINDOW, ACTION_WINDOW_PAD]
    assert all(widths[k] == int(np.prod(recorded[k]["shape"])) for k in RECORDED_LABELS)
    assert widths[ACTION_WINDOW] == 16 * dim and widths[ACTION_WINDOW_PAD] == 16
    assert kept[LABELS]["shape"] == [sum(widths.values())] and kept[LABELS]["dtype"] == "float32"
    assert list(_layout(keyed_copy)) == [*widths, KEY_ACTION, KEY_PHASE]
    assert "observation.images.top" in recorded and LABELS not in recorded
    assert not (copy / "videos").exists()


def test_the_copy_is_rebuilt_only_when_the_dataset_or_the_window_changes(tiny_dataset, copy):
    data = next((copy / "data").glob("*/*.parquet"))
    before = data.stat().st_mtime_ns
    assert training_copy(tiny_dataset, horizon=16) == copy and data.stat().st_mtime_ns == before
    with _dataset_twin(tiny_dataset, "tiny_h4") as other:
        short = training_copy(other, horizon=4)
        dim = _features(short)["action"]["shape"][0]
        assert _widths(short)[ACTION_WINDOW] == 4 * dim and KEY_ACTION not in _layout(short)
        assert json.loads((short / "meta" / "lcil_source.json").read_text())["horizon"] == 4
        training_copy(other, horizon=6)  # a new window width: the same folder, rebuilt
        assert _widths(short)[ACTION_WINDOW] == 6 * dim
        training_copy(other, horizon=6, key_columns=True)  # the key action asked for: rebuilt with it
        assert KEY_ACTION in _layout(short)


def _loss(root, repo, indices, **overrides):
    register_third_party_plugins()
    torch.manual_seed(0)
    meta = LeRobotDatasetMetadata(repo, root=root)
    cfg = make_policy_config("lcil", device="cpu", **overrides)
    policy = make_policy(cfg, ds_meta=meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ds = LeRobotDataset(repo, root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta), video_backend="pyav")
    batch = pre(torch.utils.data.default_collate([ds[i] for i in indices]))
    loss, parts = policy.forward(batch)
    return loss.item(), parts


def test_the_policy_scores_a_batch_the_same_from_either_window(tiny_dataset, copy):
    indices = [0, 5, 17, 40, 63]
    by_delta = _loss(tiny_dataset, "lcil/tiny", indices)
    by_column = _loss(copy, "lcil/tiny_train", indices, action_window="column")
    assert by_column[0] == pytest.approx(by_delta[0], rel=1e-6)
    for key, value in by_delta[1].items():
        assert by_column[1][key] == pytest.approx(value, rel=1e-5, abs=1e-7), key


def test_the_key_loss_scores_the_primitive_at_the_key_phase(tiny_dataset, copy, keyed_copy):
    indices = [0, 5, 17, 40, 63]
    copy = keyed_copy
    plain = _loss(copy, "lcil/tiny_keyed_train", indices, action_window="column")
    keyed = _loss(copy, "lcil/tiny_keyed_train", indices, action_window="column", key_weight=5.0)
    assert plain[1]["loss_key"] == 0.0 and keyed[1]["loss_key"] > 0.0
    assert keyed[0] == pytest.approx(plain[0] + 5.0 * keyed[1]["loss_key"], rel=1e-5)
    # By hand: the primitive planned from each frame, at its key phase, against its key action.
    register_third_party_plugins()
    torch.manual_seed(0)
    meta = LeRobotDatasetMetadata("lcil/tiny_keyed_train", root=copy)
    cfg = make_policy_config("lcil", device="cpu", action_window="column", key_weight=5.0)
    policy = make_policy(cfg, ds_meta=meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ds = LeRobotDataset("lcil/tiny_keyed_train", root=copy, video_backend="pyav")
    batch = pre(torch.utils.data.default_collate([ds[i] for i in indices]))
    labels = _split(batch[LABELS], _layout(copy))
    policy.eval()  # no state noise: the plan from the recorded state
    planned = policy.planned_actions(batch, labels[KEY_PHASE].view(-1, 1))[:, 0]
    key = (labels[KEY_ACTION] - policy.action_mean) / (policy.action_std + 1e-8)
    with torch.no_grad():
        assert policy.forward(batch)[1]["loss_key"] == pytest.approx(torch.mean((planned - key) ** 2).item(), rel=1e-5)
    with pytest.raises(MalformedBatchError, match="lcil.key_action"):
        _loss(tiny_dataset, "lcil/tiny", indices, key_weight=5.0)  # the recording has no key columns
    with pytest.raises(MalformedBatchError, match="lcil.key_action"):
        _loss(tiny_dataset.with_name("tiny_train"), "lcil/tiny_train", indices, action_window="column", key_weight=5.0)
    with pytest.raises(ValueError, match="key_weight"):
        make_policy_config("lcil", key_weight=-1.0)


def test_the_key_window_weighs_the_trajectory_near_the_key_action(tiny_dataset, keyed_copy, tmp_path):
    indices = [0, 5, 17, 40, 63]
    plain = _loss(keyed_copy, "lcil/tiny_keyed_train", indices, action_window="column")
    near = _loss(keyed_copy, "lcil/tiny_keyed_train", indices, action_window="column", key_window_weight=3.0)
    # A window wider than any phase weighs every step 1 + 3: the trajectory term, four times.
    flat = _loss(keyed_copy, "lcil/tiny_keyed_train", indices, action_window="column", key_window_weight=3.0,
                 key_window_width=1e6)
    traj, weight = plain[1]["loss_trajectory"], LcilConfig().trajectory_weight
    assert near[1]["loss_trajectory"] == flat[1]["loss_trajectory"] == traj  # logged unweighted
    assert flat[0] == pytest.approx(plain[0] + 3.0 * weight * traj, rel=1e-5)
    # At the default width only the steps near each key action gain: strictly between the two.
    assert plain[0] < near[0] < flat[0]
    # It reads the key columns: a copy without them is refused by name, a bad weight or width at once.
    with pytest.raises(MalformedBatchError, match="key_window_weight > 0 needs 'lcil.key_action'"):
        _loss(tiny_dataset.with_name("tiny_train"), "lcil/tiny_train", indices, action_window="column",
              key_window_weight=3.0)
    with pytest.raises(ValueError, match="key_window_weight"):
        make_policy_config("lcil", key_window_weight=-1.0)
    with pytest.raises(ValueError, match="key_window_width"):
        make_policy_config("lcil", key_window_width=0.0)
    # The recipe asks for the key columns and passes the weight on.
    recipe = Recipe(key_window_weight=3.0)
    assert "--policy.key_window_weight=3.0" in recipe.lerobot_args(tmp_path, "lcil/x", tmp_path / "out", "cpu")
    with _dataset_twin(tiny_dataset, "tiny_window") as other:
        assert KEY_PHASE in _layout(recipe.copy_of(other))


def test_a_window_of_the_wrong_width_or_an_unknown_source_is_a_clear_error(copy):
    with pytest.raises(ValueError, match="action_window"):
        LcilConfig(action_window="rows")
    with pytest.raises(MalformedBatchError, match="lcil.action_window"):
        _loss(copy, "lcil/tiny_train", [0, 1], action_window="column", horizon=8)


def test_a_label_row_is_split_only_by_well_formed_names(copy):
    names = _features(copy)[LABELS]["names"]
    assert label_layout(["a[0]", "a[1]", "b[0]"]) == (("a", 0, 2), ("b", 2, 3))
    for bad, why in ((["a[0]", "b[0]", "a[1]"], "out of order"), (["a[1]"], "out of order"),
                     (["a[0]", "a[2]"], "out of order"), (["a"], "not '<label>"), (None, "no element names")):
        with pytest.raises(MalformedBatchError, match=re.escape(why)):
            label_layout(bad)
    # A policy built without the dataset's names cannot split the row; a row of another width is refused.
    register_third_party_plugins()
    meta = LeRobotDatasetMetadata("lcil/tiny_train", root=copy)
    cfg = make_policy_config("lcil", device="cpu", action_window="column")
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ds = LeRobotDataset("lcil/tiny_train", root=copy, video_backend="pyav")
    batch = pre(torch.utils.data.default_collate([ds[i] for i in (0, 1)]))
    policy = make_policy(cfg, ds_meta=meta)  # which also gives cfg the dataset's features
    blind = LcilPolicy(cfg, dataset_stats=meta.stats)
    with pytest.raises(MalformedBatchError, match="build the policy with dataset_meta"):
        blind.forward(batch)
    with pytest.raises(MalformedBatchError, match=rf"'{re.escape(LABELS)}' must be \(B, {len(names)}\)"):
        policy.forward({**batch, LABELS: batch[LABELS][:, :-1]})


def test_lerobot_train_runs_on_the_copy_and_lcil_train_on_the_first_episodes(tiny_dataset, copy, tmp_path):
    proc = lerobot_train(copy, tmp_path / "stock", "--policy.action_window=column", "--log_freq=5", steps=10)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert re.search(r"step:10 .*loss_trajectory:", proc.stdout + proc.stderr)

    out = tmp_path / "recipe"
    args = ["--dataset", str(tiny_dataset), "--output", str(out), "--episodes", "8", "--steps", "6",
            "--batch-size", "8", "--num-workers", "0", "--seed", "7", "--state-noise", "0.2"]
    assert main(["train", *args]) == 0
    config = json.loads((out / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text())
    assert config["dataset"]["episodes"] == list(range(8))
    assert config["seed"] == 7 and config["policy"]["action_window"] == "column"
    assert config["policy"]["key_weight"] == Recipe.key_weight and config["policy"]["state_noise_std"] == 0.2
    assert config["policy"]["key_window_weight"] == Recipe.key_window_weight > 0  # the recipe's, on the keyed copy
    assert KEY_PHASE in _layout(tiny_dataset.with_name("tiny_train"))
    assert config["dataset"]["root"].endswith("tiny_train")


def test_the_recipe_leaves_the_state_noise_to_the_policy_unless_asked(tmp_path):
    def noise_flags(recipe):
        return [a for a in recipe.lerobot_args(tmp_path, "lcil/x", tmp_path / "out", "cpu") if "state_noise" in a]

    assert noise_flags(Recipe()) == []  # the policy's own default (LcilConfig.state_noise_std) applies
    assert noise_flags(Recipe(state_noise=0.0)) == ["--policy.state_noise_std=0.0"]


def test_training_on_more_episodes_than_recorded_is_refused_before_any_work(tiny_dataset, tmp_path, capsys):
    with pytest.raises(TrainError, match="holds 12 episodes, fewer than the 100 to train on"):
        train(Recipe(episodes=100), tiny_dataset, tmp_path / "out")
    with pytest.raises(TrainError, match="--episodes must be positive"):
        train(Recipe(episodes=0), tiny_dataset, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    # A top-up recording comes before training: the noise is refused before it.
    assert main(["train", "--dataset", str(tmp_path / "none"), "--output", str(tmp_path / "out"),
                 "--episodes", "100", "--state-noise", "-0.1"]) == 2
    assert "--state-noise must not be negative; got -0.1" in capsys.readouterr().err
    assert main(["train", "--dataset", str(tmp_path / "none"), "--output", str(tmp_path / "out"),
                 "--episodes", "100", "--key-window-weight", "-1"]) == 2
    assert "--key-window-weight must not be negative; got -1.0" in capsys.readouterr().err
    assert not (tmp_path / "none").exists() and not (tmp_path / "out").exists()


def test_the_loader_bench_times_each_reader_and_refuses_a_missing_dataset(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "loader.json"
    assert main(["bench", "loader", "--dataset", str(tiny_dataset), "--samples", "30", "--steps", "0", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert [r["samples"] for r in result["readers"]] == [20, 30, 30] and result["steps"] == []
    assert all(r["ms_per_sample"] > 0 for r in result["readers"])
    assert "one-row window" in capsys.readouterr().out
    assert main(["bench", "loader", "--dataset", str(tmp_path / "none")]) == 2
    assert "holds no recorded episodes" in capsys.readouterr().err


def test_the_learning_curve_trains_and_scores_each_size_once(tiny_dataset, tmp_path):
    out = tmp_path / "curve"
    args = ["bench", "curve", "--dataset", str(tiny_dataset), "--out", str(out), "--episodes", "8,4",
            "--steps", "4", "--scenes", "2", "--workers", "1"]
    assert main(args) == 0
    points = json.loads((out / "learning_curve.json").read_text())
    assert [p["episodes"] for p in points] == [4, 8]
    assert all(0.0 <= p["task_completion"] <= p["task_completion_thesis"] <= 1.0 for p in points)
    config = json.loads((out / "episodes-4" / "train" / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text())
    assert config["dataset"]["episodes"] == [0, 1, 2, 3] and config["steps"] == 4
    assert (out / "learning_curve.png").stat().st_size > 5_000
    stamp = (out / "episodes-8" / "eval" / "metrics.json").stat().st_mtime_ns
    assert main(args) == 0  # nothing is redone
    assert (out / "episodes-8" / "eval" / "metrics.json").stat().st_mtime_ns == stamp
    assert main([*args[:7], "20", *args[8:]]) == 2  # more episodes than recorded: refused
