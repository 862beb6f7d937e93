"""``lcil eval``: the hierarchical runner on novel sorting and kitting scenes.

Scenes come from the evaluation split (their own random stream, so no seed
repeats a training scene); the first half of the seeds get a sorting command, the
second half a kitting command, each drawn at random among the commands the scene
can satisfy (thesis 4.1.2).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

from lcil.commands import draw_command
from lcil.evaluation.metrics import METRIC_KEYS, summarize, taxonomy, blame
from lcil.sampler import SPLITS, sample_scene

DEFAULT_SCENES = 600


def scene_plan(scenes: int, first_seed: int = 0) -> list[tuple[int, str]]:
    half = scenes // 2
    return [(first_seed + k, "sorting" if k < half else "kitting") for k in range(scenes)]


def command_for(seed: int, kind: str):
    scene = sample_scene(seed, split="eval")
    rng = np.random.default_rng(np.random.SeedSequence([seed, SPLITS["eval"], 2]))
    return scene, draw_command(scene, rng, kind)


_CONTROLLER = None


def _init_worker(policy: str | None, one_thread: bool = True) -> None:
    global _CONTROLLER
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    if policy:
        if one_thread:  # one process per core
            import torch

            torch.set_num_threads(1)
        from lcil.runner import PolicyController

        _CONTROLLER = PolicyController(policy)
    else:
        _CONTROLLER = "expert"


def _run_one(job: tuple[int, str, bool]):
    from lcil.runner import run_command

    seed, kind, record = job
    scene, command = command_for(seed, kind)
    try:
        return run_command(scene, command, _CONTROLLER, record=record, kind=kind)
    except Exception as exc:  # one broken scene must not cost the other 599: record it, loudly
        import traceback

        from lcil.runner import CommandOutcome

        print(f"lcil eval: scene {seed} raised:\n{traceback.format_exc()}", file=sys.stderr)
        return CommandOutcome(seed, kind, command.text, failure=f"error: {type(exc).__name__}: {exc}")


def _run_chunk(jobs, policy):
    """A Ray task: a chunk of scenes with one controller."""
    _init_worker(policy)
    return [_run_one(job) for job in jobs]


def evaluate(
    out: Path,
    scenes: int = DEFAULT_SCENES,
    first_seed: int = 0,
    policy: str | None = None,
    workers: int = 1,
    videos: int = 3,
    progress: bool = True,
    backend: str = "local",
    ray_address: str | None = None,
) -> dict:
    """Run every scene, write metrics.json, the report, plots, failure list and videos."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(seed, kind, False) for seed, kind in scene_plan(scenes, first_seed)]
    started = time.time()
    outcomes = []
    bar = tqdm(total=len(jobs), unit="scene", desc="evaluating", disable=not progress, file=sys.stderr)
    if backend == "ray":
        from recorders import ray_backend

        def collect(outcome):
            outcomes.append(outcome)
            bar.update()

        size = max(1, len(jobs) // (4 * max(workers, 1)))
        chunks = [jobs[k : k + size] for k in range(0, len(jobs), size)]
        ray_backend.map_tasks(_run_chunk, chunks, (policy,), collect, address=ray_address)
    elif workers <= 1:
        _init_worker(policy, one_thread=False)
        for job in jobs:
            outcomes.append(_run_one(job))
            bar.update()
    else:
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(policy,)) as pool:
            for outcome in pool.imap_unordered(_run_one, jobs, chunksize=4):
                outcomes.append(outcome)
                bar.update()
    bar.close()
    seconds = time.time() - started
    outcomes.sort(key=lambda o: o.seed)
    metrics = summarize(outcomes)
    metrics["controller"] = "expert" if policy is None else str(policy)
    metrics["scenes"] = scenes
    metrics["first_seed"] = first_seed
    metrics["seconds"] = round(seconds, 1)
    metrics["backend"] = backend
    metrics["failures"] = taxonomy(outcomes)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    failures = [
        {"seed": o.seed, "kind": o.kind, "command": o.command, "module": blame(o), "reason": o.failure}
        for o in outcomes
        if not o.completed
    ]
    (out / "failures.json").write_text(json.dumps(failures, indent=2))
    from lcil.evaluation.report import write_plots, write_report

    write_plots(outcomes, metrics, out)
    write_report(metrics, failures, out)
    for stale in (out / "videos").glob("failure-*.mp4"):  # an earlier run's videos would not match this report
        stale.unlink()
    if videos and failures:
        _init_worker(policy, one_thread=False)
        from lcil.evaluation.video import write_video

        for f in failures[:videos]:
            o = _run_one((f["seed"], f["kind"], True))
            write_video(o, out / "videos" / f"failure-{f['kind']}-{f['seed']}.mp4")
    return metrics


__all__ = ["evaluate", "scene_plan", "command_for", "METRIC_KEYS"]
