"""``lcil eval``: the hierarchical runner on novel sorting and kitting scenes, scored.

Scenes and commands: :mod:`lcil.evaluation.scenes`; one command's score:
:mod:`lcil.evaluation.scoring`; the arithmetic: :mod:`lcil.evaluation.metrics`.
Scenes run in worker processes on this machine or as Ray tasks.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from lcil.evaluation.metrics import blame, strict_json, summarize, taxonomy
from lcil.evaluation.scenes import DEFAULT_SCENES, command_for, natural_plan, scene_plan
from lcil.perception.select import detector_name

_CONTROLLER = None


def _init_worker(policy: str | None, one_thread: bool = True, learned_detector: bool = False) -> None:
    global _CONTROLLER
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    if one_thread and (policy or learned_detector):  # one process per core, torch included
        import torch

        torch.set_num_threads(1)
    if policy:
        from lcil.control.controllers import PolicyController

        _CONTROLLER = PolicyController(policy)
    else:
        _CONTROLLER = "expert"


def _run_one(job: tuple):
    from lcil.evaluation.scoring import CommandOutcome, score_command

    seed, plan_kind, record, perturb, recovery, on_move, world, detector = job
    scene, command = command_for(seed, plan_kind, world)
    kind = command.kind  # the group its effect belongs to: sorting or kitting
    try:
        return score_command(scene, command, _CONTROLLER, record=record, kind=kind, perturb=perturb, recovery=recovery,
                             on_move=on_move, detector=detector)
    except Exception as exc:  # one broken scene must not cost the other 599: record it, loudly
        import traceback

        print(f"lcil eval: scene {seed} raised:\n{traceback.format_exc()}", file=sys.stderr)
        failed = CommandOutcome(seed, kind, command.text, failure=f"error: {type(exc).__name__}: {exc}")
        failed.construction = getattr(command, "construction", None)
        failed.perturbation = perturb
        return failed


def _event_counts(outcomes) -> dict:
    """How often the perturbation fired, and how far (mean size of the firings)."""
    fired = [e for o in outcomes for e in o.perturbations if not e["detail"].startswith("skipped")]
    skipped = sum(1 for o in outcomes for e in o.perturbations if e["detail"].startswith("skipped"))
    sizes = [e["size"] for e in fired]
    return {"fired": len(fired), "skipped": skipped, "scenes": len(outcomes),
            "mean_size": round(sum(sizes) / len(sizes), 4) if sizes else None}


def _run_chunk(jobs, policy, learned_detector=False):
    """A Ray task: a chunk of scenes with one controller."""
    _init_worker(policy, True, learned_detector)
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
    commands: str = "thesis",
    perturb: str | None = None,
    recovery: bool = False,
    on_move: str = "restart",
    world=None,
    detector: bool | str = True,
) -> dict:
    """Run every scene, write metrics.json, the report, plots, failure list and videos.

    ``commands``: "thesis" (the source's sorting and kitting templates) or "natural"
    (the constructions beyond them, :mod:`lcil.language.natural`). ``perturb``: a
    :mod:`lcil.sim.perturb` kind applied to every command; each scene's events go to
    ``perturbations.json``. ``recovery``: the runner's retry states and closed-loop
    perception; metrics keep their keys (after retries) and add first-attempt figures
    and the retries used; ``on_move`` (:data:`lcil.control.runner.ON_MOVE`): what a pick
    does when its cup is seen to move. ``world``: a :class:`lcil.scene.world.WorldConfig`
    (None: the thesis world); the scenes' layouts and commands are the same in every world.
    ``detector``: True (the hue detector) or a trained detector's folder.
    """
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plan = natural_plan(scenes, first_seed) if commands == "natural" else scene_plan(scenes, first_seed)
    jobs = [(seed, kind, False, perturb, recovery, on_move, world, detector) for seed, kind in plan]
    plan_kind = dict(plan)
    started = time.time()
    outcomes = []
    bar = tqdm(total=len(jobs), unit="scene", desc="evaluating", disable=not progress, file=sys.stderr)
    if backend == "ray":
        from lcil.parallel import ray_cluster

        def collect(outcome):
            outcomes.append(outcome)
            bar.update()

        size = max(1, len(jobs) // (4 * max(workers, 1)))
        chunks = [jobs[k : k + size] for k in range(0, len(jobs), size)]
        ray_cluster.map_tasks(_run_chunk, chunks, (policy, detector is not True), collect, address=ray_address)
    elif workers <= 1:
        _init_worker(policy, one_thread=False)
        for job in jobs:
            outcomes.append(_run_one(job))
            bar.update()
    else:
        from lcil.parallel.processes import imap_unordered

        for outcome in imap_unordered(_run_one, jobs, workers, _init_worker, (policy, True, detector is not True), chunksize=4):
            outcomes.append(outcome)
            bar.update()
    bar.close()
    seconds = time.time() - started
    outcomes.sort(key=lambda o: o.seed)
    metrics = summarize(outcomes)
    metrics["controller"] = "expert" if policy is None else str(policy)
    metrics["scenes"] = scenes
    metrics["first_seed"] = first_seed
    metrics["commands"] = commands
    metrics["world"] = "thesis" if world is None else world.label
    metrics["detector"] = detector_name(detector)
    metrics["perturbation"] = perturb
    metrics["recovery"] = recovery
    if recovery:
        metrics["on_move"] = on_move
    if perturb is not None:
        metrics["perturbation_events"] = _event_counts(outcomes)
        log = [{"seed": o.seed, "kind": o.kind, "completed": o.completed, "events": o.perturbations,
                "requirements": o.perturbation_checks} for o in outcomes]
        (out / "perturbations.json").write_text(strict_json(log, indent=2))
    metrics["seconds"] = round(seconds, 1)
    metrics["backend"] = backend
    metrics["failures"] = taxonomy(outcomes)
    (out / "metrics.json").write_text(strict_json(metrics, indent=2))
    failures = [
        {"seed": o.seed, "kind": o.kind, "construction": o.construction, "command": o.command, "module": blame(o),
         "reason": o.failure, "release_offsets_mm": [s.release_offset_mm for s in o.subtasks if s.action == "place"],
         "falls": [s.fell_detail for s in o.subtasks if s.fell is not None],
         **({"perturbations": o.perturbations} if perturb else {})}
        for o in outcomes
        if not o.completed
    ]
    (out / "failures.json").write_text(strict_json(failures, indent=2))
    from lcil.evaluation.report import write_plots, write_report

    write_plots(outcomes, metrics, out)
    write_report(metrics, failures, out)
    for stale in (out / "videos").glob("failure-*.mp4"):  # an earlier run's videos would not match this report
        stale.unlink()
    if videos and failures:
        _init_worker(policy, one_thread=False)
        from lcil.evaluation.video import write_video

        for f in failures[:videos]:
            o = _run_one((f["seed"], plan_kind[f["seed"]], True, perturb, recovery, on_move, world, detector))
            write_video(o, out / "videos" / f"failure-{f['kind']}-{f['seed']}.mp4")
    return metrics

