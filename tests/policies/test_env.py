"""The lerobot_env_lcil gymnasium plug-in and stock lerobot-eval on an lcil checkpoint."""

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from lerobot.envs.configs import EnvConfig
from lerobot.envs.factory import make_env
from lerobot.utils.import_utils import register_third_party_plugins

from lcil.sim.expert import ScriptedExpert
from lcil.scene.object_table import SLOT_FEATURES, SLOTS

BIN = Path(sys.executable).parent


def _env(task: str, **kw):
    register_third_party_plugins()
    cfg = EnvConfig.get_choice_class("lcil")(task=task, obs_type="agent_pos", **kw)
    return cfg, make_env(cfg, n_envs=1)["lcil"][0]


def _expert_actions(vec) -> np.ndarray:
    env = vec.envs[0].unwrapped
    return ScriptedExpert(env.sim).plan(env.current).actions


def test_the_expert_succeeds_in_both_environments():
    for task in ("LcilPick-v0", "LcilPlace-v0"):
        for seed in (3, 11):
            _, vec = _env(task)
            obs, info = vec.reset(seed=[seed])
            assert obs["environment_state"].shape == (1, SLOTS * SLOT_FEATURES) and obs["agent_pos"].shape == (1, 8)
            (text,) = vec.call("task_description")
            assert text.split()[0] in ("pick", "grab", "take", "lift", "grasp", "get", "place", "put", "drop", "set", "release", "lower")
            done = False
            for action in _expert_actions(vec):
                obs, reward, terminated, truncated, info = vec.step(action[None])
                if terminated[0]:
                    done = True
                    break
            assert done, f"{task} seed {seed}: the expert did not finish"
            assert info["final_info"]["is_success"][0] if "final_info" in info else info["is_success"][0]
            vec.close()


def test_holding_still_fails_by_timeout_and_seeds_repeat():
    _, vec = _env("LcilPick-v0", episode_length=5)
    obs, _ = vec.reset(seed=[7])
    first = obs["environment_state"].copy()
    for _ in range(5):
        obs, reward, terminated, truncated, info = vec.step(vec.envs[0].unwrapped.sim.command[None])
    assert truncated[0] and not terminated[0] and reward[0] == 0
    obs, _ = vec.reset(seed=[7])
    assert np.array_equal(obs["environment_state"], first)
    vec.close()


def test_the_env_configs_features_are_the_envs_observations():
    cfg, vec = _env("LcilPick-v0")
    space = vec.envs[0].unwrapped.observation_space
    assert cfg.features["environment_state"].shape == space["environment_state"].shape
    assert cfg.features["agent_pos"].shape == space["agent_pos"].shape
    vec.close()


def test_the_env_registers_with_gymnasium():
    register_third_party_plugins()
    import lerobot_env_lcil  # noqa: F401

    assert "lerobot_env_lcil/LcilPick-v0" in gym.registry and "lerobot_env_lcil/LcilPlace-v0" in gym.registry


def test_stock_lerobot_eval_loads_an_lcil_checkpoint(tiny_checkpoint, tmp_path):
    ckpt = tiny_checkpoint
    out = tmp_path / "eval"
    proc = subprocess.run(
        [
            str(BIN / "lerobot-eval"),
            f"--policy.path={ckpt}",
            "--policy.device=cpu",
            "--env.type=lcil",
            "--env.task=LcilPick-v0",
            "--env.obs_type=agent_pos",
            "--env.episode_length=10",
            "--eval.n_episodes=2",
            "--eval.batch_size=2",
            f"--output_dir={out}",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    text = json.dumps(info)
    assert "pc_success" in text


def test_the_env_perturbs_its_sub_task_in_the_simulator_and_reports_the_events():
    from lcil.sim.perturb import PerturbError

    for task, perturb in (("LcilPick-v0", "displace"), ("LcilPlace-v0", "slip"), ("LcilPlace-v0", "bin"), ("LcilPick-v0", "noise")):
        _, vec = _env(task, perturb=perturb)
        vec.reset(seed=[3])
        env = vec.envs[0].unwrapped
        table = env._table.copy()
        for action in _expert_actions(vec):
            obs, reward, terminated, truncated, info = vec.step(action[None])
            if terminated[0] or truncated[0]:
                break
            assert np.array_equal(obs["environment_state"][0], table)  # what the policy is shown is never edited
        # The vector env resets a finished episode at once: its last info is in final_info.
        events = (info["final_info"] if "final_info" in info else info)["perturbations"][0]
        assert events[0]["kind"] == perturb
        assert [e for e in events if not e["detail"].startswith("skipped")], f"{task} {perturb}: {events}"
        vec.close()
    with_info = _env("LcilPick-v0", perturb="noise")[1]
    with_info.reset(seed=[3])
    _, _, _, _, info = with_info.step(with_info.envs[0].unwrapped.sim.command[None])
    assert info["perturbations"][0][0]["kind"] == "noise"
    with_info.close()
    try:
        _env("LcilPick-v0", perturb="slip")
    except PerturbError as exc:
        assert "'slip' acts during a place" in str(exc)
    else:
        raise AssertionError("a slip in a pick env must be refused")


def test_the_env_builds_varied_worlds_and_names_a_bad_world_axis_or_detector(tmp_path):
    import pytest

    from lcil.scene.objects import SceneError

    _, thesis = _env("LcilPick-v0")
    thesis.reset(seed=[3])
    _, vec = _env("LcilPick-v0", world="varied", axis="clutter", object_table="ground_truth")
    obs, _ = vec.reset(seed=[3])
    env = vec.envs[0].unwrapped
    assert env.sim.scene.world.clutter and env.sim._distractors  # distractors on the table
    assert env.sim.scene.objects == thesis.envs[0].unwrapped.sim.scene.objects  # the seed's layout, another look
    for action in _expert_actions(vec):
        obs, reward, terminated, truncated, info = vec.step(action[None])
        if terminated[0]:
            break
    assert (info["final_info"] if "final_info" in info else info)["is_success"][0]
    vec.close()
    thesis.close()
    with pytest.raises(SceneError, match="unknown world axis 'fog'"):
        _env("LcilPick-v0", world="varied", axis="fog")
    with pytest.raises(SceneError, match="needs --world varied"):
        _env("LcilPick-v0", axis="lighting")
    with pytest.raises(FileNotFoundError, match="neither 'hue' nor a folder holding a trained detector"):
        _env("LcilPick-v0", detector=str(tmp_path))
    # the shapes axis: a detector that reads it, at a size it reads
    with pytest.raises(ValueError, match="too coarse for the hue detector"):
        _env("LcilPick-v0", world="varied", axis="shapes", observation_height=120, observation_width=160)
    import json

    import torch

    from lcil.perception.learned import CONFIG_FILE, THESIS_CLASSES, WEIGHTS_FILE, NetConfig, PixelNet

    config = NetConfig(width=4, classes=THESIS_CLASSES)
    torch.save(PixelNet(config).state_dict(), tmp_path / WEIGHTS_FILE)
    (tmp_path / CONFIG_FILE).write_text(json.dumps(config.to_dict()))
    with pytest.raises(ValueError, match="trained on cups and bins only"):
        _env("LcilPick-v0", world="varied", axis="shapes", detector=str(tmp_path))
