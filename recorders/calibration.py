"""``meta/calibration.json``: each episode's camera intrinsics and pose, as the simulator knows them.

LeRobot's format has no slot for calibration; this file, keyed by camera feature and
episode index, is documented in the dataset card. Every episode of today's scenes
renders from the arena's fixed top camera; keying by episode keeps the file right
when scenes move the camera.
"""

from __future__ import annotations

import json
from pathlib import Path

from lcil.sim.camera import top_camera

CALIBRATION_FILE = "meta/calibration.json"


def calibration(info: dict) -> dict:
    """The calibration document for a dataset with LeRobot metadata ``info``."""
    cameras = {}
    for key, feature in info["features"].items():
        if feature["dtype"] not in ("video", "image"):
            continue
        height, width = int(feature["shape"][0]), int(feature["shape"][1])
        entry = top_camera(height, width).to_dict()
        cameras[key] = {str(e): entry for e in range(int(info["total_episodes"]))}
    return {
        "frame": "robot base (the Panda's link0 at the world origin): x forward, y left, z up; metres",
        "camera_axes": "OpenCV: x right, y down, z along the view",
        "intrinsics": "pixels: (column, row) = K (x/z, y/z, 1) for a point (x, y, z) in the camera frame",
        "base_from_camera": "4x4 pose: a camera-frame point p maps to the base frame as R p + t",
        "cameras": cameras,
    }


def write_calibration(root: Path) -> Path:
    root = Path(root)
    info = json.loads((root / "meta" / "info.json").read_text())
    path = root / CALIBRATION_FILE
    path.write_text(json.dumps(calibration(info), indent=1))
    return path
