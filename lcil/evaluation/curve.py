"""``lcil bench curve``: task completion against the number of training demonstrations.

For each size N: the ``make train`` recipe on the dataset's first N sub-task episodes,
then ``lcil eval`` on the same unseen scenes. A size whose checkpoint or metrics
already exist under the output folder is not redone, so an interrupted curve
continues where it stopped.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from lcil.evaluation.report import save_figure
from lcil.evaluation.run import DEFAULT_SCENES, evaluate
from lcil.training.recipe import Recipe, TrainError, episodes_in, train


@dataclass(frozen=True)
class CurvePoint:
    episodes: int
    task_completion: float  # strict place
    task_completion_thesis: float  # the thesis's lenient place
    place_strict: float | None  # None where no place was attempted
    pick: float | None
    attention: float | None
    checkpoint: str


def point_folder(out: Path, episodes: int) -> Path:
    return Path(out) / f"episodes-{episodes}"


def learning_curve(
    dataset: Path,
    out: Path,
    sizes: list[int],
    seed: int = Recipe.seed,
    scenes: int = DEFAULT_SCENES,
    workers: int = 1,
    steps: int = Recipe.steps,
) -> list[CurvePoint]:
    if not sizes or any(n < 1 for n in sizes):
        raise TrainError(f"--episodes must list positive sizes; got {sizes}")
    have = episodes_in(dataset)
    if have < max(sizes):
        raise TrainError(f"{dataset} holds {have} episodes; record up to {max(sizes)} first (lcil record --episodes ...)")
    points = []
    for n in sorted(sizes):
        folder = point_folder(out, n)
        checkpoint = folder / "train" / "checkpoints" / "last" / "pretrained_model"
        if not (checkpoint / "model.safetensors").is_file():
            if (folder / "train").exists():
                raise TrainError(f"{folder / 'train'} holds an unfinished run; move it away to train size {n} again")
            train(Recipe(episodes=n, seed=seed, steps=steps), dataset, folder / "train")
        metrics_file = folder / "eval" / "metrics.json"
        if not metrics_file.is_file():
            evaluate(folder / "eval", scenes=scenes, policy=str(checkpoint), workers=workers, videos=0)
        points.append(read_point(n, metrics_file, checkpoint))
    return points


def read_point(episodes: int, metrics_file: Path, checkpoint: Path) -> CurvePoint:
    overall = json.loads(Path(metrics_file).read_text())["overall"]
    return CurvePoint(
        episodes,
        overall["task_completion"],
        overall["task_completion_lenient"],
        overall["place_strict"],
        overall["pick"],
        overall["attention"],
        str(checkpoint),
    )


def markdown(points: list[CurvePoint]) -> str:
    lines = [
        "| sub-task episodes | task completion (strict place) | task completion (thesis place) | strict place | pick | attention |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {p.episodes} | {_figure(p.task_completion)} | {_figure(p.task_completion_thesis)} | "
        f"{_figure(p.place_strict)} | {_figure(p.pick)} | {_figure(p.attention)} |"
        for p in points
    ]
    return "\n".join(lines)


def _figure(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def plot(points: list[CurvePoint], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [p.episodes for p in points]
    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=120)
    ax.plot(x, [p.task_completion for p in points], "o-", label="task completion (strict place)")
    ax.plot(x, [p.task_completion_thesis for p in points], "s--", label="task completion (thesis place)")
    ax.axhline(0.95, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.minorticks_off()  # only the sizes trained on are labelled
    ax.set_xticks(x, [str(v) for v in x])
    ax.set_xlabel("training demonstrations (sub-task episodes)")
    ax.set_ylabel("600 unseen scenes")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def as_dict(points: list[CurvePoint]) -> list[dict]:
    return [asdict(p) for p in points]
