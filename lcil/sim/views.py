"""Extra camera views beside the top-down one: a wrist camera on the Panda hand and a
front view across the table, the views LeRobot datasets of real arms usually carry.

They are for the dataset's video (``lcil record --cameras``); perception reads the
top camera alone. Each is added to the MJCF only when asked for, so a scene without
them compiles to the model it always did (the thesis world's frames stay identical).
"""

from __future__ import annotations

import numpy as np

VIEWS = ("wrist", "front")

# Wrist: on the side of the hand, 7 cm off its axis across the fingers' plane and 2 cm
# down from the flange, looking along the fingers and tilted in to the point 15 cm
# below the flange (5 cm past the fingertips), so what the hand grasps is centred.
WRIST_POS = np.array([0.07, 0.0, 0.02])
WRIST_LOOKS_AT = np.array([0.0, 0.0, 0.15])
WRIST_FOVY = 70.0
# Front: beyond the table's far edge, above it, looking back at the robot over the
# middle of the workspace.
FRONT_POS = np.array([1.35, 0.0, 0.75])
FRONT_LOOKS_AT = np.array([0.45, 0.0, 0.05])
FRONT_FOVY = 45.0


def look_at(position: np.ndarray, target: np.ndarray, right_hint: np.ndarray) -> np.ndarray:
    """MuJoCo ``xyaxes`` (image right, image up) of a camera at ``position`` looking at
    ``target`` (a camera looks along its -z), with image right as close to
    ``right_hint`` as the view allows."""
    forward = target - position
    forward = forward / np.linalg.norm(forward)
    right = right_hint - forward * float(right_hint @ forward)
    right = right / np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.concatenate([right, up])


def check_views(names) -> tuple[str, ...]:
    """The names as a tuple, each a known view at most once (else a ValueError naming it)."""
    names = tuple(names)
    unknown = [n for n in names if n not in VIEWS]
    if unknown:
        raise ValueError(f"unknown camera view {unknown[0]!r}; choose from {', '.join(VIEWS)} (the top camera is always on)")
    if len(set(names)) != len(names):
        raise ValueError(f"camera views listed twice: {', '.join(names)}")
    return names


def _mount(name: str) -> tuple[np.ndarray, np.ndarray, float]:
    """The view's position, MJCF ``xyaxes`` and vertical field of view, in the frame it
    is mounted in (the hand for the wrist camera, the world for the front one)."""
    position, target, fovy = (WRIST_POS, WRIST_LOOKS_AT, WRIST_FOVY) if name == "wrist" else (FRONT_POS, FRONT_LOOKS_AT, FRONT_FOVY)
    return position, look_at(position, target, np.array([0.0, 1.0, 0.0])), fovy


def add_views(arena, arm, names) -> dict[str, object]:
    """Add the cameras ``names`` to the arena (front) and the hand (wrist); their MJCF
    elements by name."""
    cameras = {}
    for name in check_views(names):
        position, xyaxes, fovy = _mount(name)
        # The wrist camera hangs on the panda_hand body, so it moves with the hand.
        parent = arm.tcp.parent if name == "wrist" else arena.mjcf_model.worldbody
        cameras[name] = parent.add("camera", name=name, pos=position, xyaxes=xyaxes, fovy=fovy)
    return cameras


def view_calibration(name: str, height: int, width: int):
    """The view's pinhole calibration (:class:`lcil.sim.camera.Calibration`): the front
    camera's pose in the robot's base frame; the wrist camera's in the frame of the
    hand it is mounted on (``panda_hand``), since it moves with it."""
    from lcil.sim.camera import opencv_calibration

    check_views([name])
    position, xyaxes, fovy = _mount(name)
    return opencv_calibration(width, height, fovy, position, xyaxes)
