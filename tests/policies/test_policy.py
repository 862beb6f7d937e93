"""The lcil policy as a LeRobot plug-in: factory, training, save / load, bad input."""

import json
import re
from pathlib import Path

import pytest
import torch
from lerobot.configs.types import FeatureType
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import get_policy_class, make_policy, make_policy_config, make_pre_post_processors
from lerobot.utils.import_utils import register_third_party_plugins

from lcil.scene.object_table import SLOTS
from lerobot_policy_lcil.modeling_lcil import LcilPolicy, MalformedBatchError
from train_helper import lerobot_train
from lerobot_policy_lcil.processor_lcil import MissingTaskError, WordVectorsProcessorStep

def _policy_and_processors(root: Path, **overrides):
    """What lerobot-train builds: the policy, its processors, the dataset with the
    policy's action window."""
    register_third_party_plugins()
    meta = LeRobotDatasetMetadata("lcil/tiny", root=root)
    cfg = make_policy_config("lcil", device="cpu", **overrides)
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ds = LeRobotDataset("lcil/tiny", root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta), video_backend="pyav")
    return ds, cfg, policy, pre, post


def _batch(ds, cfg, indices):
    return torch.utils.data.default_collate([ds[i] for i in indices])


def test_policy_type_resolves_through_lerobots_factory(tiny_dataset):
    register_third_party_plugins()
    cfg = make_policy_config("lcil", device="cpu")
    assert cfg.type == "lcil" and get_policy_class("lcil") is LcilPolicy
    ds, cfg, policy, pre, post = _policy_and_processors(tiny_dataset)
    assert any(isinstance(s, WordVectorsProcessorStep) for s in pre.steps)
    assert cfg.input_features["observation.environment_state"].type is FeatureType.ENV
    n = sum(p.numel() for p in policy.parameters())
    assert 30_000 < n < 100_000  # thesis-sized (the source model had ~41k)


def test_lerobot_train_runs_and_lowers_the_loss(tiny_dataset, tmp_path):
    out = tmp_path / "train"
    proc = lerobot_train(
        tiny_dataset, out, "--policy.optimizer_lr=1e-3", "--log_freq=10", "--seed=1", steps=150, batch_size=16, timeout=900
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    losses = [float(x) for x in re.findall(r"step:\d+ .*? loss:([0-9.]+)", proc.stdout + proc.stderr)]
    assert len(losses) >= 10
    assert sum(losses[-3:]) < 0.8 * sum(losses[:3]), losses
    assert (out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").exists()


def test_the_optimiser_preset_is_adam_stepping_every_tensor_in_one_pass():
    register_third_party_plugins()
    cfg = make_policy_config("lcil", device="cpu", optimizer_lr=3e-3)
    preset = cfg.get_optimizer_preset()
    assert preset.type == "lcil_adam" and preset.grad_clip_norm == cfg.optimizer_grad_clip_norm
    torch.manual_seed(0)
    grads = [[torch.randn(5, 3), torch.randn(3)] for _ in range(20)]
    values = []
    for build in (preset.build, lambda ps: torch.optim.Adam(ps, lr=3e-3, foreach=False)):
        params = [torch.nn.Parameter(torch.ones(5, 3)), torch.nn.Parameter(torch.zeros(3))]
        opt = build(params)
        for g in grads:
            for p, gp in zip(params, g):
                p.grad = gp.clone()
            opt.step()
        values.append([p.detach().clone() for p in params])
    assert opt.defaults["foreach"] is False and preset.build([torch.nn.Parameter(torch.zeros(1))]).defaults["foreach"] is True
    for a, b in zip(*values):  # the same update as the one-tensor-at-a-time loop
        assert torch.allclose(a, b, atol=1e-6) and not torch.equal(a, torch.ones_like(a))


def test_stock_resume_keeps_the_training_labels(tiny_checkpoint, tmp_path):
    # --resume rebuilds the processors from the checkpoint with LeRobot's own batch
    # converter; the lcil.* labels must still reach the loss.
    import shutil
    import subprocess
    import sys

    run = tmp_path / "train"
    shutil.copytree(tiny_checkpoint.parents[2], run, symlinks=True)
    config = run / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    assert json.loads(config.read_text())["optimizer"]["type"] == "lcil_adam"  # the plug-in's preset, resumed by name
    proc = subprocess.run(
        [str(Path(sys.executable).parent / "lerobot-train"), f"--config_path={config}", "--resume=true",
         "--steps=24", "--save_freq=24", f"--output_dir={run}"],
        capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    state = json.loads((run / "checkpoints" / "last" / "training_state" / "training_step.json").read_text())
    assert state["step"] == 24


def test_save_and_load_give_identical_actions(tiny_dataset, tmp_path):
    ds, cfg, policy, pre, post = _policy_and_processors(tiny_dataset)
    batch = pre(_batch(ds, cfg, [0, 5, 20]))
    policy.save_pretrained(tmp_path / "model")
    loaded = LcilPolicy.from_pretrained(tmp_path / "model")
    assert torch.equal(loaded.state_mean, policy.state_mean)
    policy.reset()
    loaded.reset()
    for _ in range(4):  # a few closed-loop steps with the same observations
        a, b = policy.select_action(batch), loaded.select_action(batch)
        assert torch.equal(a, b)
    assert policy.last_phase.shape == (3,) and policy.last_attention.shape == (3, SLOTS)
    assert policy.selected_slot.shape == (3,)
    chunk = policy.predict_action_chunk(batch)
    assert chunk.shape == (3, cfg.horizon, 8)


def test_forward_gives_every_loss_term(tiny_dataset):
    ds, cfg, policy, pre, post = _policy_and_processors(tiny_dataset)
    loss, info = policy.forward(pre(_batch(ds, cfg, [1, 2, 30])))
    assert loss.ndim == 0 and torch.isfinite(loss)
    for key in ("loss_attention", "loss_phase", "loss_phase_step", "loss_weights", "loss_trajectory", "attention_accuracy"):
        assert key in info
    loss.backward()
    assert all(p.grad is not None for p in policy.model.f_w.parameters())


def test_state_noise_perturbs_training_only(tiny_dataset):
    # The recipe's augmentation: in training the control model reads a noisy current
    # state (the demonstrated actions stay the targets); in evaluation, and so in
    # select_action, the state is read as it is.
    ds, cfg, policy, pre, post = _policy_and_processors(tiny_dataset, state_noise_std=0.05)
    batch = pre(_batch(ds, cfg, [1, 2, 30]))
    policy.train()
    torch.manual_seed(0)
    noisy = [policy.forward(batch)[1]["loss_trajectory"] for _ in range(2)]
    assert noisy[0] != noisy[1]
    policy.eval()
    with torch.no_grad():
        clean = [policy.forward(batch)[1]["loss_trajectory"] for _ in range(2)]
    assert clean[0] == clean[1]
    assert make_policy_config("lcil", state_noise_std=0.0).state_noise_std == 0.0
    assert make_policy_config("lcil").state_noise_std == 0.1


def test_a_checkpoint_of_the_six_slot_layout_still_loads_and_acts(tiny_dataset, tmp_path):
    # A policy trained before the 10-slot table (6 slots x 7 fields, cups and bins
    # only) reads today's table cut to its layout, and refuses a scene it cannot see.
    from dataclasses import replace

    from lcil.scene.object_table import SLOT_FEATURES
    from lerobot_policy_lcil.configuration_lcil import SIX_SLOT_LAYOUT, TABLE_FIELDS, TABLE_SLOTS

    assert (TABLE_SLOTS, TABLE_FIELDS) == (SLOTS, SLOT_FEATURES)  # the plug-in's copy of lcil's layout
    slots, fields = SIX_SLOT_LAYOUT
    ds, cfg, _, pre, _ = _policy_and_processors(tiny_dataset)
    old_cfg = make_policy_config("lcil", device="cpu", slots=slots, slot_features=fields, n_types=2)
    env = cfg.input_features["observation.environment_state"]
    old_cfg.input_features = {**cfg.input_features, "observation.environment_state": replace(env, shape=(slots * fields,))}
    old_cfg.output_features = dict(cfg.output_features)
    LcilPolicy(old_cfg, dataset_stats=LeRobotDatasetMetadata("lcil/tiny", root=tiny_dataset).stats).save_pretrained(tmp_path / "old")
    old = LcilPolicy.from_pretrained(tmp_path / "old")
    assert (old.config.slots, old.config.slot_features) == SIX_SLOT_LAYOUT
    batch = pre(_batch(ds, cfg, [0, 5, 20]))
    table = batch["observation.environment_state"]
    rows = table.view(3, SLOTS, SLOT_FEATURES)
    assert not rows[:, slots:].any()  # a thesis scene: the padding slots are empty
    own = dict(batch, **{"observation.environment_state": rows[:, :slots, :fields].reshape(3, -1)})
    old.reset()
    wide = old.select_action(batch)
    old.reset()
    assert torch.equal(wide, old.select_action(own))
    assert old.last_attention.shape == (3, slots)
    crowded = rows.clone()
    crowded[:, slots, 0] = 1.0  # a seventh object
    old.reset()
    with pytest.raises(MalformedBatchError, match="more than 6 objects"):
        old.select_action(dict(batch, **{"observation.environment_state": crowded.view(3, -1)}))


def test_malformed_batches_are_clear_errors(tiny_dataset):
    ds, cfg, policy, pre, post = _policy_and_processors(tiny_dataset)
    raw = _batch(ds, cfg, [0, 1])
    no_task = {k: v for k, v in raw.items() if k != "task"}
    with pytest.raises(MissingTaskError, match="no 'task'"):
        pre(no_task)
    batch = pre(raw)
    broken = dict(batch, **{"observation.environment_state": batch["observation.environment_state"][:, :30]})
    with pytest.raises(MalformedBatchError, match="observation.environment_state"):
        policy.select_action(broken)
    unlabelled = {k: v for k, v in batch.items() if k != "lcil.phase"}
    with pytest.raises(MalformedBatchError, match="lcil.phase"):
        policy.forward(unlabelled)
    with pytest.raises(ValueError, match="class_encoding"):
        make_policy_config("lcil", class_encoding="binary")
    with pytest.raises(ValueError, match="state_noise_std"):
        make_policy_config("lcil", state_noise_std=-0.1)
