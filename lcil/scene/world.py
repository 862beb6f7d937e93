"""How a scene looks: lighting, table, camera, clutter and shades, drawn per scene seed.

Two presets. ``thesis`` is the world everything was tuned in (one light, a grey
checked table, the camera at its nominal pose, nothing on the table but the named
objects, the palette's exact colours): its scenes carry no :class:`WorldSpec`, so
they compile exactly as before. ``varied`` randomises every axis; ``--axis A`` keeps
one of them (the others at the thesis values). The shade of each object's colour is
jittered inside its colour name on every look axis; the object axes (shapes, crowd)
alone change what is on the table, not how it looks.

Each axis draws from a random stream of its own (``[seed, split, 6, axis]``), so an
axis's values do not depend on which other axes are on, and the layout and the
command stay those of the thesis world: scene ``s`` under ``--axis lighting`` is
scene ``s`` of the thesis world under another light, a like-for-like pair.

Generalisation: for every axis some values are held out. The training split never
draws them; the evaluation split draws each held-out parameter half the time, and
the spec lists which parameters took a held-out value (``WorldSpec.unseen``).

Why not ``composer.variation``: its variators draw when a composer task initialises
an episode. lcil compiles one fixed MJCF per scene (:class:`lcil.sim.table_top.TableTop`)
and needs the look before anything is compiled: distractors are part of the layout,
the recorder writes the parameters beside each episode, and a scene's look must be
reproducible from its seed without a simulator. The simulator applies the values
(:mod:`lcil.sim.world`).
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lcil.scene.look import CameraJitter, Distractor, Lighting, TableLook, WorldSpec, kelvin_rgb

# The look's data types live in lcil.scene.look (the scene description reads them back).
__all__ = ["AXES", "LOOK_AXES", "OBJECT_AXES", "ALL_AXES", "AXIS_CHOICES", "WORLDS", "SHAPES_STREAM", "WorldConfig", "sample_world", "in_world", "workspace_in_view",
           "describe_values", "CameraJitter", "Distractor", "Lighting", "TableLook", "WorldSpec", "kelvin_rgb"]

from lcil.scene.objects import COLORS, SPLITS, WORKSPACE_X, WORKSPACE_Y, ObjectSpec, SceneError, point_to_bin_distance

# How a scene looks: the layout and the command stay the thesis world's.
LOOK_AXES: tuple[str, ...] = ("lighting", "table", "camera", "clutter")
# What is on the table: the objects change, so the layout is drawn anew
# (:func:`lcil.scene.sampler.sample_scene`). ``shapes``: the cups, blocks and cylinders
# of :data:`lcil.scene.objects.SHAPES` in two sizes, bins in two sizes. ``crowd``: 7-10
# objects where the thesis's scenes hold at most 6 (:data:`lcil.scene.sampler.CROWD_OBJECTS`).
OBJECT_AXES: tuple[str, ...] = ("shapes", "crowd")
AXES: tuple[str, ...] = (*LOOK_AXES, *OBJECT_AXES)
# What ``--axis all`` and the ``varied`` preset turn on: every axis, the looks and the
# objects together (the learned detector reads the shapes from the depth image).
ALL_AXES: tuple[str, ...] = AXES
WORLDS: tuple[str, ...] = ("thesis", "varied")
# ``--axis looks``: the look axes together on the thesis's objects (the world table's
# looks row, and recordings whose every column the thesis world's policy reads).
AXIS_CHOICES: tuple[str, ...] = (*AXES, "looks", "all")
_STREAM = 6  # the scene seed's stream index for the world (0-5 are the layout, command, paraphrases, prefill)
_SHADE_STREAM = 4  # the shade jitter's own sub-stream (0-3: the look axes)
SHAPES_STREAM = 5  # the shapes axis's (which type and size each object is)


@dataclass(frozen=True)
class WorldConfig:
    """A preset and the axes it randomises."""

    name: str = "thesis"
    axes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.name not in WORLDS:
            raise SceneError(f"unknown world {self.name!r}; choose from {', '.join(WORLDS)}")
        unknown = [a for a in self.axes if a not in AXES]
        if unknown:
            raise SceneError(f"unknown world axis {unknown[0]!r}; choose from {', '.join(AXIS_CHOICES)}")
        if self.name == "thesis" and self.axes:
            raise SceneError("the thesis world has no axes to vary: use --world varied with --axis")

    @classmethod
    def preset(cls, name: str = "thesis", axis: str | None = None) -> WorldConfig:
        """``thesis``, or ``varied`` with one axis (``axis``), the look axes ("looks") or
        all of them (None / "all")."""
        if name not in WORLDS:
            raise SceneError(f"unknown world {name!r}; choose from {', '.join(WORLDS)}")
        if axis is not None and axis not in AXIS_CHOICES:
            raise SceneError(f"unknown world axis {axis!r}; choose from {', '.join(AXIS_CHOICES)}")
        if name == "thesis":
            if axis not in (None,):
                raise SceneError(f"--axis {axis} needs --world varied (the thesis world varies nothing)")
            return cls()
        if axis == "looks":
            return cls("varied", LOOK_AXES)
        return cls("varied", ALL_AXES if axis in (None, "all") else (axis,))

    @property
    def label(self) -> str:
        if self.name == "thesis":
            return "thesis"
        return "varied" if self.axes == ALL_AXES else f"varied/{'+'.join(self.axes)}"

    @property
    def shapes(self) -> bool:
        """Whether the table holds the shapes axis's objects."""
        return "shapes" in self.axes

    @property
    def crowd(self) -> bool:
        """Whether the table holds the crowd axis's 7-10 objects."""
        return "crowd" in self.axes

    @property
    def new_objects(self) -> bool:
        """Whether an object axis is on: the sampler draws the objects, not the thesis's layout."""
        return any(a in OBJECT_AXES for a in self.axes)


# --- the values each axis draws: (training range, held-out range) -----------------------

# Light: the key light's direction (elevation above the table, azimuth about it),
# the brightness of key and head light together, and the colour temperature.
ELEVATION_DEG = ((50.0, 90.0), (35.0, 50.0))
INTENSITY = ((0.75, 1.3), (0.55, 0.75))  # times the thesis world's light; dim light held out
KELVIN = ((4500.0, 7500.0), (3000.0, 4500.0))  # warm light held out
SHADOW_CHANCE = 0.5

# Table: a colour and a texture. Woods, beiges and greys in training; cool, tinted
# tops (grey-green felt, blue-grey laminate) and two textures held out.
TABLE_TEXTURES = (("plain", "checker", "speckle"), ("grid", "gradient"))
TABLE_HUE_DEG = ((15.0, 50.0), (150.0, 230.0))
TABLE_SATURATION = ((0.0, 0.3), (0.1, 0.3))
TABLE_VALUE = (0.35, 0.85)

# Camera pose jitter about the nominal top-down view (metres, degrees), per
# component: the training split draws within the inner half of each bound, the
# held-out values lie in the outer half. The image is 0.80 m wide at the table
# against a 0.72 m wide workspace (9 px to spare each side at 240x320), so shifts
# and tilts across the image (dy, roll) stay small, and a pose that loses the
# workspace's edge is redrawn (:func:`workspace_in_view`).
CAMERA_BOUNDS = {"dx": 0.03, "dy": 0.006, "dz": 0.04, "pitch_deg": 3.0, "roll_deg": 0.4, "yaw_deg": 4.0}

# Clutter: 1-3 distractors per scene that no command names; boxes, balls and lying
# capsules in training, standing cylinders and ellipsoids held out. Colours neutral
# or one of the objects' colour names; in-between hues (pink, teal, lime) held out.
# Where the shapes axis is on too, a box or a standing cylinder in an object's colour
# would be a block or a cylinder that no command names (no camera tells them apart):
# there the distractors are round only, balls and capsules, ellipsoids held out.
CLUTTER_COUNT = (1, 3)
CLUTTER_SHAPES = (("box", "sphere", "capsule"), ("cylinder", "ellipsoid"))
CLUTTER_SHAPES_BESIDE_SHAPES = (("sphere", "capsule"), ("ellipsoid",))
CLUTTER_HALF_SIZE = (0.015, 0.03)  # footprint half-extent, metres
# Heights of the round shapes in half-sizes: a ball, a capsule lying on its side
# (radius 0.6), an ellipsoid (semi-axes 1.6, 1, 0.7). Boxes and cylinders: 2-6 cm.
ROUND_HEIGHT = {"sphere": 2.0, "capsule": 1.2, "ellipsoid": 1.4}
NEUTRAL_COLOURS = {"white": (0.92, 0.92, 0.9), "grey": (0.5, 0.5, 0.52), "black": (0.08, 0.08, 0.08), "brown": (0.45, 0.3, 0.18)}
HELD_OUT_COLOURS = {"pink": (0.95, 0.45, 0.7), "teal": (0.1, 0.62, 0.6), "lime": (0.6, 0.85, 0.15)}
CLUTTER_CUP_GAP = 0.045  # distractor edge to a cup's axis: the open pads reach 5.2 cm, less the cup's own 2.5
CLUTTER_BIN_GAP = 0.035  # distractor edge to a bin's outer wall
CLUTTER_GAP = 0.02  # between distractors

# Shade: each object's colour in HSV about the palette's: hue shift (degrees) and
# saturation and value factors.
SHADE_HUE_DEG = ((0.0, 4.0), (4.0, 8.0))  # |shift|
SHADE_FACTOR = ((0.85, 1.0), (0.7, 0.85))


@dataclass
class _Draw:
    """Draws from one axis's stream, holding out values on the training split."""

    rng: np.random.Generator
    split: str
    axis: str
    unseen: list[str] = field(default_factory=list)

    def held_out(self, name: str) -> bool:
        if self.split != "eval" or self.rng.random() >= 0.5:
            return False
        self.unseen.append(f"{self.axis}.{name}")
        return True

    def uniform(self, name: str, ranges: tuple[tuple[float, float], tuple[float, float]]) -> float:
        return float(self.rng.uniform(*ranges[1 if self.held_out(name) else 0]))

    def choice(self, name: str, options: tuple[tuple, tuple]):
        values = options[1 if self.held_out(name) else 0]
        return values[int(self.rng.integers(len(values)))]


def _axis_draw(seed: int, split: str, axis: int, name: str) -> _Draw:
    return _Draw(np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS[split], _STREAM, axis])), split, name)


def sample_world(config: WorldConfig, objects: tuple[ObjectSpec, ...], seed: int, split: str = "train") -> WorldSpec | None:
    """The look of scene ``seed`` with ``objects`` on its table; None in the thesis world."""
    if config.name == "thesis":
        return None
    unseen: list[str] = []
    parts: dict[str, Any] = {}
    for k, axis in enumerate(LOOK_AXES):
        if axis not in config.axes:
            continue
        draw = _axis_draw(seed, split, k, axis)
        if axis == "clutter":
            parts[axis] = _clutter(draw, objects, CLUTTER_SHAPES_BESIDE_SHAPES if config.shapes else CLUTTER_SHAPES)
        else:
            parts[axis] = {"lighting": _lighting, "table": _table, "camera": _camera}[axis](draw, objects)
        unseen += draw.unseen
    shades: tuple = ()
    if parts:  # the shade jitter goes with the look axes; an object axis alone keeps the thesis's colours
        shade_draw = _axis_draw(seed, split, _SHADE_STREAM, "shade")
        shades = tuple(_shade(shade_draw, o.color) for o in objects)
        unseen += shade_draw.unseen
    return WorldSpec(
        config.name, config.axes, parts.get("lighting"), parts.get("table"), parts.get("camera"),
        parts.get("clutter", ()), shades, tuple(unseen),
    )


def in_world(scene, config: WorldConfig):
    """``scene`` (a :class:`lcil.scene.objects.SceneSpec` with its seed) as it looks in
    world ``config``: the same objects and command, the look drawn from its seed. The
    object axes (shapes, crowd) change the objects themselves: their scenes come from
    the sampler (``sample_scene(seed, SceneConfig(world=config))``), not from here."""
    from dataclasses import replace

    if scene.seed is None:
        raise SceneError("a scene needs its seed to be drawn in a world")
    if config.new_objects:
        raise SceneError(f"the {'+'.join(config.axes)} world draws its own objects: sample the scene with SceneConfig(world=...)")
    return replace(scene, world=sample_world(config, scene.objects, scene.seed, scene.split))


def _lighting(draw: _Draw, objects) -> Lighting:
    elevation = draw.uniform("elevation", ELEVATION_DEG)
    intensity = draw.uniform("intensity", INTENSITY)
    kelvin = draw.uniform("kelvin", KELVIN)
    return Lighting(float(draw.rng.uniform(0.0, 360.0)), elevation, intensity, kelvin, bool(draw.rng.random() < SHADOW_CHANCE))


def _table(draw: _Draw, objects) -> TableLook:
    held = draw.held_out("colour")
    hue = draw.rng.uniform(*TABLE_HUE_DEG[held]) / 360.0
    rgb = colorsys.hsv_to_rgb(hue, float(draw.rng.uniform(*TABLE_SATURATION[held])), float(draw.rng.uniform(*TABLE_VALUE)))
    return TableLook(tuple(round(v, 4) for v in rgb), draw.choice("texture", TABLE_TEXTURES), float(draw.rng.uniform(3.0, 8.0)))


def _camera(draw: _Draw, objects) -> CameraJitter:
    start = len(draw.unseen)
    for _ in range(100):
        del draw.unseen[start:]
        values = {}
        for name, bound in CAMERA_BOUNDS.items():
            inner = draw.rng.uniform(0.0, 0.5)
            magnitude = (0.5 + inner) if draw.held_out(name) else inner
            values[name] = float(bound * magnitude * draw.rng.choice((-1.0, 1.0)))
        jitter = CameraJitter(**values)
        if workspace_in_view(jitter):
            return jitter
    raise SceneError("no camera pose within the jitter's bounds keeps the workspace in view")


def workspace_in_view(jitter: CameraJitter, height: int = 240, width: int = 320, margin: float = 2.0) -> bool:
    """Whether the camera moved by ``jitter`` sees all of the workspace, up to a cup's rim,
    ``margin`` pixels inside a ``height`` x ``width`` image (4:3 by default; wider
    images see more). Shifts and tilts add up: one at its bound is safe alone, not
    every one at once, so combinations that lose the workspace's edge are redrawn."""
    from types import SimpleNamespace

    from lcil.scene.objects import CUP_HEIGHT
    from lcil.sim.camera import scene_camera  # the camera's geometry only: numpy, no simulator

    corners = np.array([[x, y, z] for x in WORKSPACE_X for y in WORKSPACE_Y for z in (0.0, CUP_HEIGHT)])
    uv = scene_camera(height, width, SimpleNamespace(camera=jitter)).project(corners)
    return bool((uv >= margin).all() and (uv[:, 0] <= width - margin).all() and (uv[:, 1] <= height - margin).all())


def _clutter(draw: _Draw, objects, shapes=CLUTTER_SHAPES) -> tuple[Distractor, ...]:
    n = int(draw.rng.integers(CLUTTER_COUNT[0], CLUTTER_COUNT[1] + 1))
    placed: list[Distractor] = []
    for _ in range(n):
        shape = draw.choice("shape", shapes)
        colour, rgb = _clutter_colour(draw)
        half = float(draw.rng.uniform(*CLUTTER_HALF_SIZE))
        height = float(draw.rng.uniform(0.02, 0.06)) if shape in ("box", "cylinder") else ROUND_HEIGHT[shape] * half
        for _ in range(200):
            d = Distractor(shape, colour, rgb, float(draw.rng.uniform(*WORKSPACE_X)), float(draw.rng.uniform(*WORKSPACE_Y)),
                           float(draw.rng.uniform(-math.pi, math.pi)), half, height)
            if _clutter_fits(d, objects, placed):
                placed.append(d)
                break
        # A table with no room left for this one keeps the distractors it has (a table
        # of three bins may have room for none: 1 of the 600 evaluation scenes).
    return tuple(placed)


def _clutter_colour(draw: _Draw) -> tuple[str, tuple[float, float, float]]:
    if draw.held_out("colour"):
        names = sorted(HELD_OUT_COLOURS)
        name = names[int(draw.rng.integers(len(names)))]
        return name, HELD_OUT_COLOURS[name]
    if draw.rng.random() < 0.5:
        names = sorted(NEUTRAL_COLOURS)
        name = names[int(draw.rng.integers(len(names)))]
        return name, NEUTRAL_COLOURS[name]
    names = sorted(COLORS)
    name = names[int(draw.rng.integers(len(names)))]
    return name, COLORS[name]


def _clutter_fits(d: Distractor, objects, placed) -> bool:
    r = d.reach
    if not (WORKSPACE_X[0] + r <= d.x <= WORKSPACE_X[1] - r and WORKSPACE_Y[0] + r <= d.y <= WORKSPACE_Y[1] - r):
        return False
    for o in objects:
        if o.graspable and math.hypot(d.x - o.x, d.y - o.y) < r + o.shape.radius + CLUTTER_CUP_GAP:
            return False
        if o.type == "bin" and point_to_bin_distance(d.x, d.y, o) < r + CLUTTER_BIN_GAP:
            return False
    return all(math.hypot(d.x - p.x, d.y - p.y) >= r + p.reach + CLUTTER_GAP for p in placed)


def _shade(draw: _Draw, colour: str) -> tuple[float, float, float]:
    held = draw.held_out(f"{colour}")
    h, s, v = colorsys.rgb_to_hsv(*COLORS[colour])
    shift = float(draw.rng.uniform(*SHADE_HUE_DEG[held])) * float(draw.rng.choice((-1.0, 1.0)))
    s *= float(draw.rng.uniform(*SHADE_FACTOR[held]))
    v *= float(draw.rng.uniform(*SHADE_FACTOR[held]))
    return tuple(round(c, 4) for c in colorsys.hsv_to_rgb((h + shift / 360.0) % 1.0, s, v))


def describe_values() -> dict[str, dict[str, Any]]:
    """Every axis's training and held-out values, for the dataset card and the docs."""
    return {
        "lighting": {"elevation_deg": ELEVATION_DEG, "intensity": INTENSITY, "kelvin": KELVIN, "shadows": f"on with chance {SHADOW_CHANCE}"},
        "table": {"hue_deg": TABLE_HUE_DEG, "saturation": TABLE_SATURATION, "texture": TABLE_TEXTURES},
        "camera": {k: (f"|v| <= {b / 2:g}", f"{b / 2:g} < |v| <= {b:g}") for k, b in CAMERA_BOUNDS.items()},
        "clutter": {"count": f"{CLUTTER_COUNT[0]}-{CLUTTER_COUNT[1]}", "shape": CLUTTER_SHAPES,
                    "shape_beside_the_shapes_axis": CLUTTER_SHAPES_BESIDE_SHAPES,
                    "colour": (("neutral", *sorted(NEUTRAL_COLOURS), "or a colour name"), tuple(sorted(HELD_OUT_COLOURS)))},
        "shade": {"hue_shift_deg": SHADE_HUE_DEG, "saturation_and_value_factor": SHADE_FACTOR},
    }
