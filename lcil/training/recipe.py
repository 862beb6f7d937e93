"""``lcil train`` (``make train``): the recipe that trains the lcil policy with stock lerobot-train.

1. The dataset (``datasets/lcil/pick_place``) gets recorded up to the recipe's
   episode count if it holds fewer (by the command line, which owns the recorder).
2. A training copy is made with LeRobot's ``modify_features``: only the columns the
   policy reads, its labels and the action window side by side in one float row
   (``lcil.labels``). The policy reads the object table, not pixels, and LeRobot's
   reader would decode a video frame for every sample anyway (23 ms a sample with the
   video); a delta window over ``action`` makes the reader format every column of 16
   rows (2.4 ms a sample), where one row of the copy takes 0.2 ms. Measured on 2 cores.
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
    # The policy's extra trajectory weight near each key action (the same columns). At 4,
    # over three seeds: strict task completion 0.992 -> 0.997, strict place 0.994 -> 0.9986,
    # the plan's release 7.3 -> 5.5 mm from the demonstration's (BENCHMARKS.md).
    key_window_weight: float = 4.0
    state_noise: float | None = None  # the policy's training state noise (normalised std); None: its own default

    def __post_init__(self):
        # Here rather than in train(): lcil train may record a top-up before training.
        if self.state_noise is not None and self.state_noise < 0:
            raise TrainError(f"--state-noise must not be negative; got {self.state_noise}")
        if self.key_window_weight < 0:
            raise TrainError(f"--key-window-weight must not be negative; got {self.key_window_weight}")

    def copy_of(self, dataset: Path) -> Path:
        """The training copy this recipe reads: its window, and the key action where a loss reads it."""
        return training_copy(dataset, self.horizon, key_columns=self.key_weight > 0 or self.key_window_weight > 0)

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
            f"--policy.key_window_weight={self.key_window_weight}",
            *([] if self.state_noise is None else [f"--policy.state_noise_std={self.state_noise}"]),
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
# plug-in); everything else, the video first, stays out of the training copy. The
# first three stay columns (LeRobot's normaliser reads them); the labels go into the
# copy's one label row.
KEPT_COLUMNS = ("observation.state", "observation.environment_state", "action")
RECORDED_LABELS = ("lcil.target_slot", "lcil.target_mask", "lcil.phase", "lcil.phase_step", "lcil.start_state")
POLICY_COLUMNS = (*KEPT_COLUMNS, *RECORDED_LABELS)
# Command episodes' columns (`lcil record --episode command`): the sub-task the policy
# acts on, where `task` is the whole command; kept where the dataset has them.
COMMAND_COLUMNS = ("lcil.subtask", "lcil.subtask_start")
INDEX_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")  # LeRobot's own
ACTION_WINDOW = "lcil.action_window"
ACTION_WINDOW_PAD = "lcil.action_window_is_pad"
KEY_ACTION = "lcil.key_action"
KEY_PHASE = "lcil.key_phase"
# The copy's one label row, named element by element ("lcil.phase[0]"), which the
# policy splits back by those names: the recorded labels above, then the window, its
# padding and (where asked) the key action.
LABELS = "lcil.labels"
COPY_FORMAT = 6  # bump when the copy's content changes, so old copies are rebuilt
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


def _column(table, name: str) -> np.ndarray:
    """A parquet column as (rows,) or (rows, width) numbers."""
    col = table.column(name)
    values = col.to_numpy(zero_copy_only=False)
    return np.stack(values) if len(values) and isinstance(values[0], np.ndarray) else np.asarray(values)


def label_row(labels: dict[str, np.ndarray]) -> tuple[np.ndarray, list[str]]:
    """The labels side by side, (N, width) float32, and each element's name ("label[i]")."""
    parts = [np.asarray(v, dtype=np.float32).reshape(len(v), -1) for v in labels.values()]
    names = [f"{key}[{i}]" for key, part in zip(labels, parts) for i in range(part.shape[1])]
    return np.concatenate(parts, axis=1), names


def training_copy(root: Path, horizon: int, key_columns: bool = False) -> Path:
    """``<root>_train``: the policy's columns and its labels in one row; rebuilt when the dataset changed.

    ``datasets`` reads a row column by column (a list per column, then a tensor per
    column), so the labels, the window and its padding are one float row
    (``lcil.labels``, the window flat, ``horizon * D`` numbers, which the policy
    reshapes): 15 columns became 9, and a row's read in ``datasets`` 0.59 -> 0.42 ms (one
    quiet core). A 2-D window column had cost another 44 % (its Array2D extension
    type). The key action, which only ``key_weight > 0`` reads, is added where
    ``key_columns`` asks.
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
    subtask = ["lcil.subtask_index"] if "lcil.subtask_index" in info["features"] else []
    columns = ["action", "episode_index", *RECORDED_LABELS, *subtask]
    tables = [pq.read_table(f, columns=columns) for f in files]
    read = {c: np.concatenate([_column(t, c) for t in tables]) for c in columns}
    actions = read["action"].astype(np.float32)
    phases, steps = (read[c].astype(np.float32).reshape(-1) for c in ("lcil.phase", "lcil.phase_step"))
    episodes = read["episode_index"]
    # A window stops at its sub-task's end: in a command episode the next sub-task follows.
    changes = np.diff(episodes) != 0
    if subtask:
        changes |= np.diff(read[subtask[0]]) != 0
    segments = np.concatenate([[0], np.cumsum(changes)])
    window, pad = action_windows(actions, segments, horizon)
    labels = {c: read[c] for c in RECORDED_LABELS}
    labels[ACTION_WINDOW], labels[ACTION_WINDOW_PAD] = window, pad
    if key_columns:
        labels[KEY_ACTION], labels[KEY_PHASE] = key_actions(actions, phases, steps, segments)
    row, names = label_row(labels)
    repo = f"{root.parent.name}/{root.name}"
    modify_features(
        LeRobotDataset(repo, root=root, video_backend="pyav"),
        add_features={LABELS: (row, {"dtype": "float32", "shape": [row.shape[1]], "names": names})},
        remove_features=[k for k in info["features"] if k not in (*KEPT_COLUMNS, *COMMAND_COLUMNS, *INDEX_COLUMNS)],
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
    copy = recipe.copy_of(dataset)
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
