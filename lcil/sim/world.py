"""A scene's look (:class:`lcil.scene.world.WorldSpec`) applied to the arena's MJCF
before it is compiled: the lights, the table's colour and texture, the camera's pose,
the shadows. Objects take their shades and the distractors are built in
:class:`lcil.sim.table_top.TableTop`.
"""

from __future__ import annotations

import numpy as np

from lcil.sim.camera import camera_pose

# The thesis world's lights (lcil/sim/arena.xml) give a horizontal surface about 1.3
# of diffuse light, most of it from the headlight, which shines along the view and so
# casts no visible shading. A varied world moves most of it into the key light, whose
# direction then matters: at intensity 1, 0.95 from straight above, 0.75 from 40 deg.
HEAD_AMBIENT, HEAD_DIFFUSE, KEY_DIFFUSE = 0.25, 0.1, 0.9
SHADOW_MAP = 1024  # texels; shadows cost rendering time (BENCHMARKS.md)
# The light's shadow frustum as a fraction of the model's extent (MuJoCo's default 1
# spreads the map over the parked spare cups too: hatched acne at the image's edge).
SHADOW_CLIP = 0.5


def apply_world(arena, world) -> None:
    """Change ``arena`` (:class:`lcil.sim.entities.TableArena`) to look like ``world``."""
    if world is None:
        return
    root = arena.mjcf_model
    if world.lighting is not None:
        light = world.lighting
        tint = np.array(light.rgb) * light.intensity
        headlight = root.visual.headlight
        headlight.ambient = tint * HEAD_AMBIENT
        headlight.diffuse = tint * HEAD_DIFFUSE
        key = root.find("light", "key")
        key.dir = light.direction
        key.diffuse = tint * KEY_DIFFUSE
        key.castshadow = light.shadows
        root.visual.quality.shadowsize = SHADOW_MAP if light.shadows else 0
        root.visual.map.shadowclip = SHADOW_CLIP
    if world.table is not None:
        _table(root, world.table)
    if world.camera is not None:
        position, axes = camera_pose(world.camera)
        camera = arena.top_camera
        camera.pos = position
        camera.xyaxes = np.concatenate([axes[:, 0], axes[:, 1]])


def _table(root, look) -> None:
    texture = root.find("texture", "grid")
    rgb = np.array(look.rgb)
    darker = np.clip(rgb * 0.88, 0.0, 1.0)
    texture.rgb1 = rgb
    texture.rgb2 = darker
    texture.mark = "none"
    if look.texture in ("plain", "speckle", "grid"):
        texture.builtin = "flat"
        texture.rgb2 = rgb
    elif look.texture == "checker":
        texture.builtin = "checker"
    elif look.texture == "gradient":
        texture.builtin = "gradient"
        texture.rgb2 = np.clip(rgb * 0.7, 0.0, 1.0)
    else:
        raise ValueError(f"unknown table texture {look.texture!r}")
    if look.texture == "speckle":
        texture.mark, texture.random, texture.markrgb = "random", 0.04, np.clip(rgb * 0.75, 0.0, 1.0)
    if look.texture == "grid":
        texture.mark, texture.markrgb = "edge", np.clip(rgb * 0.7, 0.0, 1.0)
    root.find("material", "table").texrepeat = [look.repeat, look.repeat]
