"""dm_control composer entities: the table arena, the graspables and bins (the robot: :mod:`lcil.sim.panda`).

The arena is an MJCF file beside this module; cups, blocks, cylinders and bins are
generated here because their geometry follows :data:`lcil.scene.objects.SHAPES`.
"""

from __future__ import annotations

import math
import os

from dm_control import composer, mjcf

from lcil.scene.objects import (
    BIN_WALL_THICKNESS,
    COLORS,
    CUP_BOTTOM_THICKNESS,
    CUP_WALL_SEGMENTS,
    CUP_WALL_THICKNESS,
    DEFAULT_SIZE,
    SHAPES,
    ObjectSpec,
)

# Solid shapes are light (a painted foam or balsa block, ~0.06 kg at the large size):
# the pads hold them by their top 2 cm, as they hold a cup.
SOLID_DENSITY = 300

_HERE = os.path.dirname(__file__)


def _rgba(color: str, rgb: tuple[float, float, float] | None = None) -> tuple[float, float, float, float]:
    """The palette's colour, or ``rgb`` (a shade of it, :mod:`lcil.scene.world`)."""
    return (*(COLORS[color] if rgb is None else rgb), 1.0)


class TableArena(composer.Arena):
    """The table, lights, global physics settings and the top-down camera."""

    def _build(self, name: str | None = None) -> None:
        super()._build(name=name, xml_path=os.path.join(_HERE, "arena.xml"))
        self.top_camera = self._mjcf_root.find("camera", "top")


class Cup(composer.Entity):
    """An open cup: a bottom disc and a ring of wall boxes that start above the disc."""

    def _build(self, color: str, name: str = "cup", rgb: tuple[float, float, float] | None = None,
               size: str = DEFAULT_SIZE["cup"]) -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        self._mjcf_root.compiler.angle = "radian"
        body = self._mjcf_root.worldbody
        rgba = _rgba(color, rgb)
        shape = SHAPES[("cup", size)]
        radius, height = shape.half_x, shape.height
        half_bottom = CUP_BOTTOM_THICKNESS / 2
        body.add(
            "geom",
            name="bottom",
            type="cylinder",
            size=[radius, half_bottom],
            pos=[0, 0, half_bottom],
            rgba=rgba,
            density=800,
        )
        # Wall boxes overlap slightly at the seams so the ring has no gaps.
        wall_z0 = CUP_BOTTOM_THICKNESS + 0.001
        half_h = (height - wall_z0) / 2
        r_mid = radius - CUP_WALL_THICKNESS / 2
        half_w = r_mid * math.tan(math.pi / CUP_WALL_SEGMENTS) * 1.08
        for k in range(CUP_WALL_SEGMENTS):
            a = 2 * math.pi * k / CUP_WALL_SEGMENTS
            body.add(
                "geom",
                name=f"wall{k}",
                type="box",
                size=[CUP_WALL_THICKNESS / 2, half_w, half_h],
                pos=[r_mid * math.cos(a), r_mid * math.sin(a), wall_z0 + half_h],
                euler=[0, 0, a],
                rgba=rgba,
                density=800,
            )

    @property
    def mjcf_model(self):
        return self._mjcf_root


class Solid(composer.Entity):
    """A solid graspable: a block (a box, its long side along x) or a standing cylinder."""

    def _build(self, obj_type: str, color: str, size: str, name: str = "solid",
               rgb: tuple[float, float, float] | None = None) -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        shape = SHAPES[(obj_type, size)]
        half_h = shape.height / 2
        extent = [shape.half_x, half_h] if shape.round else [shape.half_x, shape.half_y, half_h]
        self._mjcf_root.worldbody.add(
            "geom", name="body", type="cylinder" if shape.round else "box", size=extent, pos=[0, 0, half_h],
            rgba=_rgba(color, rgb), density=SOLID_DENSITY,
        )

    @property
    def mjcf_model(self):
        return self._mjcf_root


def graspable(obj: ObjectSpec, name: str, rgb: tuple[float, float, float] | None = None) -> composer.Entity:
    """The entity for a graspable scene object, at its size."""
    if obj.type == "cup":
        return Cup(obj.color, name=name, rgb=rgb, size=obj.size)
    return Solid(obj.type, obj.color, obj.size, name=name, rgb=rgb)


class Bin(composer.Entity):
    """An open square bin, fixed to the table: four walls, the table is its floor."""

    def _build(self, color: str, name: str = "bin", rgb: tuple[float, float, float] | None = None,
               size: str = DEFAULT_SIZE["bin"]) -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        self._mjcf_root.compiler.angle = "radian"
        body = self._mjcf_root.worldbody
        rgba = _rgba(color, rgb)
        shape = SHAPES[("bin", size)]
        inner, outer = shape.inner_half, shape.half_x
        half_t = BIN_WALL_THICKNESS / 2
        half_h = shape.height / 2
        centre = inner + half_t
        for k, (x, y, sx, sy) in enumerate(
            [
                (centre, 0, half_t, outer),
                (-centre, 0, half_t, outer),
                (0, centre, inner, half_t),
                (0, -centre, inner, half_t),
            ]
        ):
            body.add("geom", name=f"wall{k}", type="box", size=[sx, sy, half_h], pos=[x, y, half_h], rgba=rgba)
        # Visual floor a shade darker than the walls; no collision (cups stand on the table).
        floor_rgba = tuple(0.8 * v for v in rgba[:3]) + (1.0,)
        body.add(
            "geom",
            name="floor",
            type="box",
            size=[inner, inner, 0.0005],
            pos=[0, 0, 0.0005],
            rgba=floor_rgba,
            contype=0,
            conaffinity=0,
        )

    @property
    def mjcf_model(self):
        return self._mjcf_root


class Distractor(composer.Entity):
    """Clutter no command names (:class:`lcil.scene.world.Distractor`), fixed to the table
    like a bin: the arm can touch it, nothing moves it."""

    def _build(self, spec, name: str = "distractor") -> None:
        self._mjcf_root = mjcf.RootElement(model=name)
        body = self._mjcf_root.worldbody
        h, rgba = spec.half_size, (*spec.rgb, 1.0)
        shapes = {
            "box": dict(type="box", size=[h, h, spec.height / 2], pos=[0, 0, spec.height / 2]),
            "cylinder": dict(type="cylinder", size=[h, spec.height / 2], pos=[0, 0, spec.height / 2]),
            "sphere": dict(type="sphere", size=[h], pos=[0, 0, h]),
            # lying on its side along x: radius 0.6 h, the round ends reaching 1.6 h
            "capsule": dict(type="capsule", size=[0.6 * h, h], pos=[0, 0, 0.6 * h], quat=[0.7071068, 0, 0.7071068, 0]),
            "ellipsoid": dict(type="ellipsoid", size=[1.6 * h, h, 0.7 * h], pos=[0, 0, 0.7 * h]),
        }
        body.add("geom", name="shape", rgba=rgba, **shapes[spec.shape])

    @property
    def mjcf_model(self):
        return self._mjcf_root
