"""JSON Schemas for the MCAP logs.

The ``foxglove.*`` schemas follow Foxglove's published message definitions
(field names and types), so Foxglove shows the images, text and boxes natively;
the ``lcil.*`` schemas carry what a dataset needs that Foxglove has no type for.
"""

from __future__ import annotations

from lcil.scene.objects import OBJECT_TYPES, SIZES

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_COLOR = {
    "type": "object",
    "title": "foxglove.Color",
    "properties": {k: {"type": "number", "minimum": 0, "maximum": 1} for k in "rgba"},
}
_POINT2 = {"type": "object", "title": "foxglove.Point2", "properties": {"x": {"type": "number"}, "y": {"type": "number"}}}
_FLOATS = {"type": "array", "items": {"type": "number"}}

SCHEMAS: dict[str, dict] = {
    "foxglove.RawImage": {
        "title": "foxglove.RawImage",
        "description": "A raw image",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string", "description": "Frame of reference for the image"},
            "width": {"type": "integer", "minimum": 0},
            "height": {"type": "integer", "minimum": 0},
            "encoding": {"type": "string", "description": "Pixel encoding, e.g. rgb8"},
            "step": {"type": "integer", "minimum": 0, "description": "Bytes per row"},
            "data": {"type": "string", "contentEncoding": "base64", "description": "Pixel data"},
        },
    },
    "foxglove.CompressedVideo": {
        "title": "foxglove.CompressedVideo",
        "description": "A single frame of a compressed video bitstream",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string", "description": "Frame of reference for the video"},
            "data": {"type": "string", "contentEncoding": "base64", "description": "One H.264 access unit, Annex B"},
            "format": {"type": "string", "description": "Video format: h264"},
        },
    },
    "foxglove.Log": {
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "level": {
                "title": "foxglove.LogLevel",
                "description": "Log level: 0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal",
                "oneOf": [{"const": v} for v in range(6)],
            },
            "message": {"type": "string"},
            "name": {"type": "string", "description": "Process or node name"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
        },
    },
    "foxglove.ImageAnnotations": {
        "title": "foxglove.ImageAnnotations",
        "description": "Array of annotations for a 2D image",
        "type": "object",
        "properties": {
            "circles": {"type": "array", "items": {"type": "object"}},
            "points": {
                "type": "array",
                "items": {
                    "type": "object",
                    "title": "foxglove.PointsAnnotation",
                    "properties": {
                        "timestamp": _TIME,
                        "type": {"description": "0 unknown, 1 points, 2 line loop, 3 line strip, 4 line list"},
                        "points": {"type": "array", "items": _POINT2},
                        "outline_color": _COLOR,
                        "outline_colors": {"type": "array", "items": _COLOR},
                        "fill_color": _COLOR,
                        "thickness": {"type": "number", "minimum": 0},
                    },
                },
            },
            "texts": {
                "type": "array",
                "items": {
                    "type": "object",
                    "title": "foxglove.TextAnnotation",
                    "properties": {
                        "timestamp": _TIME,
                        "position": _POINT2,
                        "text": {"type": "string"},
                        "font_size": {"type": "number"},
                        "text_color": _COLOR,
                        "background_color": _COLOR,
                    },
                },
            },
        },
    },
    "lcil.Scene": {
        "title": "lcil.Scene",
        "description": "A table-top scene, the high-level command recorded in it, and the recording settings",
        "type": "object",
        "properties": {
            "scene": {
                "type": "object",
                "properties": {
                    "seed": {"type": ["integer", "null"]},
                    "split": {"type": "string"},
                    "objects": {
                        "type": "array",
                        "items": {
                            "type": "object",
                            "properties": {
                                "type": {"enum": list(OBJECT_TYPES)},
                                "color": {"type": "string"},
                                "x": {"type": "number", "description": "metres"},
                                "y": {"type": "number", "description": "metres"},
                                "yaw": {"type": "number", "description": "radians"},
                                "size": {"enum": list(SIZES), "description": "size class (lcil.scene.objects.SHAPES)"},
                            },
                        },
                    },
                },
            },
            "command": {"type": "string"},
            "command_paraphrases": {
                "type": "array",
                "items": {"type": "string"},
                "description": "other wordings of the command, with the same sub-tasks",
            },
            "command_kind": {"enum": ["sorting", "kitting"]},
            "subtask_count": {"type": "integer"},
            "fps": {"type": "integer"},
            "robot_type": {"type": "string", "description": "LeRobot's robot_type of the recording"},
            "timeline_origin_ns": {"type": "integer", "description": "log time of the command's first frame"},
            "log_images": {"enum": ["h264", "raw"], "description": "the /camera/top channel's encoding"},
            "settings": {"type": "object"},
        },
    },
    "lcil.SubTask": {
        "title": "lcil.SubTask",
        "description": "One sub-task demonstration: instruction, labels and outcome",
        "type": "object",
        "properties": {
            "subtask_index": {"type": "integer"},
            "action": {"enum": ["pick", "place"]},
            "task": {"type": "string"},
            "canonical_task": {"type": "string"},
            "target_slot": {"type": "integer"},
            "target_mask": _FLOATS,
            "object_table": {"type": "array", "items": _FLOATS, "description": "slots of [class, x1, y1, x2, y2, px, py, size, turns, turn] (lcil.scene.object_table)"},
            "length": {"type": "integer", "description": "frames"},
            "success": {"type": "boolean"},
            "failure": {"type": ["string", "null"]},
            "image_height": {"type": "integer"},
            "image_width": {"type": "integer"},
        },
    },
    "lcil.RobotFrame": {
        "title": "lcil.RobotFrame",
        "description": "Robot state and the action taken at one control step",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "subtask_index": {"type": "integer"},
            "frame_index": {"type": "integer"},
            "state": {**_FLOATS, "description": "The Panda's 7 joint angles (rad) + the hand's width between the fingers (m)"},
            "action": {**_FLOATS, "description": "7 absolute joint position targets (rad) + the hand's width target (m)"},
        },
    },
}


def _require_all(schema: dict) -> dict:
    """Every object's properties are required (the writer always writes them all): readers
    that validate, such as strict JSON-schema decoders, can rely on each field."""
    if schema.get("type") == "object" and "properties" in schema:
        schema["required"] = list(schema["properties"])
        for value in schema["properties"].values():
            _require_all(value)
    if isinstance(schema.get("items"), dict):
        _require_all(schema["items"])
    return schema


for _schema in SCHEMAS.values():
    _require_all(_schema)
