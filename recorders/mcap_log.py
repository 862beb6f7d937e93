"""MCAP logs: one file per high-level command, JSON-encoded messages.

Topics (schema):
  /lcil/scene          lcil.Scene            the scene, command and recording settings (once)
  /lcil/command        foxglove.Log          the command text, for viewers (once)
  /lcil/subtask        lcil.SubTask          per sub-task: instruction, labels, outcome
  /lcil/subtask/text   foxglove.Log          the sub-task instruction, for viewers
  /robot               lcil.RobotFrame       per frame: state and action
  /camera/top          foxglove.CompressedVideo  per frame: one H.264 access unit (default)
                       or foxglove.RawImage  per frame: rgb8 pixels (lossless, --log-images raw)
  /camera/top/objects  foxglove.ImageAnnotations  per frame: the object boxes of that frame
  /camera/wrist, /camera/front  as /camera/top, for the extra views recorded (--cameras)

An MCAP metadata record "lcil" repeats what outside tools look for (scene seed,
command, fps, robot type, the world, the settings, lcil's version). Message times
lie on a real timeline from ``timeline_origin_ns`` (see ``write_log``).

Images are H.264 by default (``recorders.mcap_video``): about 1.6 KB a 240x320
frame against the dataset mp4's 2.7 KB, where raw rgb8 in zstd chunks took 8.5 KB
and its base64 JSON text made logs 2.8x the mp4; a log then converts to a dataset
within the codec's loss. Raw rgb8 (``--log-images raw``) keeps logs that convert to
exactly the frames recorded directly.
Logs are written to a temporary name and renamed when complete: a file with the
final name is always whole, which makes the log directory a journal of finished
commands that survives a killed recorder.
"""

from __future__ import annotations

import base64
import importlib.metadata
import json
import os
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from lcil.demos.records import CommandRecord, EpisodeRecord
from lcil.scene.objects import SceneSpec, decode_class
from lcil.scene.robot import ROBOT_TYPE
from lcil.scene.table_frame import move_table
from lcil.sim.camera import scene_camera
from recorders import mcap_ros2
from recorders.mcap_formats import DEFAULT_LOG_ENCODING, LOG_ENCODINGS
from recorders.mcap_schemas import SCHEMAS
from recorders.mcap_video import VideoLogError, decode_h264, encode_h264, log_image_format

LOG_PATTERN = "scene-{seed:07d}.mcap"
LOG_LEVEL_INFO = 2


def log_path(directory: Path, seed: int) -> Path:
    return Path(directory) / LOG_PATTERN.format(seed=seed)


def _time(sec_ns: int) -> dict:
    return {"sec": sec_ns // 1_000_000_000, "nsec": sec_ns % 1_000_000_000}


class _Writer:
    """One log's MCAP writer: lcil's messages in JSON or, with ``encoding="ros2"``, CDR."""

    def __init__(self, stream, encoding: str = "json"):
        if encoding not in LOG_ENCODINGS:
            raise ValueError(f"unknown log encoding {encoding!r}; expected one of {', '.join(LOG_ENCODINGS)}")
        self.encoding = encoding
        self.writer = Writer(stream, compression=CompressionType.ZSTD)
        self.writer.start(profile="ros2" if encoding == "ros2" else "", library="lcil")
        self.channels: dict[str, int] = {}
        if encoding == "ros2":
            self._schema_ids = {
                name: self.writer.register_schema(ros_type, "ros2msg", mcap_ros2.msgdef(ros_type).encode())
                for name, ros_type in mcap_ros2.TYPES.items()
            }
        else:
            self._schema_ids = {
                name: self.writer.register_schema(name, "jsonschema", json.dumps(s).encode()) for name, s in SCHEMAS.items()
            }

    def channel(self, topic: str, schema: str) -> int:
        if topic not in self.channels:
            encoding = "cdr" if self.encoding == "ros2" else "json"
            self.channels[topic] = self.writer.register_channel(topic, encoding, self._schema_ids[schema])
        return self.channels[topic]

    def write(self, topic: str, schema: str, t_ns: int, message: dict) -> None:
        data = mcap_ros2.encode(schema, message) if self.encoding == "ros2" else json.dumps(message).encode()
        self.write_raw(topic, schema, t_ns, data)

    def write_raw(self, topic: str, schema: str, t_ns: int, data: bytes) -> None:
        self.writer.add_message(self.channel(topic, schema), t_ns, data, t_ns)

    def finish(self) -> None:
        self.writer.finish()


def write_log(
    record: CommandRecord,
    path: Path,
    settings: dict | None = None,
    origin_ns: int | None = None,
    images: str | None = None,
    encoding: str = DEFAULT_LOG_ENCODING,
) -> Path:
    """Write ``record`` to ``path`` atomically (temporary file, then rename).

    The log sits on a real timeline: its first frame at ``origin_ns`` (default: the
    wall clock as the command's recording ended, less its duration), so several logs
    opened together in Foxglove follow one another. Everything but that origin is a
    function of the scene seed: ``read_log`` returns times relative to it, and the
    origin is in the header and the metadata record.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    frame_ns = 1_000_000_000 // record.fps
    frames = sum(ep.length for ep in record.episodes)
    origin = time.time_ns() - frames * frame_ns if origin_ns is None else int(origin_ns)
    height, width = _image_size(record, settings or {})
    images = log_image_format(images, height, width)
    views = sorted({v for ep in record.episodes for v in ep.views})
    units = {
        view: iter(encode_h264(np.concatenate([ep.images if view == "top" else ep.views[view] for ep in record.episodes]), record.fps))
        for view in ["top", *views]
    } if images == "h264" and frames else None
    with open(tmp, "wb") as stream:
        w = _Writer(stream, encoding)
        ros2 = encoding == "ros2"
        scene = record.scene.to_dict()
        header = {
            "scene": scene,
            "command": record.command,
            "command_paraphrases": list(record.paraphrases),
            "command_kind": record.command_kind,
            "subtask_count": record.subtask_count,
            "fps": record.fps,
            "robot_type": ROBOT_TYPE,
            "timeline_origin_ns": origin,
            "log_images": images,
            "settings": settings or {},
        }
        camera = scene_camera(height, width, record.scene.world)  # a varied world may move the camera
        # Where outside MCAP tools look first (MCAP metadata: string to string).
        w.writer.add_metadata(
            "lcil",
            {
                "scene_seed": str(record.scene.seed),
                "command": record.command,
                "command_kind": record.command_kind,
                "fps": str(record.fps),
                "robot_type": ROBOT_TYPE,
                "timeline_origin_ns": str(origin),
                "log_images": images,
                "log_encoding": encoding,
                "lcil_version": _version(),
                "world": json.dumps(scene, sort_keys=True),
                "settings": json.dumps(settings or {}, sort_keys=True),
            },
        )
        w.write("/lcil/scene", "lcil.Scene", origin, header)
        if ros2:
            w.write("/tf_static", "tf2_msgs.TFMessage", origin, mcap_ros2.camera_transform(origin, camera))
            w.write("/task_description", "std_msgs.String", origin, {"data": record.command})
        w.write("/lcil/command", "foxglove.Log", origin, _log(origin, record.command, "command"))
        t = 0
        nominal = scene_camera(height, width)  # the object table's frame (lcil.scene.table_frame)
        for ep in record.episodes:
            t_ns = origin + t * frame_ns
            boxes = move_table(ep.object_table, nominal, camera)  # drawn where the image shows them
            w.write("/lcil/subtask", "lcil.SubTask", t_ns, _subtask_message(ep))
            w.write("/lcil/subtask/text", "foxglove.Log", t_ns, _log(t_ns, ep.task, "subtask"))
            for k in range(ep.length):
                t_ns = origin + t * frame_ns
                # The boxes of the frame they annotate, at its time (readers that match
                # annotations to frames by time find one per frame).
                w.write("/camera/top/objects", "foxglove.ImageAnnotations", t_ns, _annotations(ep, boxes, t_ns))
                w.write(
                    "/robot",
                    "lcil.RobotFrame",
                    t_ns,
                    {
                        "timestamp": _time(t_ns),
                        "subtask_index": ep.subtask_index,
                        "frame_index": k,
                        "state": ep.states[k].tolist(),
                        "action": ep.actions[k].tolist(),
                    },
                )
                if ros2:  # the standard types outside ROS 2 readers look for
                    w.write("/joint_states", "sensor_msgs.JointState", t_ns, mcap_ros2.joint_state(t_ns, ep.states[k]))
                    w.write("/robot/joint_targets", "sensor_msgs.JointState", t_ns, mcap_ros2.joint_state(t_ns, ep.actions[k]))
                    gripper = mcap_ros2.joint_state(t_ns, ep.actions[k][-1:], ["gripper_width"])
                    w.write("/gripper/command", "sensor_msgs.JointState", t_ns, gripper)
                    w.write("/camera/top/camera_info", "sensor_msgs.CameraInfo", t_ns, mcap_ros2.camera_info(t_ns, camera))
                for view in ["top", *views]:
                    image, topic = (ep.images if view == "top" else ep.views[view])[k], f"/camera/{view}"
                    if units is None and ros2:
                        w.write(topic, "foxglove.RawImage", t_ns, _raw_image(image, t_ns, view))
                    elif units is None:
                        w.write_raw(topic, "foxglove.RawImage", t_ns, _raw_image_json(image, t_ns, view))
                    else:
                        unit = next(units[view])
                        w.write(topic, "foxglove.CompressedVideo", t_ns,
                                _video_message(unit if ros2 else base64.b64encode(unit).decode(), t_ns, view))
                t += 1
        w.finish()
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(tmp, path)
    return path


def _raw_image_json(image: np.ndarray, t_ns: int, frame_id: str = "top") -> bytes:
    """A foxglove.RawImage message as JSON bytes.

    Spliced by hand: ``json.dumps`` scans the 300 KB base64 string for characters to
    escape (0.66 ms a frame), and base64 has none.
    """
    h, w = image.shape[:2]
    head = json.dumps(
        {"timestamp": _time(t_ns), "frame_id": frame_id, "width": w, "height": h, "encoding": "rgb8", "step": w * 3}
    )
    return b"".join([head[:-1].encode(), b', "data": "', base64.b64encode(np.ascontiguousarray(image).data), b'"}'])


def _image_size(record: CommandRecord, settings: dict) -> tuple[int, int]:
    for ep in record.episodes:
        if ep.images.ndim == 4 and len(ep.images):
            return int(ep.images.shape[1]), int(ep.images.shape[2])
    camera = settings.get("camera", {})
    return int(camera.get("height", 240)), int(camera.get("width", 320))


def _video_message(data: bytes | str, t_ns: int, frame_id: str = "top") -> dict:
    """``data``: the access unit (CDR), or its base64 text (JSON)."""
    return {"timestamp": _time(t_ns), "frame_id": frame_id, "data": data, "format": "h264"}


def _raw_image(image: np.ndarray, t_ns: int, frame_id: str = "top") -> dict:
    h, w = image.shape[:2]
    data = np.ascontiguousarray(image).tobytes()
    return {"timestamp": _time(t_ns), "frame_id": frame_id, "width": w, "height": h, "encoding": "rgb8", "step": w * 3, "data": data}


def _version() -> str:
    try:
        return importlib.metadata.version("lcil")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _log(t_ns: int, text: str, name: str) -> dict:
    return {"timestamp": _time(t_ns), "level": LOG_LEVEL_INFO, "message": text, "name": name, "file": "", "line": 0}


def _subtask_message(ep: EpisodeRecord) -> dict:
    return {
        "subtask_index": ep.subtask_index,
        "action": ep.action,
        "task": ep.task,
        "canonical_task": ep.canonical_task,
        "target_slot": ep.target_slot,
        "target_mask": ep.target_mask.tolist(),
        "object_table": ep.object_table.tolist(),
        "length": ep.length,
        "success": ep.success,
        "failure": ep.failure,
        "image_height": int(ep.images.shape[1]),
        "image_width": int(ep.images.shape[2]),
    }


def _annotations(ep: EpisodeRecord, boxes: np.ndarray, t_ns: int) -> dict:
    """The episode's object table ``boxes`` (in the image's coordinates) as outlines and labels."""
    h, w = ep.images.shape[1:3]
    points, texts = [], []
    for slot, row in enumerate(boxes):
        decoded = decode_class(row[0])
        if decoded is None:
            continue
        x1, y1, x2, y2 = (float(v) for v in row[1:5])
        corners = [(x1, y1), (x2, y1), (x2, y2), (x1, y2)]
        colour = {"r": 1.0, "g": 1.0, "b": 0.0, "a": 1.0} if slot == ep.target_slot else {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}
        points.append(
            {
                "timestamp": _time(t_ns),
                "type": 2,  # LINE_LOOP
                "points": [{"x": x * w, "y": y * h} for x, y in corners],
                "outline_color": colour,
                "outline_colors": [],
                "fill_color": {"r": 0, "g": 0, "b": 0, "a": 0},
                "thickness": 1.0,
            }
        )
        texts.append(
            {
                "timestamp": _time(t_ns),
                "position": {"x": x1 * w, "y": y1 * h},
                "text": f"{slot}: {decoded[1]} {decoded[0]}",
                "font_size": 10.0,
                "text_color": colour,
                "background_color": {"r": 0, "g": 0, "b": 0, "a": 0.6},
            }
        )
    return {"circles": [], "points": points, "texts": texts}


class LogError(ValueError):
    """An MCAP file that is not a complete lcil command log."""


def decode_message(schema, channel, data: bytes) -> dict:
    """A message of an lcil log as its JSON form, whichever encoding the channel uses."""
    if channel.message_encoding == "cdr":
        return mcap_ros2.decode(schema.name, data, schema.data.decode() if schema.data else None)
    if channel.message_encoding == "json":
        return json.loads(data)
    raise LogError(f"channel {channel.topic}: message encoding {channel.message_encoding!r}; lcil writes json or cdr")


def _bytes(data: bytes | str) -> bytes:
    """Image bytes: raw in CDR, base64 text in JSON."""
    return data if isinstance(data, bytes | bytearray) else base64.b64decode(data)


def read_log(path: Path) -> tuple[CommandRecord, dict]:
    """Rebuild the :class:`CommandRecord` (and recording settings) from a log."""
    path = Path(path)
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            messages = [
                (ch.topic, msg.log_time, decode_message(schema, ch, msg.data))
                for schema, ch, msg in reader.iter_messages(log_time_order=True)
                if ch.topic not in mcap_ros2.STANDARD_TOPICS  # they repeat what lcil's channels hold
            ]
    except LogError:
        raise
    except Exception as exc:  # mcap raises several types for truncated or foreign files
        raise LogError(f"{path}: not a readable MCAP log ({exc})") from exc
    header = next((m for topic, _, m in messages if topic == "/lcil/scene"), None)
    if header is None:
        raise LogError(f"{path}: no /lcil/scene message; not an lcil command log")
    origin = int(header.get("timeline_origin_ns", 0))  # logs before the real timeline start at 0
    messages = [(topic, t_ns - origin, m) for topic, t_ns, m in messages]
    record = CommandRecord(
        scene=SceneSpec.from_dict(header["scene"]),
        command=header["command"],
        command_kind=header["command_kind"],
        subtask_count=int(header["subtask_count"]),
        fps=int(header["fps"]),
        paraphrases=tuple(header.get("command_paraphrases") or ()),  # logs before them have none
    )
    frames: dict[int, list] = {}
    images_at: dict[str, dict[int, np.ndarray]] = {}  # per view: time -> frame
    video: dict[str, list[tuple[int, bytes]]] = {}  # per view: (time, H.264 unit), in time order
    subtasks = []
    for topic, t_ns, m in messages:
        if topic == "/lcil/subtask":
            subtasks.append(m)
        elif topic == "/robot":
            frames.setdefault(m["subtask_index"], []).append((m["frame_index"], t_ns, m))
        elif topic.startswith("/camera/") and topic.count("/") == 2:  # /camera/<view>: top, or an extra view
            view = topic.split("/")[2]
            if "format" in m:  # foxglove.CompressedVideo
                if m["format"] != "h264":
                    raise LogError(f"{path}: {topic} video format {m['format']!r}, expected 'h264'")
                video.setdefault(view, []).append((t_ns, _bytes(m["data"])))
                continue
            if m.get("encoding") != "rgb8":
                raise LogError(f"{path}: {topic} image encoding {m.get('encoding')!r}, expected 'rgb8'")
            pixels = np.frombuffer(_bytes(m["data"]), dtype=np.uint8)
            images_at.setdefault(view, {})[t_ns] = pixels.reshape(m["height"], m["width"], 3)
    for view, units in video.items():
        try:
            decoded = decode_h264([unit for _, unit in units])
        except VideoLogError as exc:
            raise LogError(f"{path}: {exc}") from exc
        images_at.setdefault(view, {}).update({t_ns: frame for (t_ns, _), frame in zip(units, decoded, strict=True)})
    extra = sorted(v for v in images_at if v != "top")
    for s in subtasks:
        rows = sorted(frames.get(s["subtask_index"], []), key=lambda r: r[0])
        if len(rows) != s["length"]:
            raise LogError(f"{path}: sub-task {s['subtask_index']} has {len(rows)} frames, expected {s['length']}")
        try:
            images = [images_at.get("top", {})[t_ns] for _, t_ns, _ in rows]
            views = {v: np.stack([images_at[v][t_ns] for _, t_ns, _ in rows]) for v in extra if rows}
        except KeyError as exc:
            raise LogError(f"{path}: sub-task {s['subtask_index']} lacks an image at t={exc} ns") from exc
        shape = (0, s["image_height"], s["image_width"], 3)
        record.episodes.append(
            EpisodeRecord(
                subtask_index=s["subtask_index"],
                action=s["action"],
                task=s["task"],
                canonical_task=s["canonical_task"],
                target_slot=s["target_slot"],
                target_mask=np.asarray(s["target_mask"], dtype=np.float32),
                object_table=np.asarray(s["object_table"], dtype=np.float32),
                states=np.asarray([m["state"] for _, _, m in rows], dtype=np.float32).reshape(-1, 8),
                actions=np.asarray([m["action"] for _, _, m in rows], dtype=np.float32).reshape(-1, 8),
                images=np.ascontiguousarray(np.stack(images)) if images else np.zeros(shape, np.uint8),
                success=bool(s["success"]),
                failure=s["failure"],
                views=views,
            )
        )
    return record, header.get("settings", {})
