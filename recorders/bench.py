"""``lcil bench record``: how close recording gets to the simulator's own limit.

Both measurements run the same scene seeds with the same number of worker
processes. The sim-only limit does physics, inverse kinematics and rendering
and throws the frames away; full recording also writes the MCAP logs, encodes
the video, writes the LeRobot shards and merges them.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from lcil.demos.records import reason_kind
from lcil.demos.rollout import DemoSettings, record_command
from lcil.parallel.processes import imap_unordered
from recorders.mcap_formats import DEFAULT_LOG_ENCODING
from recorders.planning import partition, plan_scenes
from recorders.record import RecordRequest, record

BENCH_FIRST_SEED = 1_000_000  # away from the default dataset's seeds; any seeds would do


@dataclass
class RecordBenchmark:
    episodes: int
    frames: int
    workers: int
    image: str
    sim_seconds: float
    record_seconds: float
    machine: str

    @property
    def sim_episodes_per_s(self) -> float:
        return self.episodes / self.sim_seconds

    @property
    def record_episodes_per_s(self) -> float:
        return self.episodes / self.record_seconds

    @property
    def ratio(self) -> float:
        return self.sim_seconds / self.record_seconds

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(
            sim_episodes_per_s=self.sim_episodes_per_s,
            sim_frames_per_s=self.frames / self.sim_seconds,
            record_episodes_per_s=self.record_episodes_per_s,
            record_frames_per_s=self.frames / self.record_seconds,
            ratio=self.ratio,
        )
        return d

    def markdown(self) -> str:
        d = self.as_dict()
        return "\n".join(
            [
                f"| mode | episodes/s | frames/s | seconds ({self.episodes} episodes, {self.frames} frames, "
                f"{self.workers} workers, {self.image}) |",
                "|---|---|---|---|",
                f"| sim only (physics + IK + render) | {d['sim_episodes_per_s']:.2f} | {d['sim_frames_per_s']:.0f} | {self.sim_seconds:.1f} |",
                f"| full recording (+ MCAP, video, LeRobot, merge) | {d['record_episodes_per_s']:.2f} | "
                f"{d['record_frames_per_s']:.0f} | {self.record_seconds:.1f} |",
                f"| ratio | {self.ratio:.2f} | | |",
            ]
        )


def _simulate_block(args) -> tuple[int, int]:
    block, settings = args
    episodes = frames = 0
    for plan in block:
        rec = record_command(plan.seed, settings, max_subtasks=plan.cap)
        good = rec.successful()
        episodes += len(good)
        frames += sum(e.length for e in good)
    return episodes, frames


def bench_record(
    episodes: int = 100,
    workers: int = 2,
    settings: DemoSettings | None = None,
    json_out: str | None = None,
    log_encoding: str = DEFAULT_LOG_ENCODING,
) -> RecordBenchmark:
    settings = settings or DemoSettings()
    plans = plan_scenes(BENCH_FIRST_SEED, episodes, settings)
    blocks = partition(plans, workers)

    t0 = time.perf_counter()
    if len(blocks) == 1:
        results = [_simulate_block((blocks[0], settings))]
    else:
        results = list(imap_unordered(_simulate_block, [(b, settings) for b in blocks], len(blocks)))
    sim_seconds = time.perf_counter() - t0
    sim_episodes = sum(r[0] for r in results)
    frames = sum(r[1] for r in results)

    with tempfile.TemporaryDirectory(prefix="lcil-bench-") as tmp:
        t0 = time.perf_counter()
        summary = record(
            RecordRequest(
                out=Path(tmp) / "bench" / "record",
                episodes=episodes,
                seed=BENCH_FIRST_SEED,
                workers=workers,
                settings=settings,
                log_encoding=log_encoding,
                progress=False,
            )
        )
        record_seconds = time.perf_counter() - t0
    if summary.episodes != sim_episodes:
        # Both runs simulate the same seeds; they can differ only if the expert failed
        # somewhere and recording topped up with extra scenes.
        print(f"note: sim-only run kept {sim_episodes} episodes, recording {summary.episodes}")
    result = RecordBenchmark(
        episodes=summary.episodes,
        frames=frames,
        workers=len(blocks),
        image=f"{settings.camera.height}x{settings.camera.width}",
        sim_seconds=sim_seconds,
        record_seconds=record_seconds,
        machine=f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.system()}",
    )
    if json_out:
        Path(json_out).write_text(json.dumps(result.as_dict(), indent=2))
    return result


# -- expert success over many scenes ---------------------------------------------------------


@dataclass
class ExpertBenchmark:
    scenes: int
    subtasks: int
    succeeded: int
    by_action: dict
    failures: dict
    seconds: float

    @property
    def success_rate(self) -> float:
        return self.succeeded / self.subtasks if self.subtasks else float("nan")

    def markdown(self) -> str:
        rows = [
            "| scenes | sub-tasks | succeeded | success rate | pick | place | seconds |",
            "|---|---|---|---|---|---|---|",
            f"| {self.scenes} | {self.subtasks} | {self.succeeded} | {self.success_rate:.4f} | "
            f"{self.by_action['pick'][0]}/{self.by_action['pick'][1]} | "
            f"{self.by_action['place'][0]}/{self.by_action['place'][1]} | {self.seconds:.0f} |",
        ]
        if self.failures:
            rows += ["", "Failures: " + ", ".join(f"{k}: {v}" for k, v in self.failures.items())]
        return "\n".join(rows)


def _expert_block(args) -> list[tuple[int, list[tuple[str, bool, str | None]]]]:
    seeds, settings = args
    out = []
    for seed in seeds:
        rec = record_command(seed, settings, images=False)  # the physics is the point
        out.append((seed, [(e.action, e.success, e.failure) for e in rec.episodes]))
    return out


def bench_expert(scenes: int = 500, workers: int = 2, first_seed: int = 0, settings: DemoSettings | None = None):
    """Run the expert through ``scenes`` whole commands, without rendering (physics is the point).

    A command stops at its first failed sub-task, so the sub-tasks after it are not
    attempted and not counted.
    """
    from collections import Counter

    from lcil.sim.table_top import CameraConfig

    base = settings or DemoSettings()
    settings = DemoSettings(scene=base.scene, camera=CameraConfig(16, 16), fps=base.fps, split=base.split, labels=base.labels)
    seeds = list(range(first_seed, first_seed + scenes))
    chunks = [seeds[i::workers] for i in range(workers)]
    t0 = time.perf_counter()
    if workers == 1:
        results = [_expert_block((seeds, settings))]
    else:
        results = list(imap_unordered(_expert_block, [(c, settings) for c in chunks], workers))
    seconds = time.perf_counter() - t0
    outcomes = [o for block in results for _, eps in block for o in eps]
    by_action = {a: [sum(1 for x, ok, _ in outcomes if x == a and ok), sum(1 for x, _, _ in outcomes if x == a)] for a in ("pick", "place")}
    failures = Counter(reason_kind(f) for _, ok, f in outcomes if not ok)
    return ExpertBenchmark(
        scenes=scenes,
        subtasks=len(outcomes),
        succeeded=sum(1 for _, ok, _ in outcomes if ok),
        by_action=by_action,
        failures=dict(failures),
        seconds=seconds,
    )


# -- scale-out: Ray against local worker processes ------------------------------------------------


def bench_ray(episodes: int = 60, settings: DemoSettings | None = None) -> list[dict]:
    """Episodes/s recording the same seeds: worker processes, Ray with one local node
    (2 CPUs), Ray with a two-node cluster on this machine (1 CPU each)."""
    import ray
    from ray.cluster_utils import Cluster

    settings = settings or DemoSettings()
    rows = []

    def timed(name: str, **kwargs):
        with tempfile.TemporaryDirectory(prefix="lcil-bench-ray-") as tmp:
            t0 = time.perf_counter()
            summary = record(
                RecordRequest(out=Path(tmp) / "b" / "r", episodes=episodes, seed=BENCH_FIRST_SEED, workers=2, settings=settings, progress=False, **kwargs)
            )
            seconds = time.perf_counter() - t0
        rows.append({"backend": name, "episodes": summary.episodes, "seconds": round(seconds, 1), "episodes_per_s": summary.episodes / seconds, "nodes": dict(summary.nodes)})

    timed("local processes (2 workers)")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    timed("ray, 1 local node (2 CPUs)", backend="ray")
    ray.shutdown()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        timed("ray, 2-node cluster (1 CPU each)", backend="ray", ray_address=cluster.address)
    finally:
        ray.shutdown()
        cluster.shutdown()
    return rows


def ray_markdown(rows: list[dict]) -> str:
    lines = ["| backend | episodes | seconds | episodes/s | episodes per node |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['backend']} | {r['episodes']} | {r['seconds']} | {r['episodes_per_s']:.2f} | {r['nodes'] or '-'} |")
    return "\n".join(lines)
