"""ROS 2 (CDR) encoding of the MCAP logs, for readers that decode ROS 2 messages and not JSON.

Outside MCAP tools decode ROS 2 messages more widely than JSON: the dataset grader
``deepen-grade`` decodes only ROS 2 messages (and gives up on a file at its first
JSON channel), the converter ``forge`` decodes ROS 2 and protobuf, neither JSON
(BENCHMARKS.md). With ``--log-encoding ros2`` every channel of a log is CDR:

- lcil's own channels carry the same fields as their JSON form, as ROS 2 message
  types (``lcil_msgs/msg/Scene``, ``lcil_msgs/msg/SubTask``, ``lcil_msgs/msg/RobotFrame``,
  and Foxglove's ``foxglove_msgs/msg/*`` for the log text, video and boxes), so
  ``read_log`` rebuilds the same record from either encoding;
- the standard types such readers look for: ``/joint_states`` and
  ``/robot/joint_targets`` (``sensor_msgs/msg/JointState``: the state and the action,
  absolute joint targets), ``/gripper/command`` (the gripper's width target alone,
  where graders look for a gripper's commands) and ``/camera/top/camera_info``
  (``sensor_msgs/msg/CameraInfo``) per frame; ``/tf_static`` (``tf2_msgs/msg/TFMessage``:
  base -> camera) and ``/task_description`` (``std_msgs/msg/String``: the command)
  once.

Messages are serialised with ``mcap-ros2-support`` from the interface definitions
below (the ROS 2 and Foxglove ones are the published definitions), so no ROS
installation is needed.
"""

from __future__ import annotations

import functools
import json

import numpy as np
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from lcil.scene.robot import STATE_NAMES
from lcil.sim.camera import Calibration

BASE_FRAME = "base"
CAMERA_FRAME = "top_camera_optical"

# Each type's own fields; a schema is its type followed by every type it uses.
_FIELDS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "sensor_msgs/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort",
    "sensor_msgs/RegionOfInterest": "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify",
    "sensor_msgs/CameraInfo": "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\n"
    "float64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "std_msgs/String": "string data",
    "foxglove_msgs/Log": "builtin_interfaces/Time timestamp\nuint8 level\nstring message\nstring name\nstring file\nuint32 line",
    "foxglove_msgs/CompressedVideo": "builtin_interfaces/Time timestamp\nstring frame_id\nuint8[] data\nstring format",
    "foxglove_msgs/RawImage": "builtin_interfaces/Time timestamp\nstring frame_id\nuint32 width\nuint32 height\nstring encoding\nuint32 step\nuint8[] data",
    "foxglove_msgs/Point2": "float64 x\nfloat64 y",
    "foxglove_msgs/Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a",
    "foxglove_msgs/CircleAnnotation": "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nfloat64 diameter\n"
    "float64 thickness\nfoxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color",
    "foxglove_msgs/PointsAnnotation": "builtin_interfaces/Time timestamp\nuint8 type\nfoxglove_msgs/Point2[] points\n"
    "foxglove_msgs/Color outline_color\nfoxglove_msgs/Color[] outline_colors\nfoxglove_msgs/Color fill_color\nfloat64 thickness",
    "foxglove_msgs/TextAnnotation": "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\nfloat64 font_size\n"
    "foxglove_msgs/Color text_color\nfoxglove_msgs/Color background_color",
    "foxglove_msgs/ImageAnnotations": "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\n"
    "foxglove_msgs/TextAnnotation[] texts",
    # lcil's own: the fields of the JSON schemas (recorders.mcap_schemas); a free-form
    # dict (the recording settings) is a JSON string, a missing value an empty one.
    "lcil_msgs/SceneObject": "string type\nstring color\nfloat64 x\nfloat64 y\nfloat64 yaw\nstring size",
    "lcil_msgs/SceneSpec": "int64 seed\nstring split\nlcil_msgs/SceneObject[] objects",
    "lcil_msgs/Scene": "lcil_msgs/SceneSpec scene\nstring command\nstring command_kind\nuint32 subtask_count\nuint32 fps\n"
    "string robot_type\nint64 timeline_origin_ns\nstring log_images\nstring settings_json\nstring[] command_paraphrases",
    "lcil_msgs/SubTask": "uint32 subtask_index\nstring action\nstring task\nstring canonical_task\nint32 target_slot\n"
    "float32[] target_mask\nfloat32[] object_table\nuint32 object_table_columns\nuint32 length\nbool success\n"
    "string failure\nuint32 image_height\nuint32 image_width",
    "lcil_msgs/RobotFrame": "builtin_interfaces/Time timestamp\nuint32 subtask_index\nuint32 frame_index\nfloat32[] state\nfloat32[] action",
}
# lcil's JSON schema names -> their ROS 2 types.
TYPES = {
    "lcil.Scene": "lcil_msgs/msg/Scene",
    "lcil.SubTask": "lcil_msgs/msg/SubTask",
    "lcil.RobotFrame": "lcil_msgs/msg/RobotFrame",
    "foxglove.Log": "foxglove_msgs/msg/Log",
    "foxglove.CompressedVideo": "foxglove_msgs/msg/CompressedVideo",
    "foxglove.RawImage": "foxglove_msgs/msg/RawImage",
    "foxglove.ImageAnnotations": "foxglove_msgs/msg/ImageAnnotations",
    "sensor_msgs.JointState": "sensor_msgs/msg/JointState",
    "sensor_msgs.CameraInfo": "sensor_msgs/msg/CameraInfo",
    "tf2_msgs.TFMessage": "tf2_msgs/msg/TFMessage",
    "std_msgs.String": "std_msgs/msg/String",
}
STANDARD_TOPICS = {
    "/task_description": "std_msgs.String",
    "/joint_states": "sensor_msgs.JointState",
    "/gripper/command": "sensor_msgs.JointState",
    "/robot/joint_targets": "sensor_msgs.JointState",
    "/camera/top/camera_info": "sensor_msgs.CameraInfo",
    "/tf_static": "tf2_msgs.TFMessage",
}
_SEP = "=" * 80


def _short(ros_type: str) -> str:
    return ros_type.replace("/msg/", "/")


def _uses(name: str, seen: list[str]) -> list[str]:
    for line in _FIELDS[name].splitlines():
        kind = line.split()[0].split("[")[0]
        if "/" in kind and kind not in seen:
            seen.append(kind)
            _uses(kind, seen)
    return seen


@functools.cache
def msgdef(ros_type: str) -> str:
    """The ros2msg schema text: the type's fields, then each type it uses after a separator."""
    name = _short(ros_type)
    parts = [_FIELDS[name]] + [f"{_SEP}\nMSG: {dep}\n{_FIELDS[dep]}" for dep in _uses(name, [])]
    return "\n".join(parts) + "\n"


@functools.cache
def _codec(ros_type: str, text: str | None = None):
    """(encoder, decoder) for ``ros_type`` as ``text`` defines it (default: lcil's own definition)."""
    text = text or msgdef(ros_type)
    return serialize_dynamic(ros_type, text)[ros_type], generate_dynamic(ros_type, text)[ros_type]


def encode(schema: str, message: dict) -> bytes:
    """CDR bytes of a message given in its JSON form (``schema``: lcil's name for it)."""
    return _codec(TYPES[schema])[0](_to_ros(schema, message))


def decode(ros_type: str, data: bytes, schema_text: str | None = None) -> dict:
    """A CDR message back in its JSON form (base64 aside: bytes stay bytes).

    ``schema_text``: the definition the log itself carries, so a log written before a
    field was added still decodes (the field is then absent)."""
    return _from_ros(ros_type, _plain(_codec(ros_type, schema_text)[1](data)))


def _plain(value):
    if hasattr(value, "__slots__") and not isinstance(value, (bytes, str)):
        return {k: _plain(getattr(value, k)) for k in value.__slots__}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def _times(value, old: str, new: str):
    """Rename the nanosecond field of every time inside ``value``: JSON times are
    {sec, nsec} (Foxglove's JSON form), ROS 2's {sec, nanosec}."""
    if isinstance(value, dict):
        if set(value) == {"sec", old}:
            return {"sec": value["sec"], new: value[old]}
        return {k: _times(v, old, new) for k, v in value.items()}
    if isinstance(value, list):
        return [_times(v, old, new) for v in value]
    return value


def _to_ros(schema: str, message: dict) -> dict:
    m = _times(message, "nsec", "nanosec")
    if schema == "lcil.Scene":
        scene = dict(m["scene"])
        scene["seed"] = -1 if scene.get("seed") is None else int(scene["seed"])
        m = {**m, "scene": scene, "settings_json": json.dumps(m.get("settings", {}), sort_keys=True)}
        m.pop("settings", None)
    elif schema == "lcil.SubTask":
        table = np.asarray(m["object_table"], dtype=np.float32)
        m = {**m, "object_table": table.ravel().tolist(), "object_table_columns": int(table.shape[1]) if table.ndim == 2 else 0}
        m["failure"] = m.get("failure") or ""
    return m


def _from_ros(ros_type: str, m: dict) -> dict:
    m = _times(m, "nanosec", "nsec")
    if ros_type == TYPES["lcil.Scene"]:
        scene = dict(m["scene"])
        scene["seed"] = None if scene["seed"] < 0 else scene["seed"]
        m = {**m, "scene": scene, "settings": json.loads(m.pop("settings_json") or "{}")}
    elif ros_type == TYPES["lcil.SubTask"]:
        columns = m.pop("object_table_columns")
        m["object_table"] = np.asarray(m["object_table"], dtype=np.float32).reshape(-1, columns).tolist() if columns else []
        m["failure"] = m["failure"] or None
    return m


# -- the standard types, from what the simulator knows -------------------------------------


def _header(t_ns: int, frame_id: str) -> dict:
    return {"stamp": {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}, "frame_id": frame_id}


def joint_state(t_ns: int, values: np.ndarray, names: list[str] | None = None) -> dict:
    """The state or the action (joint targets) as a JointState: the same joint names for
    both (the action's are the state's with ".target"), so they compare joint by joint."""
    names = list(STATE_NAMES) if names is None else names
    return {"header": _header(t_ns, BASE_FRAME), "name": names, "position": [float(v) for v in values], "velocity": [], "effort": []}


def camera_info(t_ns: int, camera: Calibration) -> dict:
    k = np.asarray(camera.intrinsics, dtype=float)
    return {
        "header": _header(t_ns, CAMERA_FRAME),
        "height": camera.height,
        "width": camera.width,
        "distortion_model": "plumb_bob",
        "d": [0.0] * 5,
        "k": k.ravel().tolist(),
        "r": np.eye(3).ravel().tolist(),
        "p": np.hstack([k, np.zeros((3, 1))]).ravel().tolist(),
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def camera_transform(t_ns: int, camera: Calibration) -> dict:
    """base -> the camera's optical frame (OpenCV axes), as a TFMessage."""
    x, y, z, w = quaternion(np.asarray(camera.rotation, dtype=float))
    tx, ty, tz = (float(v) for v in camera.position)
    return {
        "transforms": [
            {
                "header": _header(t_ns, BASE_FRAME),
                "child_frame_id": CAMERA_FRAME,
                "transform": {"translation": {"x": tx, "y": ty, "z": tz}, "rotation": {"x": x, "y": y, "z": z, "w": w}},
            }
        ]
    }


def quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (Shepperd's method: stable for every angle)."""
    trace = np.trace(r)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1], 0.25 * s * s]) / s
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.empty(4)
        q[i], q[j], q[k] = 0.25 * s, (r[j, i] + r[i, j]) / s, (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    q /= np.linalg.norm(q)
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])
