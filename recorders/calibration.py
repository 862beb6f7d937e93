"""``meta/calibration.json``: each episode's camera intrinsics and pose, as the simulator knows them.

LeRobot's format has no slot for calibration; this file, keyed by camera feature and
episode index, is documented in the dataset card. An episode of the thesis world
renders from the arena's top camera at its nominal pose; a varied world's camera axis
moves it per scene (``meta/world.json``), and its entry gives that pose. The extra
views (``--cameras``) keep their mounts in every world: the front camera's pose is in
the base frame, the wrist camera's in the hand's frame (it moves with the hand).
"""

from __future__ import annotations

import json
from pathlib import Path

from lcil.scene.world import WorldSpec
from lcil.sim.camera import scene_camera
from lcil.sim.views import VIEWS, view_calibration
from recorders.lerobot_sink import view_key
from recorders.world_meta import episode_worlds

CALIBRATION_FILE = "meta/calibration.json"


def calibration(info: dict, worlds: list[dict | None] | None = None) -> dict:
    """The calibration document for a dataset with LeRobot metadata ``info`` and
    per-episode worlds ``worlds`` (None: every episode in the thesis world)."""
    cameras = {}
    views = {view_key(v): v for v in VIEWS}
    episodes = int(info["total_episodes"])
    worlds = worlds or [None] * episodes
    for key, feature in info["features"].items():
        if feature["dtype"] not in ("video", "image"):
            continue
        height, width = int(feature["shape"][0]), int(feature["shape"][1])
        view = views.get(key)
        if view is not None:  # an extra view: the same mount in every world
            entry = view_calibration(view, height, width).to_dict()
            if view == "wrist":
                pose = entry.pop("base_from_camera")
                entry = {"mounted_on": "panda_hand", **entry, "hand_from_camera": pose}
            cameras[key] = {str(e): entry for e in range(episodes)}
            continue
        nominal = scene_camera(height, width).to_dict()
        cameras[key] = {
            str(e): nominal if not (w and w.get("camera")) else scene_camera(height, width, WorldSpec.from_dict(w)).to_dict()
            for e, w in zip(range(episodes), worlds)
        }
    return {
        "frame": "robot base (the Panda's link0 at the world origin): x forward, y left, z up; metres",
        "camera_axes": "OpenCV: x right, y down, z along the view",
        "intrinsics": "pixels: (column, row) = K (x/z, y/z, 1) for a point (x, y, z) in the camera frame",
        "base_from_camera": "4x4 pose: a camera-frame point p maps to the base frame as R p + t",
        "hand_from_camera": (
            "the wrist camera's 4x4 pose in the frame of the panda_hand body it moves with; its pose in the base "
            "frame at a frame is base_from_hand (the Panda's forward kinematics at observation.state's joint "
            "angles) times hand_from_camera"
        ),
        "cameras": cameras,
    }


def write_calibration(root: Path) -> Path:
    root = Path(root)
    info = json.loads((root / "meta" / "info.json").read_text())
    path = root / CALIBRATION_FILE
    path.write_text(json.dumps(calibration(info, episode_worlds(root, int(info["total_episodes"]))), indent=1))
    return path
