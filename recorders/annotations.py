"""A command episode's language annotations, in LeRobot's own schema, written by LeRobot's writer.

A command episode carries ``language_persistent`` rows (``lerobot.datasets.language``):

- ``task_aug`` (role user) at t = 0: the command and the generator's other wordings
  of it, each expanding to the same sub-tasks (LeRobot's renderer rotates ``${task}``
  through them);
- ``plan`` (role assistant) at t = 0: the ordered sub-task texts, numbered as
  LeRobot's annotation pipeline numbers them;
- ``subtask`` (role assistant), one per sub-task, at the timestamp of its first frame.

The expert knows where each sub-task begins, so the times are exact, where
``lerobot-annotate`` has a vision-language model guess them. ``language_events``
stays empty (no interjections or speech).

The rows are staged the way ``lerobot-annotate`` stages its own and written by its
``LanguageColumnsWriter``, which rewrites whole data files and gives episodes it was
not handed empty lists; ``meta/info.json`` then declares both columns, as the
annotation pipeline's executor does. The per-frame ``lcil.subtask`` /
``lcil.subtask_start`` columns come from the same sub-task list
(:func:`subtask_spans`), so both tell one story.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

from lcil.demos.records import CommandRecord

# The staging module name LeRobot's plan/subtask rows are filed under.
STAGING_MODULE = "plan"


def subtask_spans(record: CommandRecord) -> list[tuple[int, int, str]]:
    """(first frame, frame count, text) of each sub-task of a command episode, in order."""
    spans, start = [], 0
    for ep in record.episodes:
        spans.append((start, ep.length, ep.task))
        start += ep.length
    return spans


def plan_text(texts: Sequence[str]) -> str:
    """The plan as LeRobot's annotation pipeline writes one: "1. ...\\n2. ..."."""
    return "\n".join(f"{i}. {t.strip()}" for i, t in enumerate(texts, start=1))


def command_rows(record: CommandRecord, frame_timestamps: Sequence[float]) -> list[dict]:
    """The ``language_persistent`` rows of one command episode.

    ``frame_timestamps`` are the episode's frame times as the dataset holds them, so
    every row's time is one of its frames' (no float drift against ``timestamp``).
    """
    spans = subtask_spans(record)
    frames = sum(n for _, n, _ in spans)
    if len(frame_timestamps) != frames:
        raise ValueError(f"scene {record.seed}: {len(frame_timestamps)} frames in the dataset, {frames} in the record")
    t0 = float(frame_timestamps[0])
    rows = []
    seen: set[str] = set()
    for text in (record.command, *record.paraphrases):
        if text.strip() and text.strip() not in seen:
            seen.add(text.strip())
            rows.append({"role": "user", "content": text.strip(), "style": "task_aug", "timestamp": t0, "tool_calls": None})
    rows.append({"role": "assistant", "content": plan_text([t for _, _, t in spans]), "style": "plan", "timestamp": t0, "tool_calls": None})
    for start, _, text in spans:
        rows.append(
            {"role": "assistant", "content": text, "style": "subtask", "timestamp": float(frame_timestamps[start]), "tool_calls": None}
        )
    return rows


def write_language_columns(root: Path, records: dict[int, CommandRecord]) -> None:
    """Add both language columns to every data file of the dataset at ``root``.

    ``records`` maps episode index -> the command it holds; an episode not in it gets
    empty lists (as LeRobot's writer gives every episode it is not handed).
    """
    from lerobot.annotations.steerable_pipeline.reader import iter_episodes
    from lerobot.annotations.steerable_pipeline.staging import EpisodeStaging
    from lerobot.annotations.steerable_pipeline.writer import LanguageColumnsWriter

    root = Path(root)
    staging = root / ".lcil_annotations"
    if staging.exists():
        shutil.rmtree(staging)
    episodes = list(iter_episodes(root))
    for ep in episodes:
        if ep.episode_index in records:
            rows = command_rows(records[ep.episode_index], ep.frame_timestamps)
            EpisodeStaging(staging, ep.episode_index).write(STAGING_MODULE, rows)
    # lcil's own columns are named lcil.*: nothing named ``subtask_index`` to drop.
    LanguageColumnsWriter(drop_existing_subtask_index=False).write_all(episodes, staging, root)
    shutil.rmtree(staging, ignore_errors=True)
    declare_language_features(root)


def declare_language_features(root: Path) -> None:
    """Declare the two language columns in ``meta/info.json`` (additive, idempotent), as
    LeRobot's annotation executor does after its writer ran."""
    from lerobot.datasets.io_utils import load_info, write_info
    from lerobot.datasets.language import language_feature_info

    info = load_info(Path(root))
    features = {**info.features, **language_feature_info()}
    if features != info.features:
        info.features = features
        write_info(info, Path(root))


def persistent_rows(root: Path) -> dict[int, list[dict]]:
    """Each episode's ``language_persistent`` rows, read back from the data files."""
    import pyarrow.parquet as pq
    from lerobot.datasets.language import LANGUAGE_PERSISTENT

    out: dict[int, list[dict]] = {}
    for path in sorted((Path(root) / "data").glob("*/*.parquet")):
        table = pq.read_table(path, columns=["episode_index", LANGUAGE_PERSISTENT])
        for ep, rows in zip(table.column("episode_index").to_pylist(), table.column(LANGUAGE_PERSISTENT).to_pylist()):
            out.setdefault(int(ep), rows)
    return out
