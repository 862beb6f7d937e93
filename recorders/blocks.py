"""One block of scene seeds recorded into its own shard: the unit of parallel recording.

A block runs in this process, in a local worker process or as a Ray task
(:mod:`lcil.parallel`); either way it commits an MCAP log per scene (atomic
rename) before adding the scene to its shard, and marks the shard complete only
at the end, so a block that dies leaves committed logs to salvage and no shard
that looks whole.
"""

from __future__ import annotations

import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

from lcil.demos.records import CommandRecord
from lcil.demos.rollout import DemoSettings, record_command
from recorders.mcap_formats import LogFormat
from recorders.mcap_log import log_path, write_log
from recorders.planning import ScenePlan

# What every recording worker imports, loaded once by the fork server. MuJoCo is
# imported too but no GL context is made before the fork: each worker creates its own.
WORKER_PRELOAD = ["recorders.blocks", "recorders.lerobot_sink", "lerobot.datasets.lerobot_dataset"]


@dataclass(frozen=True)
class SceneResult:
    episodes: int  # episodes saved: successful sub-tasks, or 1 for a whole command
    frames: int
    failures: tuple[str, ...]  # why sub-tasks failed
    succeeded: int = 0  # sub-tasks the expert carried out (saved or, in a command cut short, not)


def record_block(
    block: list[ScenePlan],
    settings: DemoSettings,
    shard_root: Path,
    log_dir: Path,
    vcodec: str,
    log_format: LogFormat,
    form: str,
    report,
) -> None:
    """Record the block's scenes in order into a new shard of episodes of ``form``,
    committing a log per scene."""
    from recorders.lerobot_sink import LeRobotSink

    shard_root, log_dir = Path(shard_root), Path(log_dir)
    sink = LeRobotSink(shard_root, "lcil/shard", settings.fps, settings.camera.height, settings.camera.width, vcodec, form,
                       settings.cameras)
    for plan in block:
        record = record_command(plan.seed, settings, max_subtasks=plan.cap)
        write_log(
            record, log_path(log_dir, plan.seed), settings=settings_dict(settings), images=log_format.images, encoding=log_format.encoding
        )
        sink.add(record)
        report(("scene", plan.seed, scene_result(record, form)))
    sink.finalize()
    complete_marker(shard_root).write_text("")


def record_block_afresh(block, settings, shard_root, log_dir, vcodec, log_format, form, report) -> None:
    """:func:`record_block` from an empty shard: a retried block (its worker or node
    died) starts over and rewrites its logs, so no seed lands twice."""
    shard_root = Path(shard_root)
    complete_marker(shard_root).unlink(missing_ok=True)
    if shard_root.exists():
        shutil.rmtree(shard_root)
    record_block(block, settings, shard_root, log_dir, vcodec, log_format, form, report)


def complete_marker(shard_root: Path) -> Path:
    """Beside the shard, not in it: a single shard becomes the dataset as it is."""
    shard_root = Path(shard_root)
    return shard_root.with_name(shard_root.name + ".complete")


def scene_result(record: CommandRecord, form: str = "subtask") -> SceneResult:
    """What the scene added to a dataset of ``form``: its successful sub-tasks, or its
    whole command where every sub-task succeeded."""
    failures = tuple(e.failure or "" for e in record.failures())
    good = record.successful()
    if form == "command":
        frames = sum(e.length for e in record.episodes)
        return SceneResult(1, frames, failures, len(good)) if record.complete() else SceneResult(0, 0, failures, len(good))
    return SceneResult(len(good), sum(e.length for e in good), failures, len(good))


def settings_dict(settings: DemoSettings) -> dict:
    d = asdict(settings)
    d["scene"] = {k: list(v) if isinstance(v, tuple) else v for k, v in d["scene"].items()}
    return d
