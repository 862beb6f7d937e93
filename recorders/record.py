"""``lcil record``: plan scenes, record them in worker processes, merge, swap in.

Guarantees, and how:

- Same seeds, same episodes: a scene seed fixes the layout, the command and the
  expert's motion; the plan (which seeds, where the last command is cut) depends
  only on the first seed, the episode count and the per-scene results, never on
  the number of workers; shards are merged in seed order.
- A kill loses at most the commands in flight: each finished command is first
  committed as an MCAP log (atomic rename), then added to its worker's shard. The
  dataset itself changes only by an atomic swap at the end. The next run converts
  any committed log that is not in the dataset yet ("recovered").
- Re-running appends: new seeds continue after the last one used, in the episode
  form the dataset already has.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

from lcil.demos.records import reason_kind
from lcil.demos.rollout import DemoSettings
from lcil.parallel import processes
from recorders.blocks import WORKER_PRELOAD, SceneResult, complete_marker, record_block, record_block_afresh, scene_result, settings_dict
from recorders.layout import DatasetLayout, RecordError, display_path
from recorders.mcap_formats import DEFAULT_LOG_ENCODING, LOG_ENCODINGS, LogFormat
from recorders.mcap_log import log_path, read_log
from recorders.planning import ScenePlan, logged_seeds, partition, plan_scenes

MAX_ROUNDS = 8  # top-up rounds for failed sub-tasks before giving up


@dataclass(frozen=True)
class RecordRequest:
    out: Path
    episodes: int
    seed: int | None = None  # first scene seed; None continues after the last one used
    workers: int = 1
    settings: DemoSettings = field(default_factory=DemoSettings)
    repo_id: str | None = None
    vcodec: str | None = None
    log_images: str | None = None  # the logs' camera channel: "h264" (default, even sides) or "raw"
    log_encoding: str = DEFAULT_LOG_ENCODING  # the logs' messages: "ros2" (CDR) or "json"
    progress: bool = True
    argv: str = ""
    backend: str = "local"  # "local" (worker processes) or "ray"
    ray_address: str | None = None  # an existing Ray cluster; None starts a local Ray instance
    # "subtask" (one LeRobot episode per sub-task) or "command" (per whole command);
    # None: the existing dataset's form, else "subtask".
    episode_form: str | None = None
    # ``episodes`` counts what the dataset lacks (``lcil train``'s top-up): episodes
    # recovered from an interrupted run's logs count toward it, and none may be left to record.
    count_recovered: bool = False

    @property
    def log_format(self) -> LogFormat:
        return LogFormat(self.log_images, self.log_encoding)

    @property
    def dataset_repo_id(self) -> str:
        out = Path(self.out)
        return self.repo_id or f"{out.parent.name or 'lcil'}/{out.name}"


@dataclass
class RunSummary:
    scenes: dict[int, SceneResult] = field(default_factory=dict)  # by seed, this run
    recovered: int = 0  # episodes converted from an interrupted run's logs
    seconds: float = 0.0
    first_seed: int | None = None
    last_seed: int | None = None
    nodes: Counter = field(default_factory=Counter)  # episodes recorded per Ray node
    form: str = "subtask"  # the episode form recorded

    @property
    def episodes(self) -> int:
        return sum(r.episodes for r in self.scenes.values())

    @property
    def frames(self) -> int:
        return sum(r.frames for r in self.scenes.values())

    @property
    def failures(self) -> Counter:
        return Counter(reason_kind(f) for r in self.scenes.values() for f in r.failures)

    @property
    def failed_subtasks(self) -> int:
        return sum(len(r.failures) for r in self.scenes.values())

    def text(self, out: Path) -> str:
        """What ``lcil record`` prints when it is done."""
        form = self.form
        failed = self.failed_subtasks
        succeeded = sum(r.succeeded for r in self.scenes.values())
        attempted = succeeded + failed
        rate = succeeded / attempted if attempted else 1.0
        saved = sum(r.succeeded for r in self.scenes.values() if r.episodes)
        what = f"command episodes ({saved} sub-tasks, " if form == "command" else "episodes ("
        lines = [
            f"recorded {self.episodes} {what}{self.frames} frames) from {len(self.scenes)} scenes "
            f"(seeds {self.first_seed}..{self.last_seed}) into {out} in {self.seconds:.0f} s",
            f"expert sub-task success {rate:.4f}: {failed} failed and were not saved"
            + (" (nor the rest of their commands)" if failed and form == "command" else "")
            + ("" if not failed else " (" + ", ".join(f"{k}: {v}" for k, v in self.failures.items()) + ")"),
        ]
        if self.recovered:
            lines.append(f"recovered {self.recovered} episodes logged by an interrupted run")
        if self.nodes:
            lines.append("episodes per Ray node: " + ", ".join(f"{n}: {k}" for n, k in sorted(self.nodes.items())))
        return "\n".join(lines)


# -- the whole run -------------------------------------------------------------------------


def record(request: RecordRequest) -> RunSummary:
    """Record ``request.episodes`` more episodes into ``request.out``."""
    if request.episodes < 1:
        raise RecordError(f"--episodes must be at least 1; got {request.episodes}")
    if request.workers < 1:
        raise RecordError(f"--workers must be at least 1; got {request.workers}")
    if request.seed is not None and request.seed < 0:
        raise RecordError(f"--seed must be a non-negative integer; got {request.seed}")
    if request.backend not in ("local", "ray"):
        raise RecordError(f"--backend must be 'local' or 'ray'; got {request.backend!r}")
    if request.ray_address and request.backend != "ray":
        raise RecordError("--address needs --backend ray")
    settings = request.settings
    if request.backend == "local" and request.workers > 1:
        processes.start_worker_server(WORKER_PRELOAD)  # its imports run beside the checks below
    _check_codec(request.vcodec, settings, request.log_images)
    if request.log_encoding not in LOG_ENCODINGS:
        raise RecordError(f"--log-encoding must be one of {', '.join(LOG_ENCODINGS)}; got {request.log_encoding!r}")
    from recorders.lerobot_sink import EPISODE_FORMS

    if request.episode_form is not None and request.episode_form not in EPISODE_FORMS:
        raise RecordError(f"--episode must be one of {', '.join(EPISODE_FORMS)}; got {request.episode_form!r}")
    layout = DatasetLayout.at(request.out)
    layout.check_writable()
    summary = RunSummary()
    summary.form = request.episode_form or "subtask"
    started = time.time()
    with layout.lock():
        layout.recover_swap()
        request = replace(request, episode_form=_check_existing(layout, settings, request.episode_form))
        recovered_shards, recovered = _recover_logs(layout, request)
        summary.recovered = recovered
        summary.form = request.episode_form
        used = logged_seeds(layout)
        start = request.seed if request.seed is not None else (max(used) + 1 if used else 0)
        wanted = request.episodes - recovered if request.count_recovered else request.episodes
        plans = plan_scenes(start, wanted, settings, request.episode_form) if wanted > 0 else []
        clash = sorted(used & {p.seed for p in plans})
        if clash:
            raise RecordError(
                f"scene seeds {clash[0]}..{clash[-1]} are already recorded in {layout.root}; "
                f"omit --seed to continue after seed {max(used)}, or choose --seed {max(used) + 1} or above"
            )
        summary.first_seed = plans[0].seed if plans else None
        shards = _record_rounds(layout, request, plans, summary, wanted) if plans else []
        from recorders.merge import merge_and_swap

        runs = layout.runs()
        summary.seconds = time.time() - started
        this_run = _run_entry(request, summary)
        merge_and_swap(
            layout,
            recovered_shards + shards,
            request.dataset_repo_id,
            {"runs": [*runs, this_run], "root_hint": display_path(layout.root), "name": layout.root.name,
             "mcap_dir": str(layout.mcap_dir)},
        )
        layout.add_run(this_run)
        if layout.staging.exists():
            shutil.rmtree(layout.staging)
    summary.seconds = time.time() - started
    return summary


def _check_codec(vcodec: str | None, settings: DemoSettings, log_images: str | None = None) -> None:
    from recorders.lerobot_sink import choose_vcodec, encoder_config
    from recorders.mcap_video import VideoLogError, log_image_format

    try:
        encoder_config(choose_vcodec(vcodec, settings.camera.height, settings.camera.width))
    except ValueError as exc:
        raise RecordError(f"video codec: {exc}") from exc
    try:
        log_image_format(log_images, settings.camera.height, settings.camera.width)
    except VideoLogError as exc:
        raise RecordError(str(exc)) from exc


def _check_existing(layout: DatasetLayout, settings: DemoSettings, form: str | None) -> str:
    """The episode form to record in; refuses settings the dataset was not recorded with."""
    from recorders.lerobot_sink import DEFAULT_EPISODE_FORM, recorded_features
    from recorders.merge import check_compatible, check_form

    if not layout.is_dataset():
        return form or DEFAULT_EPISODE_FORM
    info = layout.info()
    form = check_form(info, form, layout.root)
    wanted = {"fps": settings.fps,
              "features": recorded_features(settings.camera.height, settings.camera.width, form, settings.cameras)}
    check_compatible(info, wanted, "this recording")
    return form


def _recover_logs(layout: DatasetLayout, request: RecordRequest) -> tuple[list[Path], int]:
    """Convert logs committed by an interrupted run into a shard; (shards, episodes)."""
    from recorders.convert import convert_logs
    from recorders.merge import dataset_seeds

    in_dataset = set(dataset_seeds(layout.root)) if layout.is_dataset() else set()
    orphans = sorted(s for s in logged_seeds(layout) if s not in in_dataset)
    if not orphans:
        return [], 0
    shard = layout.shard("recovered")
    episodes = convert_logs(
        [log_path(layout.mcap_dir, s) for s in orphans], shard, vcodec=request.vcodec, form=request.episode_form
    )
    if episodes and request.progress:
        print(f"recovered {episodes} episodes from {len(orphans)} logs of an interrupted run", file=sys.stderr)
    return [shard], episodes


def _record_rounds(layout, request, plans, summary, wanted: int) -> list[Path]:
    """Record the plan (``wanted`` episodes); re-plan scenes lost to dead workers and top
    up failed sub-tasks."""
    from tqdm import tqdm

    bar = tqdm(total=wanted, unit="ep", desc="recording", disable=not request.progress, file=sys.stderr)
    shards: list[tuple[int, Path]] = []
    pending, got, round_no = plans, 0, 0
    next_seed = plans[-1].seed + 1
    while pending:
        round_no += 1
        if round_no > MAX_ROUNDS:
            raise RecordError(
                f"only {got} of {wanted} episodes after {MAX_ROUNDS} rounds; "
                f"failures: {dict(summary.failures)}"
            )
        blocks = partition(pending, request.workers)
        outcomes = _run_blocks(layout, request, blocks, round_no, summary, bar)
        retry: list[ScenePlan] = []
        for block, shard in zip(blocks, outcomes):
            if shard is not None:
                shards.append((block[0].seed, shard))
                continue
            # The worker died: its committed logs become a shard, the rest is redone.
            done = [p for p in block if log_path(layout.mcap_dir, p.seed).exists()]
            todo = [p for p in block if not log_path(layout.mcap_dir, p.seed).exists()]
            if done:
                from recorders.convert import convert_logs

                salvage = layout.shard(f"salvage-{round_no}-{done[0].seed}")
                convert_logs(
                    [log_path(layout.mcap_dir, p.seed) for p in done], salvage, vcodec=request.vcodec,
                    form=request.episode_form,
                )
                shards.append((done[0].seed, salvage))
                for p in done:  # the worker may have died before reporting them
                    record = read_log(log_path(layout.mcap_dir, p.seed))[0]
                    summary.scenes[p.seed] = scene_result(record, request.episode_form)
            retry += todo
        got = summary.episodes
        missing = wanted - got - sum(p.planned for p in retry)
        extra = plan_scenes(next_seed, missing, request.settings, request.episode_form) if missing > 0 else []
        if extra:
            next_seed = extra[-1].seed + 1
        pending = retry + extra
    bar.close()
    summary.last_seed = next_seed - 1
    return [s for _, s in sorted(shards, key=lambda t: t[0])]


def _run_blocks(layout, request, blocks, round_no, summary, bar) -> list[Path | None]:
    """Record blocks (in parallel when there are several); a shard per finished block."""

    def on_event(event):
        if event[0] == "scene":
            _, seed, result = event
            summary.scenes[seed] = result
            bar.update(result.episodes)

    roots = [layout.shard(f"r{round_no}-{b[0].seed:07d}") for b in blocks]
    for r in roots:
        if r.exists():
            shutil.rmtree(r)
        r.parent.mkdir(parents=True, exist_ok=True)
    if request.backend == "ray":
        return _run_blocks_on_ray(request, blocks, roots, layout, summary, on_event)
    if len(blocks) == 1:
        record_block(
            blocks[0], request.settings, roots[0], layout.mcap_dir, request.vcodec, request.log_format,
            request.episode_form, on_event,
        )
        return roots
    jobs = [
        (b, request.settings, str(r), str(layout.mcap_dir), request.vcodec, request.log_format, request.episode_form)
        for b, r in zip(blocks, roots)
    ]
    errors = processes.run_jobs(record_block, jobs, on_event, WORKER_PRELOAD)
    if errors:
        raise RecordError("a recording worker failed:\n" + errors[0])
    return [r if complete_marker(r).exists() else None for r in roots]


def _run_blocks_on_ray(request, blocks, roots, layout, summary, on_event) -> list[Path | None]:
    from lcil.parallel import ray_cluster

    seen: set[int] = set()

    def on_node_event(node, event):
        if event[0] != "scene" or event[1] in seen:  # a retried block reports its scenes again
            return
        seen.add(event[1])
        summary.nodes[node] += event[2].episodes
        on_event(event)

    jobs = [
        (b, request.settings, str(r), str(layout.mcap_dir), request.vcodec, request.log_format, request.episode_form)
        for b, r in zip(blocks, roots)
    ]
    try:
        finished = ray_cluster.run_blocks(record_block_afresh, jobs, on_node_event, request.ray_address)
    except (ray_cluster.RayUnavailable, ray_cluster.TaskFailed) as exc:
        raise RecordError(str(exc)) from exc
    return [r if ok and complete_marker(r).exists() else None for r, ok in zip(roots, finished)]


def _run_entry(request: RecordRequest, summary: RunSummary) -> dict:
    return {
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
        "argv": request.argv,
        "episodes": summary.episodes,
        "recovered": summary.recovered,
        "frames": summary.frames,
        "scenes": len(summary.scenes),
        "seeds": [summary.first_seed, summary.last_seed],
        "failed_subtasks": summary.failed_subtasks,
        "failures": dict(summary.failures),
        "seconds": round(summary.seconds, 1),
        "workers": request.workers,
        "backend": request.backend,
        "episode_form": request.episode_form,
        "nodes": dict(summary.nodes),
        "settings": settings_dict(request.settings),
    }
