"""Which scene seeds a recording covers: the plan depends only on the first seed, the
episode count and the scenes' sub-task counts, never on the number of workers."""

from __future__ import annotations

from dataclasses import dataclass

from lcil.demos.rollout import DemoSettings, plan_scene
from recorders.layout import DatasetLayout
from recorders.mcap_log import LOG_PATTERN


@dataclass(frozen=True)
class ScenePlan:
    seed: int
    planned: int  # episodes this scene contributes if all succeed (its sub-tasks, or 1 command)
    cap: int | None = None  # stop the command after this many sub-tasks


def plan_scenes(start: int, episodes: int, settings: DemoSettings, form: str = "subtask") -> list[ScenePlan]:
    """Consecutive scenes from ``start`` whose sub-tasks add up to ``episodes``, or in
    command form one scene per episode (a command is never cut short)."""
    if form == "command":
        return [ScenePlan(seed, 1) for seed in range(start, start + episodes)]
    plans, total, seed = [], 0, start
    while total < episodes:
        _, _, subtasks, _ = plan_scene(seed, settings)
        take = min(len(subtasks), episodes - total)
        plans.append(ScenePlan(seed, take, cap=take if take < len(subtasks) else None))
        total += take
        seed += 1
    return plans


def partition(plans: list[ScenePlan], parts: int) -> list[list[ScenePlan]]:
    """Contiguous blocks of about equal planned episodes (merge order = seed order)."""
    total = sum(p.planned for p in plans)
    parts = max(1, min(parts, len(plans)))
    blocks: list[list[ScenePlan]] = [[] for _ in range(parts)]
    acc = 0
    for p in plans:
        k = min(parts - 1, int(acc * parts / max(total, 1)))
        blocks[k].append(p)
        acc += p.planned
    return [b for b in blocks if b]


def logged_seeds(layout: DatasetLayout) -> set[int]:
    """Seeds with a complete MCAP log: every seed any run has used."""
    seeds = set()
    prefix, suffix = LOG_PATTERN.split("{")[0], ".mcap"
    for p in layout.mcap_dir.glob("scene-*.mcap") if layout.mcap_dir.exists() else []:
        try:
            seeds.add(int(p.name[len(prefix) : -len(suffix)]))
        except ValueError:
            continue
    return seeds
