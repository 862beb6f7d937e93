"""Combine shards into the dataset with LeRobot's own aggregation, then swap it in."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq

from recorders.calibration import write_calibration
from recorders.card import write_card
from recorders.layout import DatasetLayout, RecordError
from recorders.lerobot_sink import EPISODE_FORMS, comparable_features, episode_form
from recorders.world_meta import episode_worlds, write_worlds


def dataset_seeds(root: Path) -> list[int]:
    """Scene seeds present in a dataset, in episode order, one entry per episode."""
    seeds: list[int] = []
    for path in sorted((Path(root) / "data").glob("chunk-*/file-*.parquet")):
        table = pq.read_table(path, columns=["lcil.scene_seed", "episode_index"])
        ep = table.column("episode_index").to_numpy()
        sd = table.column("lcil.scene_seed").to_numpy()
        keep = [0] + [i for i in range(1, len(ep)) if ep[i] != ep[i - 1]]
        seeds += [int(sd[i]) for i in keep] if len(ep) else []
    return seeds


def _total_episodes(root: Path) -> int:
    return int(json.loads((Path(root) / "meta" / "info.json").read_text())["total_episodes"])


FORM_WORDS = {"subtask": "sub-task episodes", "command": "command episodes"}


def check_form(info: dict, wanted: str | None, root: Path) -> str:
    """The dataset's episode form; a RecordError if ``wanted`` (when given) is another."""
    have = episode_form(info["features"])
    if wanted is not None and wanted not in EPISODE_FORMS:
        raise RecordError(f"--episode must be one of {', '.join(EPISODE_FORMS)}; got {wanted!r}")
    if wanted is not None and wanted != have:
        raise RecordError(
            f"{root} holds {FORM_WORDS[have]} (--episode {have}); one dataset holds one form: "
            f"record {FORM_WORDS[wanted]} into another --out, or omit --episode to add {FORM_WORDS[have]}"
        )
    return have


def check_compatible(reference: dict, other: dict, what: str) -> None:
    """Raise a RecordError naming the first difference in features or fps."""
    if reference.get("fps") != other.get("fps"):
        raise RecordError(f"{what} was recorded at {other.get('fps')} fps, the dataset at {reference.get('fps')} fps")
    a, b = comparable_features(reference["features"]), comparable_features(other["features"])
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            raise RecordError(
                f"{what} has other features than the dataset: {key!r} is {b.get(key)} there, "
                f"{a.get(key)} in the dataset (record into another --out, or with the dataset's settings)"
            )


def merge_and_swap(layout: DatasetLayout, shard_roots: list[Path], repo_id: str, card_context: dict) -> None:
    """Make the dataset = existing dataset + shards (in this order), atomically."""
    from lerobot.datasets.aggregate import aggregate_datasets

    from recorders.lerobot_sink import VIDEO_FILE_MB, quiet_video_logs

    quiet_video_logs()

    shard_roots = [r for r in shard_roots if _total_episodes(r) > 0]
    sources = ([layout.root] if layout.is_dataset() else []) + shard_roots
    if not shard_roots:
        return
    merged = layout.staging / "merged"
    if merged.exists():
        shutil.rmtree(merged)
    worlds = [w for source in sources for w in episode_worlds(source)]  # side files LeRobot's aggregation does not copy
    if len(sources) == 1:
        shutil.move(sources[0], merged)  # a single new shard is the dataset already
    else:
        aggregate_datasets(
            repo_ids=[repo_id] * len(sources),
            aggr_repo_id=repo_id,
            roots=sources,
            aggr_root=merged,
            video_files_size_in_mb=VIDEO_FILE_MB,  # the shards' size: files are copied, not remuxed into ever larger ones
        )
    write_worlds(merged, worlds)
    write_calibration(merged)
    write_card(merged, repo_id, card_context)
    make_shareable(merged)
    layout.swap_in(merged)


def make_shareable(root: Path) -> None:
    """Files 0644, folders 0755: readable by the group and others on a shared machine.

    LeRobot writes the videos it concatenates through temporary files, which are
    created 0600; every dataset lcil writes (recorded, merged, converted, appended)
    passes through here before it is swapped in.
    """
    root = Path(root)
    root.chmod(0o755)
    for path in root.rglob("*"):
        path.chmod(0o755 if path.is_dir() else 0o644)
