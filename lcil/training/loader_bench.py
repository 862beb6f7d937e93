"""``lcil bench loader``: where a training step's time goes, reader by reader.

Two measurements on a recorded dataset:
- LeRobot's reader alone: milliseconds a sample for the action window read three
  ways: the recording with delta timestamps (which decodes a video frame too); the
  recording without its video, with delta timestamps (the recipe before the
  training copy); the training copy's one-row window (the recipe now);
- short stock ``lerobot-train`` runs of the last two, with the update and
  data-wait seconds a step that lerobot-train itself logs.
"""

from __future__ import annotations

import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from lcil.training.recipe import Recipe, lerobot_train_args, training_copy


@dataclass(frozen=True)
class ReaderTime:
    source: str
    samples: int
    ms_per_sample: float


@dataclass(frozen=True)
class StepTime:
    action_window: str
    steps: int
    update_s: float  # lerobot-train's updt_s at the last log line
    data_s: float  # lerobot-train's data_s: waiting for the next batch
    wall_s: float  # the whole run, start-up included

    @property
    def step_s(self) -> float:
        return self.update_s + self.data_s


def time_reader(dataset, indices: list[int]) -> float:
    """Milliseconds a sample to read ``indices`` from a LeRobot dataset (after a warm-up)."""
    for i in indices[:20]:
        dataset[i]
    start = time.perf_counter()
    for i in indices:
        dataset[i]
    return (time.perf_counter() - start) / len(indices) * 1e3


def video_free_copy(root: Path, folder: Path) -> Path:
    """The recording without its videos (every other column kept), as the recipe once trained on."""
    from lerobot.datasets.dataset_tools import remove_feature
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    info = json.loads((root / "meta" / "info.json").read_text())
    videos = [k for k, v in info["features"].items() if v["dtype"] == "video"]
    repo = f"{root.parent.name}/{root.name}"
    if not videos:
        return root
    remove_feature(LeRobotDataset(repo, root=root, video_backend="pyav"), feature_names=videos, output_dir=folder, repo_id=repo + "_novideo")
    return folder


def bench_readers(root: Path, plain: Path, horizon: int, samples: int, seed: int = 0) -> list[ReaderTime]:
    """Reader times: the recording and ``plain`` (its video-free copy) by delta window, the training copy by row."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    copy = training_copy(root, horizon)
    repo = f"{root.parent.name}/{root.name}"
    window = {"action": [k / _fps(root) for k in range(horizon)]}
    readers = [
        ("recording, delta window (decodes a video frame)", LeRobotDataset(repo, root=root, delta_timestamps=window, video_backend="pyav"), max(20, samples // 10)),
        ("recording without video, delta window (the recipe before)", LeRobotDataset(repo + "_novideo", root=plain, delta_timestamps=window), samples),
        ("training copy, one-row window (the recipe)", LeRobotDataset(repo + "_train", root=copy), samples),
    ]
    rng = random.Random(seed)
    out = []
    for name, ds, n in readers:
        indices = [rng.randrange(len(ds)) for _ in range(n)]
        out.append(ReaderTime(name, n, round(time_reader(ds, indices), 3)))
    return out


def bench_steps(root: Path, plain: Path, steps: int, recipe: Recipe | None = None) -> list[StepTime]:
    """Short recipe runs of stock lerobot-train: delta windows on ``plain``, rows on the training copy."""
    recipe = recipe or Recipe()
    copy = recipe.copy_of(root)
    exe = Path(sys.executable).parent / "lerobot-train"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    out = []
    for source, data in (("delta", plain), ("column", copy)):
        with tempfile.TemporaryDirectory(prefix="lcil-bench-train-") as tmp:
            args = lerobot_train_args(
                data, f"{root.parent.name}/{data.name}", Path(tmp) / "run", steps=steps, batch_size=recipe.batch_size,
                num_workers=recipe.num_workers, save_freq=steps, log_freq=max(1, steps // 2),
            )
            args += [f"--policy.optimizer_lr={recipe.lr}", "--policy.scheduler=cosine", f"--seed={recipe.seed}",
                     f"--policy.action_window={source}", f"--policy.horizon={recipe.horizon}"]
            start = time.perf_counter()
            proc = subprocess.run([str(exe), *args], env=env, capture_output=True, text=True, check=False)
            wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"lerobot-train ({source} window) failed:\n{proc.stderr[-2000:]}")
        logged = re.findall(r"updt_s:([0-9.]+) data_s:([0-9.]+)", proc.stdout + proc.stderr)
        if not logged:
            raise RuntimeError(f"lerobot-train ({source} window) logged no step times")
        update, wait = map(float, logged[-1])
        out.append(StepTime(source, steps, update, wait, round(wall, 1)))
    return out


def markdown(readers: list[ReaderTime], steps: list[StepTime]) -> str:
    lines = ["| reader | samples | ms a sample |", "|---|---|---|"]
    lines += [f"| {r.source} | {r.samples} | {r.ms_per_sample:.2f} |" for r in readers]
    if steps:
        lines += ["", "| lerobot-train, action window | steps | update s/step | data wait s/step | wall s |", "|---|---|---|---|---|"]
        lines += [f"| {s.action_window} | {s.steps} | {s.update_s:.3f} | {s.data_s:.3f} | {s.wall_s:.0f} |" for s in steps]
    return "\n".join(lines)


def as_dict(readers: list[ReaderTime], steps: list[StepTime]) -> dict:
    return {"readers": [asdict(r) for r in readers], "steps": [{**asdict(s), "step_s": s.step_s} for s in steps]}


def _fps(root: Path) -> int:
    return int(json.loads((root / "meta" / "info.json").read_text())["fps"])
