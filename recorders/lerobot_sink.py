"""Write expert demonstrations into a LeRobot v3.0 dataset, and describe its features.

Two episode forms (``EPISODE_FORMS``):

- ``subtask``: one sub-task is one LeRobot episode; per-frame ``task`` is the
  sub-task instruction.
- ``command``: one whole command is one LeRobot episode; ``task`` is the command,
  the active sub-task's text and start time are per-frame columns
  (``lcil.subtask``, ``lcil.subtask_start``), and LeRobot's ``language_persistent``
  column holds the plan and each sub-task's exact start (:mod:`recorders.annotations`).

In both, the ``lcil.*`` columns keep what a whole command needs to be reassembled
(scene seed, sub-task index and count, the command text) and the labels the lcil
policy trains on (target slot, phase targets), per sub-task. They sit outside
``observation.*`` / ``action`` on purpose: stock policies (ACT, Diffusion) treat
every ``observation.*`` key as an input, and these are labels.
"""

from __future__ import annotations

import json
import logging
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from lcil.demos.records import CommandRecord, EpisodeRecord
from lcil.scene.object_table import FEATURE_NAMES, SLOTS
from lcil.scene import robot
from lcil.scene.robot import ACTION_NAMES, ROBOT_TYPE, STATE_NAMES

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1: errors only, not its banner per episode

IMAGE_KEY = "observation.images.top"


def view_key(view: str) -> str:
    """The video feature of an extra camera (``lcil record --cameras``)."""
    return f"observation.images.{view}"


SUBTASK_FORM, COMMAND_FORM = "subtask", "command"
EPISODE_FORMS = (SUBTASK_FORM, COMMAND_FORM)
DEFAULT_EPISODE_FORM = SUBTASK_FORM
# Columns only command episodes have (a sub-task episode is one sub-task: its `task`
# and its first frame say the same).
SUBTASK_TEXT = "lcil.subtask"
SUBTASK_START = "lcil.subtask_start"

# What each column means, for the dataset card. Keys in dataset order.
FEATURE_DOCS = {
    "observation.state": "The Panda's 7 joint angles (rad) and the Panda hand's width between the fingers (m, 0-0.08).",
    "action": (
        "Absolute joint position targets (rad, within the joint limits) and the hand's width target (m, 0-0.08) "
        "for the next control step (10 Hz; the simulator ramps the targets across its 2 ms steps)."
    ),
    IMAGE_KEY: "Top-down RGB camera over the table (image up = away from the robot).",
    "observation.images.wrist": (
        "RGB camera on the Panda hand, 7 cm off its axis, looking along the fingers (recorded with --cameras wrist)."
    ),
    "observation.images.front": (
        "RGB camera beyond the table's far edge looking back at the robot (recorded with --cameras front)."
    ),
    "observation.environment_state": (
        "Object table F: 10 zero-padded slots of [class, x1, y1, x2, y2, px, py, size, turns, turn], boxes and points normalised "
        "to the image of the top camera at its nominal pose (x right, y down; a world that moves the camera has "
        "its view taken there, so a slot means the same place on the table in every world); (px, py) is the action point: a cup's centre, a bin's next free slot. Class = 1 + 6 * type + colour, type 0 cup / 1 bin / 2 block / 3 cylinder (the last two on the "
        "shapes axis), colours red, orange, yellow, green, blue, purple; 0 = empty slot. size: 0 small, 1 large. turns: 1 for a "
        "block, whose grasp turns with it; turn: how far the wrist turns from its natural yaw to close across it, "
        "turn / pi + 1/2 (0 and 1 are the same grasp); both 0 for round objects and bins. Bins and the graspables outside bins (a cup put away is "
        "part of its bin), from simulator ground truth at the start of the sub-task's pick (constant "
        "within an episode), slots sorted by class then position."
    ),
    "lcil.target_slot": "Slot of the object this sub-task acts on (the cup picked, the bin placed into).",
    "lcil.target_mask": "1 for every slot whose object fits the instruction ('the cup' can mean several).",
    "lcil.phase": "Phase target phi* = t / (T - 1) of this frame within its sub-task.",
    "lcil.phase_step": "Phase progression target dphi* = 1 / (T - 1).",
    "lcil.start_state": "observation.state at the sub-task's first frame (the thesis initialises its robot GRU with it).",
    "lcil.scene_seed": "Seed of the scene (and command) this episode comes from.",
    "lcil.subtask_index": "Position of this sub-task in its command's sub-task list.",
    "lcil.subtask_count": "Number of sub-tasks the command expands to.",
    "lcil.command": "The high-level command the sub-task belongs to.",
    "lcil.canonical_task": "Canonical wording of the sub-task instruction (the `task` may be a paraphrase).",
    SUBTASK_TEXT: "Command episodes: the active sub-task's instruction (what `task` is in a sub-task episode).",
    SUBTASK_START: "Command episodes: timestamp (s) of the active sub-task's first frame, as in its `subtask` annotation.",
    "language_persistent": (
        "Command episodes: LeRobot's language rows (lerobot.datasets.language), the same list on every frame: "
        "`task_aug` (the command and other wordings of it, same sub-tasks) and `plan` at t = 0, one `subtask` "
        "row per sub-task at its first frame's timestamp."
    ),
    "language_events": "Command episodes: LeRobot's per-frame language events; empty (no interjections or speech).",
}


def _robot_values(meaning: str) -> dict:
    """What a robot vector means, beside its names: units and the datasheet's range per value."""
    return {
        "meaning": meaning,
        "units": ["rad"] * len(robot.JOINTS) + ["m"],
        "lower": [*map(float, robot.JOINT_LOWER), 0.0],
        "upper": [*map(float, robot.JOINT_UPPER), float(robot.MAX_OPENING)],
    }


STATE_INFO = _robot_values("measured: the Panda's 7 joint angles and the width between the hand's fingers")
ACTION_INFO = _robot_values(
    "absolute targets for the next control step (not deltas): 7 joint positions for lcil's joint position "
    "servos, and the hand's width"
)


def dataset_features(height: int, width: int, form: str = DEFAULT_EPISODE_FORM, views: tuple[str, ...] = ()) -> dict[str, dict]:
    """LeRobot feature spec for images of ``height`` x ``width`` and episodes of ``form``,
    with a video feature per extra camera of ``views`` (the language columns are added
    after recording, by :mod:`recorders.annotations`)."""
    check_form(form)
    features = {
        "observation.state": {"dtype": "float32", "shape": (8,), "names": STATE_NAMES, "info": STATE_INFO},
        "action": {"dtype": "float32", "shape": (8,), "names": ACTION_NAMES, "info": ACTION_INFO},
        IMAGE_KEY: {"dtype": "video", "shape": (height, width, 3), "names": ["height", "width", "channels"]},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (len(FEATURE_NAMES),),
            "names": list(FEATURE_NAMES),
        },
        "lcil.target_slot": {"dtype": "int64", "shape": (1,), "names": None},
        "lcil.target_mask": {"dtype": "float32", "shape": (SLOTS,), "names": [f"slot{s}" for s in range(SLOTS)]},
        "lcil.phase": {"dtype": "float32", "shape": (1,), "names": None},
        "lcil.phase_step": {"dtype": "float32", "shape": (1,), "names": None},
        "lcil.start_state": {"dtype": "float32", "shape": (8,), "names": STATE_NAMES, "info": STATE_INFO},
        "lcil.scene_seed": {"dtype": "int64", "shape": (1,), "names": None},
        "lcil.subtask_index": {"dtype": "int64", "shape": (1,), "names": None},
        "lcil.subtask_count": {"dtype": "int64", "shape": (1,), "names": None},
        "lcil.command": {"dtype": "string", "shape": (1,), "names": None},
        "lcil.canonical_task": {"dtype": "string", "shape": (1,), "names": None},
    }
    for view in views:
        features[view_key(view)] = dict(features[IMAGE_KEY])
    if form == COMMAND_FORM:
        features[SUBTASK_TEXT] = {"dtype": "string", "shape": (1,), "names": None}
        features[SUBTASK_START] = {"dtype": "float32", "shape": (1,), "names": None}
    return features


def recorded_features(height: int, width: int, form: str, views: tuple[str, ...] = ()) -> dict[str, dict]:
    """The features a finished dataset of ``form`` declares (command episodes: with LeRobot's
    two language columns)."""
    features = dataset_features(height, width, form, views)
    if form == COMMAND_FORM:
        from lerobot.datasets.language import language_feature_info

        features.update(language_feature_info())
    return features


def check_form(form: str) -> None:
    if form not in EPISODE_FORMS:
        raise ValueError(f"episode form must be one of {', '.join(EPISODE_FORMS)}; got {form!r}")


def episode_form(features: dict) -> str:
    """The episode form of a dataset, from its features."""
    return COMMAND_FORM if SUBTASK_START in features else SUBTASK_FORM


def comparable_features(features: dict[str, dict]) -> dict[str, tuple]:
    """Feature spec reduced to what must match for two datasets to be merged."""
    return {
        k: (
            v["dtype"],
            tuple(v["shape"]),
            tuple(v["names"]) if v.get("names") else None,
            # LeRobot merges only datasets whose features match whole (video encoder info aside).
            json.dumps(v["info"], sort_keys=True) if v.get("info") and v["dtype"] != "video" else None,
        )
        for k, v in features.items()
        if k not in ("timestamp", "frame_index", "episode_index", "index", "task_index")
    }


def episode_frames(episode: EpisodeRecord, record: CommandRecord):
    """The episode as LeRobot frame dicts (what ``add_frame`` takes)."""
    phase = episode.phase()
    step = np.float32(episode.phase_step())
    table = episode.object_table.reshape(-1).astype(np.float32)
    for t in range(episode.length):
        frame = {
            "observation.state": episode.states[t],
            "action": episode.actions[t],
            IMAGE_KEY: episode.images[t],
            "observation.environment_state": table,
            "lcil.target_slot": np.array([episode.target_slot], dtype=np.int64),
            "lcil.target_mask": episode.target_mask.astype(np.float32),
            "lcil.phase": phase[t : t + 1],
            "lcil.phase_step": np.array([step], dtype=np.float32),
            "lcil.start_state": episode.states[0],
            "lcil.scene_seed": np.array([record.seed], dtype=np.int64),
            "lcil.subtask_index": np.array([episode.subtask_index], dtype=np.int64),
            "lcil.subtask_count": np.array([record.subtask_count], dtype=np.int64),
            "lcil.command": record.command,
            "lcil.canonical_task": episode.canonical_task,
            "task": episode.task,
        }
        for view, frames in episode.views.items():
            frame[view_key(view)] = frames[t]
        yield frame


def command_frames(record: CommandRecord):
    """A whole command's frames (all its sub-tasks, in order) as one episode's frame dicts."""
    from recorders.annotations import subtask_spans

    for episode, (start, _, text) in zip(record.episodes, subtask_spans(record), strict=True):
        start_s = np.array([start / record.fps], dtype=np.float32)
        for frame in episode_frames(episode, record):
            frame["task"] = record.command
            frame[SUBTASK_TEXT] = text
            frame[SUBTASK_START] = start_s
            yield frame


# H.264 rather than LeRobot's default AV1: on 240x320 frames here SVT-AV1 (preset 12,
# CRF 30) costs 6.2 ms of CPU per frame, as much as simulating it, while x264
# "veryfast" at CRF 23 costs 1.4 ms for the same size (2.2 KB/frame) and quality
# (PSNR 32.9 vs 33.0 dB) and decodes twice as fast.
DEFAULT_VCODEC = "h264"


def choose_vcodec(requested: str | None, height: int, width: int) -> str:
    """The codec to use: H.264 by default; AV1 when a side is odd (x264's 4:2:0 needs
    even sides, and the thesis's 320x569 frames have an odd width)."""
    odd = height % 2 or width % 2
    if requested is None:
        return "libsvtav1" if odd else DEFAULT_VCODEC
    if requested == "h264" and odd:
        raise ValueError(f"H.264 needs even image sides; got {height}x{width} (use --vcodec libsvtav1)")
    return requested


def encoder_config(vcodec: str):
    from lerobot.configs.video import RGBEncoderConfig

    if vcodec == "h264":
        return RGBEncoderConfig(vcodec="h264", preset="veryfast", crf=23)
    return RGBEncoderConfig(vcodec=vcodec)


def _skip_embedding_without_images() -> None:
    """Make LeRobot's ``embed_images`` a no-op for tables without image columns.

    ``save_episode`` always runs it, and it is a row-by-row ``datasets.map``: on this
    schema ~3 ms per frame, a third of the time spent writing (measured: writing went
    from 109 to 155 frames/s). Videos are separate files, so with no ``image``
    feature there is nothing to embed; tables with images take the original path.
    """
    import datasets
    import lerobot.datasets.dataset_writer as writer

    original = writer.embed_images
    if getattr(original, "lcil_skips_imageless", False):
        return

    def embed_images(dataset):
        if any(isinstance(f, datasets.Image) for f in dataset.features.values()):
            return original(dataset)
        return dataset

    embed_images.lcil_skips_imageless = True
    writer.embed_images = embed_images


ENCODER_QUEUE_FRAMES = 2048

# LeRobot appends each episode's video to the current video file by remuxing the
# whole file, so an episode costs time in proportion to the file's size: with the
# 200 MB default, writing went from 5.4 to 9 ms per frame over 250 episodes. Small
# files keep the cost flat; the merged dataset uses the same size.
VIDEO_FILE_MB = 5


class _DroppedFrames(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if "dropped" in record.getMessage():
            self.messages.append(record.getMessage())


@contextmanager
def _fail_on_dropped_frames(seed: int, what: str):
    """A video with frames missing is corrupt; LeRobot only logs a warning."""
    handler = _DroppedFrames()
    log = logging.getLogger("lerobot.datasets.video_utils")
    log.addHandler(handler)
    try:
        yield
    finally:
        log.removeHandler(handler)
    if handler.messages:
        raise RuntimeError(f"the video encoder dropped frames of scene {seed} {what}: {handler.messages[0]}")


def quiet_video_logs() -> None:
    """FFmpeg prints a muxer note for every video written or merged; keep errors only."""
    import av

    av.logging.set_libav_level(av.logging.ERROR)


class LeRobotSink:
    """A LeRobot dataset being written: create, add successful episodes, finalize."""

    def __init__(
        self, root: Path, repo_id: str, fps: int, height: int, width: int, vcodec: str | None = None,
        form: str = DEFAULT_EPISODE_FORM, views: tuple[str, ...] = (),
    ):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        _skip_embedding_without_images()
        quiet_video_logs()
        self.root = Path(root)
        self.dataset = LeRobotDataset.create(
            repo_id=repo_id,
            fps=fps,
            features=dataset_features(height, width, form, tuple(views)),
            root=self.root,
            robot_type=ROBOT_TYPE,
            use_videos=True,
            rgb_encoder=encoder_config(choose_vcodec(vcodec, height, width)),
            # One encoder thread: each recorder process is meant to fill one core.
            encoder_threads=1,
            # Frames go straight to the encoder instead of through PNG files on disk.
            streaming_encoding=True,
            # LeRobot's streaming encoder is built for live cameras: when its queue is
            # full for 0.1 s it drops the frame. A whole episode is handed over at once
            # here, so the queue must hold the longest episode (measured drops with the
            # default of 30 when both cores were busy).
            encoder_queue_maxsize=ENCODER_QUEUE_FRAMES,
            video_backend="pyav",
            video_files_size_in_mb=VIDEO_FILE_MB,
        )
        self.form = form
        self.views = tuple(views)
        self.episodes = 0
        self._commands: dict[int, CommandRecord] = {}  # episode index -> its command (command form)
        self._worlds: list[dict | None] = []  # per episode: its scene's world (meta/world.json)

    def add(self, record: CommandRecord) -> int:
        """Append the record's successful episodes; returns how many.

        Command form: the whole command as one episode, only where every sub-task
        succeeded (a command cut short is no demonstration of it)."""
        for episode in record.successful():
            if set(episode.views) != set(self.views):
                raise ValueError(f"scene {record.seed} was recorded with the views {sorted(episode.views) or 'none'} "
                                 f"beside the top camera; this dataset holds {sorted(self.views) or 'none'}")
        if self.form == COMMAND_FORM:
            return self._add_command(record)
        added = 0
        for episode in record.successful():
            if episode.length > ENCODER_QUEUE_FRAMES:
                raise RuntimeError(f"episode of {episode.length} frames exceeds the encoder queue ({ENCODER_QUEUE_FRAMES})")
            with _fail_on_dropped_frames(record.seed, f"sub-task {episode.subtask_index}"):
                for frame in episode_frames(episode, record):
                    self.dataset.add_frame(frame)
                self.dataset.save_episode()
            self._worlds.append(_world(record))
            added += 1
        self.episodes += added
        return added

    def _add_command(self, record: CommandRecord) -> int:
        if not record.complete():
            return 0
        frames = sum(e.length for e in record.episodes)
        if frames > ENCODER_QUEUE_FRAMES:
            raise RuntimeError(f"command of {frames} frames exceeds the encoder queue ({ENCODER_QUEUE_FRAMES})")
        with _fail_on_dropped_frames(record.seed, "command episode"):
            for frame in command_frames(record):
                self.dataset.add_frame(frame)
            self.dataset.save_episode()
        self._worlds.append(_world(record))
        self._commands[self.episodes] = _without_pixels(record)
        self.episodes += 1
        return 1

    def finalize(self) -> None:
        from recorders.world_meta import write_worlds

        self.dataset.finalize()
        write_worlds(self.root, self._worlds)
        if self.form == COMMAND_FORM:
            from recorders.annotations import write_language_columns

            write_language_columns(self.root, self._commands)


def _world(record: CommandRecord) -> dict | None:
    world = record.scene.world
    return None if world is None else world.to_dict()


def _without_pixels(record: CommandRecord) -> CommandRecord:
    """What the annotations need of a record, without holding its frames until the end."""
    from dataclasses import replace

    return replace(record, episodes=[replace(e, images=e.images[:0], views={}) for e in record.episodes])
