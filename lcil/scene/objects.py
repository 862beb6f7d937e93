"""Scene objects as plain data: types, colours, class ids, sizes and scene descriptions.

Nothing here imports MuJoCo, so the parser, the policy and the dataset code can use
the same vocabulary cheaply. Lengths are metres, angles radians.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

# RGB in [0, 1]. Hues are spread around the colour wheel (red 0, orange 30, yellow 55,
# green 130, blue 225, purple 280 degrees) so colour segmentation can tell them apart
# under the scene's flat lighting.
COLORS: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.10, 0.10),
    "orange": (0.95, 0.50, 0.08),
    "yellow": (0.92, 0.82, 0.10),
    "green": (0.12, 0.65, 0.22),
    "blue": (0.12, 0.28, 0.85),
    "purple": (0.55, 0.20, 0.75),
}
COLOR_NAMES: tuple[str, ...] = tuple(COLORS)
# Class ids follow this order (:func:`class_id`): the thesis's cup and bin come first,
# so their ids (1-12) mean what they always have; the shapes axis adds the rest.
OBJECT_TYPES: tuple[str, ...] = ("cup", "bin", "block", "cylinder")
GRASPABLE_TYPES: tuple[str, ...] = ("cup", "block", "cylinder")
THESIS_TYPES: tuple[str, ...] = ("cup", "bin")
SIZES: tuple[str, ...] = ("small", "large")

DEFAULT_CUP_COLORS: tuple[str, ...] = ("red", "green", "blue", "yellow")
DEFAULT_BIN_COLORS: tuple[str, ...] = ("red", "green", "blue", "yellow")

# Cup: a thin bottom disc and a 12-sided wall of boxes. The wall starts above the
# disc so only the disc touches the table (walls touching it multiply contacts and
# cut simulation speed ~5x).
CUP_RADIUS = 0.025
CUP_HEIGHT = 0.065
CUP_WALL_SEGMENTS = 12
CUP_WALL_THICKNESS = 0.004
CUP_BOTTOM_THICKNESS = 0.004

# Bin: four walls around a 2 x 2 grid of cup-sized slots, so placed cups stand side
# by side instead of stacking. The floor is the table itself (a cup standing on a
# plane gets several contacts; on a thin box it would get one and wobble).
BIN_INNER_HALF = 0.075
BIN_WALL_THICKNESS = 0.006
BIN_WALL_HEIGHT = 0.04
BIN_OUTER_HALF = BIN_INNER_HALF + BIN_WALL_THICKNESS
BIN_SLOT_OFFSET = BIN_INNER_HALF / 2  # slot centres at (+-o, +-o) in the bin frame
BIN_CAPACITY = 4

# Reachable table region for object footprints (robot base at the origin, facing +x).
# The shapes axis's objects (:data:`SHAPES`): a second cup, a solid cylinder and a
# rectangular block in two sizes each, and a larger bin. Every graspable stands at least
# 6 cm tall, so the hand holds it above a bin's 4 cm walls as it holds the thesis's cup.
LARGE_BIN_INNER_HALF = 0.09

WORKSPACE_X = (0.30, 0.68)
WORKSPACE_Y = (-0.36, 0.36)


# Independent random streams per split: "train" scene 5 and "eval" scene 5 differ,
# so evaluation scenes never repeat a training scene, whatever seeds are chosen.
SPLITS = {"train": 0, "eval": 1}


class SceneError(ValueError):
    """A scene description or scene request that cannot be built."""


@dataclass(frozen=True)
class Shape:
    """One object type at one size, in its body frame (origin at the bottom centre).

    ``half_x`` / ``half_y``: the footprint's half extents (a round object's radius
    both; a block's long side along x); ``height``: its top above the table (a bin's
    walls); ``inner_half``: a bin's inside half-width (0 for a graspable).
    """

    half_x: float
    half_y: float
    height: float
    round: bool
    inner_half: float = 0.0

    @property
    def radius(self) -> float:
        """A circle about the origin that holds the footprint at any yaw."""
        return self.half_x if self.round else math.hypot(self.half_x, self.half_y)

    @property
    def width(self) -> float:
        """The extent the hand closes across: a round object's diameter, a block's short side."""
        return 2 * min(self.half_x, self.half_y)

    @property
    def turns(self) -> bool:
        """Whether a grasp follows the object's yaw: a graspable that is not round (a
        block). A round one closes the same way at any yaw; a bin is not grasped."""
        return not self.round and not self.inner_half

    @property
    def slot_offset(self) -> float:
        """A bin's slot centres at (+-o, +-o) in its frame."""
        return self.inner_half / 2

    def outline(self) -> np.ndarray:
        """Points on its outer surface in its body frame, (N, 3), for bounding boxes: a
        round object's foot and rim circles, a block's or a bin's eight corners."""
        if self.round:
            a = np.linspace(0, 2 * math.pi, 24, endpoint=False)
            ring = np.stack([self.half_x * np.cos(a), self.half_x * np.sin(a)], axis=1)
            return np.concatenate(
                [np.column_stack([ring, np.zeros(len(a))]), np.column_stack([ring, np.full(len(a), self.height)])]
            )
        hx, hy = self.half_x, self.half_y
        return np.array([[sx * hx, sy * hy, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, self.height)])


SHAPES: dict[tuple[str, str], Shape] = {
    ("cup", "large"): Shape(CUP_RADIUS, CUP_RADIUS, CUP_HEIGHT, True),  # the thesis's cup
    ("cup", "small"): Shape(0.021, 0.021, 0.060, True),
    ("cylinder", "small"): Shape(0.018, 0.018, 0.060, True),
    ("cylinder", "large"): Shape(0.024, 0.024, 0.065, True),
    ("block", "small"): Shape(0.0225, 0.015, 0.060, False),
    ("block", "large"): Shape(0.030, 0.019, 0.065, False),
    ("bin", "small"): Shape(BIN_OUTER_HALF, BIN_OUTER_HALF, BIN_WALL_HEIGHT, False, BIN_INNER_HALF),  # the thesis's bin
    ("bin", "large"): Shape(
        LARGE_BIN_INNER_HALF + BIN_WALL_THICKNESS, LARGE_BIN_INNER_HALF + BIN_WALL_THICKNESS, BIN_WALL_HEIGHT, False,
        LARGE_BIN_INNER_HALF,
    ),
}
def grasp_turns(obj_type: str) -> bool:
    """:attr:`Shape.turns` of a type (the same at either size)."""
    return SHAPES[(obj_type, "small")].turns


# The size an object has where a scene description names none: the thesis's cup and
# bin as they always were (a scene file written before sizes existed reads the same).
DEFAULT_SIZE: dict[str, str] = {"cup": "large", "bin": "small", "block": "large", "cylinder": "large"}


def check_size(size: str) -> str:
    """Return ``size`` if it is a known size class, else raise a SceneError naming it."""
    if size not in SIZES:
        raise SceneError(f"unknown size {size!r}; known sizes: {', '.join(SIZES)}")
    return size


def check_color(color: str, allowed: tuple[str, ...] = COLOR_NAMES) -> str:
    """Return ``color`` if it is a known colour, else raise a SceneError naming it."""
    if color not in allowed:
        raise SceneError(f"unknown colour {color!r}; known colours: {', '.join(allowed)}")
    return color


def class_id(obj_type: str, color: str | None) -> int:
    """The object class id written in object tables: 1 + type * n_colours + colour.

    0 marks an empty slot. Red cup = 1, ..., purple cup = 6, red bin = 7, ...
    """
    if obj_type not in OBJECT_TYPES:
        raise SceneError(f"unknown object type {obj_type!r}; known types: {', '.join(OBJECT_TYPES)}")
    check_color(color)
    return 1 + OBJECT_TYPES.index(obj_type) * len(COLOR_NAMES) + COLOR_NAMES.index(color)


def decode_class(cid: int) -> tuple[str, str] | None:
    """Inverse of :func:`class_id`; None for the empty class 0."""
    cid = int(round(cid))
    if cid == 0:
        return None
    if not 1 <= cid <= len(OBJECT_TYPES) * len(COLOR_NAMES):
        raise SceneError(f"class id {cid} is out of range")
    t, c = divmod(cid - 1, len(COLOR_NAMES))
    return OBJECT_TYPES[t], COLOR_NAMES[c]


class Coloured:
    """What a ``type`` + ``color`` object (scene object, detection) says about itself."""

    type: str
    color: str

    @property
    def class_id(self) -> int:
        return class_id(self.type, self.color)

    @property
    def label(self) -> str:
        return f"{self.color} {self.type}"


@dataclass(frozen=True)
class ObjectSpec(Coloured):
    """One object on the table: its type, colour, planar pose (x, y, yaw) and size class
    (empty: the type's :data:`DEFAULT_SIZE`)."""

    type: str
    color: str
    x: float
    y: float
    yaw: float = 0.0
    size: str = ""

    def __post_init__(self) -> None:
        class_id(self.type, self.color)  # validates type and colour
        object.__setattr__(self, "size", check_size(self.size or DEFAULT_SIZE[self.type]))

    @property
    def shape(self) -> Shape:
        return SHAPES[(self.type, self.size)]

    @property
    def graspable(self) -> bool:
        """What the hand picks up (every type but the bin)."""
        return self.type in GRASPABLE_TYPES

    def bin_slot_xy(self, slot: int) -> tuple[float, float]:
        """World xy of slot 0..3 of this bin (2 x 2 grid in the bin's frame)."""
        if self.type != "bin":
            raise SceneError(f"{self.label} has no slots")
        o = self.shape.slot_offset
        sx = o * (1 if slot in (0, 1) else -1)
        sy = o * (1 if slot in (0, 2) else -1)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * sx - s * sy, self.y + s * sx + c * sy

    def holds(self, x: float, y: float) -> bool:
        """(x, y) lies inside this bin's walls, seen from above."""
        if self.type != "bin":
            return False
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.x, y - self.y
        return max(abs(c * dx + s * dy), abs(-s * dx + c * dy)) < self.shape.inner_half


@dataclass(frozen=True)
class SceneSpec:
    """A complete table-top scene: what to build and where, plus where it came from."""

    objects: tuple[ObjectSpec, ...]
    seed: int | None = None
    split: str = "train"
    extra: dict[str, Any] = field(default_factory=dict, compare=False)
    # How the scene looks (lcil.scene.look.WorldSpec); None: the thesis world.
    world: Any = None

    @property
    def graspables(self) -> list[int]:
        """The objects the hand can pick up: the cups (and the shapes axis's blocks and cylinders)."""
        return [i for i, o in enumerate(self.objects) if o.graspable]

    @property
    def bins(self) -> list[int]:
        return [i for i, o in enumerate(self.objects) if o.type == "bin"]

    @property
    def loose_graspables(self) -> list[int]:
        """The graspables on the table outside every bin: what a command can move (a cup
        a scene starts with inside a bin is that bin's contents)."""
        bins = [self.objects[i] for i in self.bins]
        return [i for i in self.graspables if not any(b.holds(self.objects[i].x, self.objects[i].y) for b in bins)]

    def room(self, bin_index: int) -> int:
        """Free slots of a bin: its capacity less the objects the scene starts with in it."""
        b = self.objects[bin_index]
        return BIN_CAPACITY - sum(b.holds(self.objects[i].x, self.objects[i].y) for i in self.graspables)

    def to_dict(self) -> dict[str, Any]:
        d = {
            "seed": self.seed,
            "split": self.split,
            "objects": [asdict(o) for o in self.objects],
        }
        if self.world is not None:
            d["world"] = self.world.to_dict()
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SceneSpec:
        try:
            objects = tuple(
                ObjectSpec(
                    type=o["type"],
                    color=o["color"],
                    x=float(o["x"]),
                    y=float(o["y"]),
                    yaw=float(o.get("yaw", 0.0)),
                    size=o.get("size") or "",
                )
                for o in data["objects"]
            )
        except (KeyError, TypeError) as exc:
            raise SceneError(f"malformed scene description: missing or invalid {exc}") from exc
        world = None
        if data.get("world") is not None:
            from lcil.scene.look import WorldSpec

            try:
                world = WorldSpec.from_dict(data["world"])
            except (KeyError, TypeError) as exc:
                raise SceneError(f"malformed scene description: its world has a missing or invalid {exc}") from exc
        return cls(objects=objects, seed=data.get("seed"), split=data.get("split", "train"), world=world)


def point_to_bin_distance(x: float, y: float, b: ObjectSpec) -> float:
    """Distance from (x, y) to bin ``b``'s outer footprint (0 inside it)."""
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    lx, ly = c * (x - b.x) + s * (y - b.y), -s * (x - b.x) + c * (y - b.y)
    h = b.shape.half_x
    dx, dy = max(abs(lx) - h, 0.0), max(abs(ly) - h, 0.0)
    return math.hypot(dx, dy)
