"""``lcil train`` (``make train``): the recipe that trains the lcil policy with stock lerobot-train.

1. The dataset (``datasets/lcil/pick_place``) gets recorded up to the recipe's
   episode count if it holds fewer (by the command line, which owns the recorder).
2. A training copy is made with LeRobot's ``modify_features``: only the columns the
   policy reads, plus the action window as one flat row (``lcil.action_window``). The
   policy reads the object table, not pixels, and LeRobot's reader would decode a
   video frame for every sample anyway (23 ms a sample with the video); a delta
   window over ``action`` makes the reader format every column of 16 rows (2.4 ms a
   sample), where one row of the copy takes 0.2 ms. Measured on 2 cores.
3. ``lerobot-train --policy.type=lcil --policy.action_window=column`` runs on the copy
   with the recipe below.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATASET = Path("datasets/lcil/pick_place")
OUTPUT = Path("outputs/train/lcil")


@dataclass(frozen=True)
class Recipe:
    episodes: int = 2000  # sub-task episodes trained on (the first N), recorded where fewer
    steps: int = 20_000
    batch_size: int = 64
    lr: float = 1e-3  # peak of a cosine schedule; the thesis's constant 1e-4 needs ~10x the steps
    num_workers: int = 2
    seed: int = 1000
    save_freq: int = 5_000
    log_freq: int = 500
    horizon: int = 16  # the policy's action window (its default), written into the copy
    key_weight: float = 0.0  # the policy's loss on the key action (the copy's lcil.key_action)

    def lerobot_args(self, dataset: Path, repo_id: str, output: Path, device: str) -> list[str]:
        return [
            *lerobot_train_args(
                dataset, repo_id, output, device=device, steps=self.steps, batch_size=self.batch_size,
                num_workers=self.num_workers, save_freq=self.save_freq, log_freq=self.log_freq,
            ),
            f"--policy.optimizer_lr={self.lr}",
            "--policy.scheduler=cosine",
            "--policy.action_window=column",
            f"--policy.horizon={self.horizon}",
            f"--policy.key_weight={self.key_weight}",
            f"--seed={self.seed}",
        ]


def lerobot_train_args(
    dataset: Path,
    repo_id: str,
    output: Path,
    *,
    policy_type: str = "lcil",
    device: str = "cpu",
    steps: int,
    batch_size: int,
    num_workers: int,
    save_freq: int,
    log_freq: int | None = None,
) -> list[str]:
    """The flags any offline run of stock lerobot-train on an lcil dataset needs."""
    args = [
        f"--policy.type={policy_type}",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={dataset}",
        # Naming the decoder skips probing torchcodec, which cannot load here (no
        # system FFmpeg) and logs a page about it.
        "--dataset.video_backend=pyav",
        f"--policy.device={device}",
        "--policy.push_to_hub=false",
        f"--steps={steps}",
        f"--batch_size={batch_size}",
        f"--num_workers={num_workers}",
        f"--save_freq={save_freq}",
        "--wandb.enable=false",
        f"--output_dir={output}",
    ]
    if log_freq is not None:
        args.append(f"--log_freq={log_freq}")
    return args


class TrainError(RuntimeError):
    """The recipe cannot run (or lerobot-train failed); the message says why."""


def episodes_in(root: Path) -> int:
    """Episodes a LeRobot dataset folder holds (0 where there is none yet)."""
    info = root / "meta" / "info.json"
    return int(json.loads(info.read_text())["total_episodes"]) if info.is_file() else 0


# What the policy reads (the plug-in's names, repeated: lcil does not import the
# plug-in); everything else, the video first, stays out of the training copy.
POLICY_COLUMNS = (
    "observation.state",
    "observation.environment_state",
    "action",
    "lcil.target_slot",
    "lcil.target_mask",
    "lcil.phase",
    "lcil.phase_step",
    "lcil.start_state",
)
# Command episodes' columns (`lcil record --episode command`): the sub-task the policy
# acts on, where `task` is the whole command; kept where the dataset has them.
COMMAND_COLUMNS = ("lcil.subtask", "lcil.subtask_start")
INDEX_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")  # LeRobot's own
ACTION_WINDOW = "lcil.action_window"
ACTION_WINDOW_PAD = "lcil.action_window_is_pad"
KEY_ACTION = "lcil.key_action"
KEY_PHASE = "lcil.key_phase"
COPY_FORMAT = 5  # bump when the copy's content changes, so old copies are rebuilt
KEY_GRIPPER_CHANGE = 0.01  # m: the gripper command has left its first value: a grasp or a release begins


def key_index(gripper: np.ndarray) -> int | None:
    """A sub-task's key action: the first command whose gripper width has moved from the
    sub-task's first by more than KEY_GRIPPER_CHANGE (a pick closing, a place opening)."""
    moved = np.abs(np.asarray(gripper) - gripper[0]) > KEY_GRIPPER_CHANGE
    return int(np.argmax(moved)) if moved.any() else None


def key_actions(
    actions: np.ndarray, phases: np.ndarray, phase_steps: np.ndarray, segments: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each frame's sub-task key action (N, D) and its phase (N,).

    Action k is the target of frame k + 1, so it sits at phase phi*_k + dphi*. A
    segment whose gripper never moves takes its last action as its key.
    """
    keys = np.empty_like(actions)
    key_phase = np.empty(len(actions), dtype=np.float32)
    change = np.flatnonzero(np.diff(segments)) + 1
    for start, end in zip(np.r_[0, change], np.r_[change, len(actions)]):
        k = key_index(actions[start:end, -1])
        k = start + (end - 1 - start if k is None else k)
        keys[start:end] = actions[k]
        key_phase[start:end] = phases[k] + phase_steps[k]
    return keys, key_phase


def action_windows(actions: np.ndarray, episodes: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Each frame's next ``horizon`` actions (N, horizon, D) and which lie past its segment's end.

    As LeRobot's delta timestamps read them at an episode's end: an offset past the
    segment's last frame repeats that frame's action and is marked as padding.
    ``episodes`` holds each frame's segment id (its episode, or in command episodes its
    sub-task), frames of one segment contiguous and in order.
    """
    n = len(actions)
    if len(episodes) != n:
        raise ValueError(f"{n} actions but {len(episodes)} episode indices")
    change = np.flatnonzero(np.diff(episodes)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n]])
    last = np.repeat(ends - 1, ends - starts)  # each frame's episode's last frame
    wanted = np.arange(n)[:, None] + np.arange(horizon)[None, :]
    return actions[np.minimum(wanted, last[:, None])], wanted > last[:, None]


def training_copy(root: Path, horizon: int, key_columns: bool = False) -> Path:
    """``<root>_train``: the policy's columns plus the action window; rebuilt when the dataset changed.

    The window is one flat row of ``horizon * D`` numbers, which the policy reshapes:
    ``datasets`` formats a 2-D column through its Array2D extension type, which took 44 %
    of a sample's read (3.06 -> 1.71 ms a sample flat, 2 busy cores). The key-action
    columns, which only ``key_weight > 0`` reads, are written where ``key_columns`` asks
    (another 9 % of a read).
    """
    import pyarrow.parquet as pq
    from lerobot.datasets.dataset_tools import modify_features
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    copy = root.with_name(root.name + "_train")
    stamp = copy / "meta" / "lcil_source.json"
    info = json.loads((root / "meta" / "info.json").read_text())
    source = {
        "episodes": info["total_episodes"], "frames": info["total_frames"], "horizon": horizon,
        "key_columns": key_columns, "format": COPY_FORMAT,
    }
    if stamp.is_file() and json.loads(stamp.read_text()) == source:
        return copy
    missing = [c for c in (*POLICY_COLUMNS, *INDEX_COLUMNS) if c not in info["features"]]
    if missing:
        raise TrainError(f"{root} lacks the columns {missing} the lcil policy trains on; was it recorded by lcil record?")
    if copy.exists():
        shutil.rmtree(copy)
    # The window in the order modify_features writes rows: data files sorted by path.
    files = sorted((root / "data").glob("*/*.parquet"))
    has_subtasks = "lcil.subtask_index" in info["features"]
    columns = ["action", "lcil.phase", "lcil.phase_step", "episode_index"] + (["lcil.subtask_index"] if has_subtasks else [])
    tables = [pq.read_table(f, columns=columns) for f in files]
    actions = np.concatenate([np.stack(t.column("action").to_numpy(zero_copy_only=False)) for t in tables]).astype(np.float32)
    phases, steps = (
        np.concatenate([np.stack(t.column(c).to_numpy(zero_copy_only=False)) for t in tables]).astype(np.float32).reshape(-1)
        for c in ("lcil.phase", "lcil.phase_step")
    )
    episodes = np.concatenate([t.column("episode_index").to_numpy() for t in tables])
    subtasks = np.concatenate([t.column(columns[-1]).to_numpy() for t in tables])
    # A window stops at its sub-task's end: in a command episode the next sub-task follows.
    segments = np.concatenate([[0], np.cumsum((np.diff(episodes) != 0) | (np.diff(subtasks) != 0))])
    window, pad = action_windows(actions, segments, horizon)
    dim = actions.shape[1]
    added = {
        ACTION_WINDOW: (window.reshape(len(window), horizon * dim), {"dtype": "float32", "shape": [horizon * dim], "names": None}),
        ACTION_WINDOW_PAD: (pad, {"dtype": "bool", "shape": [horizon], "names": None}),
    }
    if key_columns:
        keys, key_phase = key_actions(actions, phases, steps, segments)
        added[KEY_ACTION] = (keys, {"dtype": "float32", "shape": [dim], "names": None})
        added[KEY_PHASE] = (key_phase[:, None], {"dtype": "float32", "shape": [1], "names": None})
    repo = f"{root.parent.name}/{root.name}"
    modify_features(
        LeRobotDataset(repo, root=root, video_backend="pyav"),
        add_features=added,
        remove_features=[k for k in info["features"] if k not in (*POLICY_COLUMNS, *COMMAND_COLUMNS, *INDEX_COLUMNS)],
        output_dir=copy,
        repo_id=f"{repo}_train",
    )
    stamp.write_text(json.dumps(source))
    return copy


def check_output(output: Path) -> None:
    """Refuse an existing output folder before anything is recorded or copied."""
    if output.exists():
        raise TrainError(f"{output} exists; move it away or pass --output to train into another folder")


def train(recipe: Recipe, dataset: Path = DATASET, output: Path = OUTPUT, device: str = "cpu") -> Path:
    """Stock lerobot-train on the dataset's training copy; the checkpoint's path."""
    check_output(output)
    if episodes_in(dataset) == 0:
        raise TrainError(f"{dataset} holds no recorded episodes; run lcil record first")
    have = episodes_in(dataset)
    if recipe.episodes < 1:
        raise TrainError(f"--episodes must be positive; got {recipe.episodes}")
    if have < recipe.episodes:
        raise TrainError(f"{dataset} holds {have} episodes, fewer than the {recipe.episodes} to train on")
    copy = training_copy(dataset, recipe.horizon, key_columns=recipe.key_weight > 0)
    args = recipe.lerobot_args(copy, f"{dataset.parent.name}/{copy.name}", output, device)
    if recipe.episodes < have:  # the first N, e.g. for a learning curve
        args.append(f"--dataset.episodes=[{','.join(map(str, range(recipe.episodes)))}]")
    exe = Path(sys.executable).parent / "lerobot-train"
    print("lcil train: " + " ".join([exe.name, *args]), file=sys.stderr)
    # One thread per process: the model is tiny, and the data workers need the cores.
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    rc = subprocess.run([str(exe), *args], env=env).returncode
    if rc != 0:
        raise TrainError(f"lerobot-train exited with status {rc} (its log is above)")
    return output / "checkpoints" / "last" / "pretrained_model"
