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
- Re-running appends: new seeds continue after the last one used.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import shutil
import sys
import time
import traceback
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

from lcil.objects import COLOR_NAMES
from recorders.layout import DatasetLayout, RecordError
from recorders.mcap_log import LOG_PATTERN, log_path, read_log, write_log
from recorders.rollout import RecordSettings, plan_scene

MAX_ROUNDS = 8  # top-up rounds for failed sub-tasks before giving up


@dataclass(frozen=True)
class RecordRequest:
    out: Path
    episodes: int
    seed: int | None = None  # first scene seed; None continues after the last one used
    workers: int = 1
    settings: RecordSettings = field(default_factory=RecordSettings)
    repo_id: str | None = None
    vcodec: str | None = None
    progress: bool = True
    argv: str = ""
    backend: str = "local"  # "local" (worker processes) or "ray"
    ray_address: str | None = None  # an existing Ray cluster; None starts a local Ray instance

    @property
    def dataset_repo_id(self) -> str:
        out = Path(self.out)
        return self.repo_id or f"{out.parent.name or 'lcil'}/{out.name}"


@dataclass(frozen=True)
class ScenePlan:
    seed: int
    planned: int  # sub-tasks this scene contributes if all succeed
    cap: int | None = None  # stop the command after this many sub-tasks


@dataclass(frozen=True)
class SceneResult:
    episodes: int  # successful sub-tasks saved
    frames: int
    failures: tuple[str, ...]  # why sub-tasks failed


@dataclass
class RunSummary:
    scenes: dict[int, SceneResult] = field(default_factory=dict)  # by seed, this run
    recovered: int = 0  # episodes converted from an interrupted run's logs
    seconds: float = 0.0
    first_seed: int | None = None
    last_seed: int | None = None
    nodes: Counter = field(default_factory=Counter)  # episodes recorded per Ray node

    @property
    def episodes(self) -> int:
        return sum(r.episodes for r in self.scenes.values())

    @property
    def frames(self) -> int:
        return sum(r.frames for r in self.scenes.values())

    @property
    def failures(self) -> Counter:
        return Counter(_reason_kind(f) for r in self.scenes.values() for f in r.failures)

    @property
    def failed_subtasks(self) -> int:
        return sum(len(r.failures) for r in self.scenes.values())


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


def plan_scenes(start: int, episodes: int, settings: RecordSettings) -> list[ScenePlan]:
    """Consecutive scenes from ``start`` whose sub-tasks add up to ``episodes``."""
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


# -- one block of scenes, in a worker process or in this one ----------------------------


def record_block(
    block: list[ScenePlan],
    settings: RecordSettings,
    shard_root: Path,
    log_dir: Path,
    vcodec: str,
    report,
) -> None:
    """Record the block's scenes in order into a new shard, committing a log per scene."""
    from recorders.lerobot_sink import LeRobotSink

    sink = LeRobotSink(shard_root, "lcil/shard", settings.fps, settings.camera.height, settings.camera.width, vcodec)
    from recorders.rollout import record_command

    for plan in block:
        record = record_command(plan.seed, settings, max_subtasks=plan.cap)
        write_log(record, log_path(log_dir, plan.seed), settings=settings_dict(settings))
        sink.add(record)
        report(("scene", plan.seed, scene_result(record)))
    sink.finalize()
    complete_marker(shard_root).write_text("")


def complete_marker(shard_root: Path) -> Path:
    """Beside the shard, not in it: a single shard becomes the dataset as it is."""
    return shard_root.with_name(shard_root.name + ".complete")


def scene_result(record) -> SceneResult:
    good = record.successful()
    return SceneResult(len(good), sum(e.length for e in good), tuple(e.failure or "" for e in record.failures()))


def settings_dict(settings: RecordSettings) -> dict:
    d = asdict(settings)
    d["scene"] = {k: list(v) if isinstance(v, tuple) else v for k, v in d["scene"].items()}
    return d


# What every recording worker imports, loaded once by the fork server. Importing
# LeRobot (and torch with it) costs each worker ~3.4 s of CPU; forked from a
# server that holds them, a worker starts at once. MuJoCo is imported too but no
# GL context is made before the fork: each worker creates its own.
WORKER_PRELOAD = ["recorders.record", "recorders.lerobot_sink", "lerobot.datasets.lerobot_dataset", "recorders.worker_server"]


def worker_context():
    """Recording workers come from a fork server that has preloaded their imports.

    The server is a fresh interpreter (not a fork of this one, which may hold
    threads and GL state), so forking from it is safe. Start it early with
    ``start_worker_server`` to overlap its imports with the recorder's own.
    """
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(WORKER_PRELOAD)
    return ctx


def start_worker_server() -> None:
    from multiprocessing import forkserver

    worker_context()
    forkserver.ensure_running()


def _worker_main(block, settings, shard_root, log_dir, vcodec, events, parent_pid) -> None:
    die_with_parent()
    server = os.getppid()  # the fork server: it exits when the recorder does

    def report(event):
        if os.getppid() != server or not _alive(parent_pid):  # the recorder was killed: stop, as a kill should
            os._exit(1)
        events.put(event)

    try:
        record_block(block, settings, Path(shard_root), Path(log_dir), vcodec, report)
        events.put(("done", str(shard_root)))
    except BaseException:  # report everything, including KeyboardInterrupt, then exit non-zero
        events.put(("error", traceback.format_exc()))
        sys.exit(1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def die_with_parent() -> None:
    """Ask Linux to kill this process when its parent dies (even by SIGKILL)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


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
        start_worker_server()  # its imports run beside the checks below
    _check_codec(request.vcodec, settings)
    layout = DatasetLayout.at(request.out)
    layout.check_writable()
    summary = RunSummary()
    started = time.time()
    with layout.lock():
        layout.recover_swap()
        _check_existing(layout, settings)
        recovered_shards, recovered = _recover_logs(layout, request)
        summary.recovered = recovered
        used = logged_seeds(layout)
        start = request.seed if request.seed is not None else (max(used) + 1 if used else 0)
        plans = plan_scenes(start, request.episodes, settings)
        clash = sorted(used & {p.seed for p in plans})
        if clash:
            raise RecordError(
                f"scene seeds {clash[0]}..{clash[-1]} are already recorded in {layout.root}; "
                f"omit --seed to continue after seed {max(used)}, or choose --seed {max(used) + 1} or above"
            )
        summary.first_seed = plans[0].seed
        shards = _record_rounds(layout, request, plans, summary)
        from recorders.merge import merge_and_swap

        runs = _read_runs(layout)
        summary.seconds = time.time() - started
        this_run = _run_entry(request, summary)
        merge_and_swap(
            layout,
            recovered_shards + shards,
            request.dataset_repo_id,
            {"runs": [*runs, this_run], "root_hint": _display_path(layout.root), "name": layout.root.name},
        )
        with open(layout.runs_file, "a") as f:
            f.write(json.dumps(this_run) + "\n")
        if layout.staging.exists():
            shutil.rmtree(layout.staging)
    summary.seconds = time.time() - started
    return summary


def _check_codec(vcodec: str | None, settings: RecordSettings) -> None:
    from recorders.lerobot_sink import choose_vcodec, encoder_config

    try:
        encoder_config(choose_vcodec(vcodec, settings.camera.height, settings.camera.width))
    except ValueError as exc:
        raise RecordError(f"video codec: {exc}") from exc


def _check_existing(layout: DatasetLayout, settings: RecordSettings) -> None:
    if not layout.is_dataset():
        return
    from recorders.lerobot_sink import dataset_features
    from recorders.merge import check_compatible

    wanted = {"fps": settings.fps, "features": dataset_features(settings.camera.height, settings.camera.width)}
    check_compatible(layout.info(), wanted, "this recording")


def _recover_logs(layout: DatasetLayout, request: RecordRequest) -> tuple[list[Path], int]:
    """Convert logs committed by an interrupted run into a shard; (shards, episodes)."""
    from recorders.convert import convert_logs
    from recorders.merge import dataset_seeds

    in_dataset = set(dataset_seeds(layout.root)) if layout.is_dataset() else set()
    orphans = sorted(s for s in logged_seeds(layout) if s not in in_dataset)
    if not orphans:
        return [], 0
    shard = layout.shard("recovered")
    episodes = convert_logs([log_path(layout.mcap_dir, s) for s in orphans], shard, vcodec=request.vcodec)
    if episodes and request.progress:
        print(f"recovered {episodes} episodes from {len(orphans)} logs of an interrupted run", file=sys.stderr)
    return [shard], episodes


def _record_rounds(layout, request, plans, summary) -> list[Path]:
    """Record the plan; re-plan scenes lost to dead workers and top up failed sub-tasks."""
    from tqdm import tqdm

    bar = tqdm(total=request.episodes, unit="ep", desc="recording", disable=not request.progress, file=sys.stderr)
    shards: list[tuple[int, Path]] = []
    pending, got, round_no = plans, 0, 0
    next_seed = plans[-1].seed + 1
    while pending:
        round_no += 1
        if round_no > MAX_ROUNDS:
            raise RecordError(
                f"only {got} of {request.episodes} episodes after {MAX_ROUNDS} rounds; "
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
                convert_logs([log_path(layout.mcap_dir, p.seed) for p in done], salvage, vcodec=request.vcodec)
                shards.append((done[0].seed, salvage))
                for p in done:  # the worker may have died before reporting them
                    summary.scenes[p.seed] = scene_result(read_log(log_path(layout.mcap_dir, p.seed))[0])
            retry += todo
        got = summary.episodes
        missing = request.episodes - got - sum(p.planned for p in retry)
        extra = plan_scenes(next_seed, missing, request.settings) if missing > 0 else []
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
        from recorders import ray_backend

        try:
            finished, per_node = ray_backend.run_blocks(
                blocks, roots, request.settings, layout.mcap_dir, request.vcodec, on_event, request.ray_address
            )
        except (ray_backend.RayUnavailable, ray_backend.TaskFailed) as exc:
            raise RecordError(str(exc)) from exc
        summary.nodes.update(per_node)
        return [r if ok and complete_marker(r).exists() else None for r, ok in zip(roots, finished)]
    if len(blocks) == 1:
        record_block(blocks[0], request.settings, roots[0], layout.mcap_dir, request.vcodec, on_event)
        return roots
    ctx = worker_context()
    events = ctx.Queue()
    procs = [
        ctx.Process(
            target=_worker_main,
            args=(b, request.settings, str(r), str(layout.mcap_dir), request.vcodec, events, os.getpid()),
            daemon=False,
        )
        for b, r in zip(blocks, roots)
    ]
    for p in procs:
        p.start()
    errors = []
    try:
        while any(p.is_alive() for p in procs) or not events.empty():
            try:
                event = events.get(timeout=0.5)
            except queue.Empty:
                continue
            if event[0] == "error":
                errors.append(event[1])
            elif event[0] != "done":
                on_event(event)
    except BaseException:
        for p in procs:
            p.kill()
        raise
    for p in procs:
        p.join()
    if errors:
        raise RecordError("a recording worker failed:\n" + errors[0])
    return [r if complete_marker(r).exists() else None for r in roots]


def _reason_kind(failure: str | None) -> str:
    """Group failure messages by their cause, without object-specific details."""
    text = failure or "unknown"
    head = text.split(" (")[0]
    for colour in COLOR_NAMES:
        head = head.replace(f"{colour} ", "")
    return head


def _read_runs(layout: DatasetLayout) -> list[dict]:
    if not layout.runs_file.exists():
        return []
    return [json.loads(line) for line in layout.runs_file.read_text().splitlines() if line.strip()]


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
        "nodes": dict(summary.nodes),
        "settings": settings_dict(request.settings),
    }


def _display_path(path: Path) -> str:
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)

