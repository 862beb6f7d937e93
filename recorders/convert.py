"""``lcil convert``: re-package MCAP command logs as a LeRobot dataset.

The logs hold every frame losslessly, so a converted dataset has the same
content as the one recorded directly (the same code writes both).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from recorders.layout import DatasetLayout, RecordError, display_path
from recorders.mcap_log import LogError, log_path, read_log


def _image_size(record, settings: dict) -> tuple[int, int]:
    for e in record.episodes:
        if e.images.ndim == 4 and e.images.shape[1]:
            return int(e.images.shape[1]), int(e.images.shape[2])
    cam = settings.get("camera", {})
    return int(cam.get("height", 240)), int(cam.get("width", 320))


def _views(settings: dict) -> tuple[str, ...]:
    return tuple(settings.get("cameras") or ())  # logs before the extra views have none


def convert_logs(
    paths: list[Path], shard_root: Path, vcodec: str | None = None, repo_id: str = "lcil/shard", form: str = "subtask"
) -> int:
    """Write the successful episodes of ``paths`` (in seed order) to a new dataset of
    episodes of ``form`` (sub-tasks, or whole commands with their annotations)."""
    from recorders.lerobot_sink import LeRobotSink

    records = []
    for p in paths:
        record, settings = read_log(p)
        records.append((record.seed, record, settings))
    records.sort(key=lambda r: r[0])
    if not records:
        raise RecordError("no logs to convert")
    seeds = [r[0] for r in records]
    if len(set(seeds)) != len(seeds):
        raise RecordError(f"more than one log for scene seed(s) {sorted({s for s in seeds if seeds.count(s) > 1})}")
    _, first, first_settings = records[0]
    size = _image_size(first, first_settings)
    views = _views(first_settings)
    for seed, record, settings in records:
        if record.fps != first.fps or _image_size(record, settings) != size:
            raise RecordError(
                f"log of scene {seed} was recorded at {record.fps} fps, {_image_size(record, settings)} pixels; "
                f"scene {first.seed} at {first.fps} fps, {size}: one dataset holds one setting"
            )
        if _views(settings) != views:
            raise RecordError(f"log of scene {seed} has the camera views {list(_views(settings)) or 'none'} beside the top one; "
                              f"scene {first.seed} {list(views) or 'none'}: one dataset holds one set of cameras")
    if shard_root.exists():
        shutil.rmtree(shard_root)
    shard_root.parent.mkdir(parents=True, exist_ok=True)
    sink = LeRobotSink(shard_root, repo_id, first.fps, size[0], size[1], vcodec, form, views)
    for _, record, _ in records:
        sink.add(record)
    sink.finalize()
    return sink.episodes


def convert(
    logs: list[Path], out: Path, repo_id: str | None = None, vcodec: str | None = None, form: str | None = None
) -> int:
    """Convert logs (files or folders of ``*.mcap``) into the dataset at ``out``.

    An existing dataset is extended, in its episode form; a seed it already holds is
    an error. ``form`` None: the existing dataset's, else sub-task episodes.
    """
    from recorders.lerobot_sink import DEFAULT_EPISODE_FORM, EPISODE_FORMS
    from recorders.merge import check_compatible, check_form, dataset_seeds, merge_and_swap

    if form is not None and form not in EPISODE_FORMS:
        raise RecordError(f"--episode must be one of {', '.join(EPISODE_FORMS)}; got {form!r}")

    paths: list[Path] = []
    for item in logs:
        item = Path(item)
        if item.is_dir():
            paths += sorted(item.glob("*.mcap"))
        elif item.is_file():
            paths.append(item)
        else:
            raise RecordError(f"no such log file or folder: {item}")
    if not paths:
        raise RecordError(f"no .mcap files in {', '.join(map(str, logs))}")
    settings, seeds = [], []
    for p in paths:  # read every log before touching anything
        try:
            record, setting = read_log(p)
        except LogError as exc:
            raise RecordError(str(exc)) from exc
        settings.append(setting)
        seeds.append(record.seed)
    layout = DatasetLayout.at(out)
    layout.check_writable()
    repo_id = repo_id or f"{layout.root.parent.name or 'lcil'}/{layout.root.name}"
    with layout.lock():
        layout.recover_swap()
        form = check_form(layout.info(), form, layout.root) if layout.is_dataset() else form or DEFAULT_EPISODE_FORM
        shard = layout.shard("converted")
        episodes = convert_logs(paths, shard, vcodec=vcodec, form=form)
        if layout.is_dataset():
            check_compatible(layout.info(), json.loads((shard / "meta" / "info.json").read_text()), "the logs")
            present = set(dataset_seeds(layout.root))
            clash = sorted(present & set(dataset_seeds(shard)))
            if clash:
                raise RecordError(f"{layout.root} already holds scene seeds {clash[:5]}{'...' if len(clash) > 5 else ''}")
        # The logs join the dataset's own log folder (as a recording's do), so the card
        # is true, the dataset travels with its logs, and a later lcil record into it
        # continues after their seeds instead of recording them again.
        for path, seed in zip(paths, seeds, strict=True):
            target = log_path(layout.mcap_dir, seed)
            if target.resolve() != path.resolve():
                tmp = target.with_name(f".{target.name}.tmp")
                shutil.copyfile(path, tmp)
                tmp.replace(target)
        this_run = {
            "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
            "argv": "lcil convert",
            "episodes": episodes,
            "episode_form": form,
            # The logs' recording settings (the card names their visual model).
            "settings": settings[0] if all(x == settings[0] for x in settings) else {
                "visual": ", ".join(sorted({x.get("visual", "unknown") for x in settings}))
            },
        }
        runs = layout.runs()
        merge_and_swap(
            layout,
            [shard],
            repo_id,
            {"runs": [*runs, this_run], "root_hint": display_path(layout.root), "name": layout.root.name,
             "mcap_dir": str(layout.mcap_dir)},
        )
        layout.add_run(this_run)
        if layout.staging.exists():
            shutil.rmtree(layout.staging)
    return episodes
