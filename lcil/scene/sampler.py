"""Seeded random table-top scenes (thesis section 4.1.2), as plain data.

1-4 cups, 1-3 bins of distinct colours, at most six objects (the crowd axis: 7-10),
random poses with enough free space around every object for the open gripper to
reach it. Recorded scenes may also start with cups standing in their bins
(``SceneConfig.prefill``).
How a scene looks (lighting, table, camera, distractors) is its world
(:mod:`lcil.scene.world`, ``SceneConfig.world``), drawn from streams of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from lcil.scene.objects import (
    BIN_CAPACITY,
    COLOR_NAMES,
    CUP_RADIUS,
    DEFAULT_BIN_COLORS,
    DEFAULT_CUP_COLORS,
    DEFAULT_SIZE,
    GRASPABLE_TYPES,
    SHAPES,
    SIZES,
    WORKSPACE_X,
    WORKSPACE_Y,
    ObjectSpec,
    SPLITS,
    SceneError,
    SceneSpec,
    check_color,
    point_to_bin_distance,
)
from lcil.scene.world import SHAPES_STREAM, WorldConfig, sample_world

# Free space the open gripper needs: its pads reach 5.2 cm from a cup's axis.
MIN_CUP_CUP_DISTANCE = 0.09  # centre to centre
MIN_CUP_BIN_CLEARANCE = 0.06  # cup centre to the bin's outer wall
# Other graspables keep the same room beyond their own footprint's circle: 4 cm between
# two footprints, 3.5 cm from a footprint to a bin's wall. A block's grasp has no yaw to
# choose (across its short side), so that room is what keeps its pads off a neighbour:
# the pads reach 6.4 cm from a large block's axis, against 7.6 + 2.5 cm to a cup's.
MIN_GAP = MIN_CUP_CUP_DISTANCE - 2 * CUP_RADIUS
MIN_BIN_GAP = MIN_CUP_BIN_CLEARANCE - CUP_RADIUS
MIN_BIN_BIN_GAP = 0.03  # wall to wall

MAX_CUPS = 4  # every cup must fit one bin's 2 x 2 slots (kitting puts all in one bin)
MAX_BINS = 3
MAX_OBJECTS = 6
# The crowd axis (issue 15): 7-10 objects, up to the object table's 10 slots, of which
# 2-3 bins and 4-7 graspables (more than one bin holds: a command still moves no more
# than its bin has room for).
CROWD_OBJECTS = (7, 10)
CROWD_GRASPABLES = (4, 7)
CROWD_BINS = (2, 3)

# What `lcil record` (and `lcil train`'s top-up) use: empty bins, the thesis's scenes.
# `--prefill 0.5` evens out the places by how full their bin is (first place of a
# command 36 %, into a bin with 1, 2, 3 cups 27, 21, 16 %, against 63, 25, 9, 2 % with
# empty bins, over 2,000 sub-task episodes), but the recipe trained on it placed worse
# (strict task completion 0.983 against 0.988-0.993 on empty bins; BENCHMARKS.md).
RECORD_PREFILL = 0.0



COUNT_FIELDS = ("min_cups", "max_cups", "min_bins", "max_bins", "max_objects")  # what the crowd axis sets itself


@dataclass(frozen=True)
class SceneConfig:
    """What the sampler may put on the table."""

    min_cups: int = 1
    max_cups: int = MAX_CUPS
    min_bins: int = 1
    max_bins: int = MAX_BINS
    max_objects: int = MAX_OBJECTS
    cup_colors: tuple[str, ...] = DEFAULT_CUP_COLORS
    bin_colors: tuple[str, ...] = DEFAULT_BIN_COLORS
    # The chance that a bin starts with 1-3 cups already standing in it (random slots,
    # a few mm off their centres, as a policy leaves them). 0: the thesis's empty bins.
    # Training data: the later places of a command, into a bin that already holds cups,
    # are otherwise rare in the demonstrations and the policy's least precise
    # (BENCHMARKS.md, issue 13). Those cups are the bin's contents: no command moves
    # them, and the object table does not list them.
    prefill: float = 0.0
    world: WorldConfig = field(default_factory=WorldConfig)

    def __post_init__(self) -> None:
        for c in (*self.cup_colors, *self.bin_colors):
            check_color(c, COLOR_NAMES)
        if not self.cup_colors:
            raise SceneError("no cup colours given")
        if not self.bin_colors:
            raise SceneError("no bin colours given")
        if len(set(self.bin_colors)) != len(self.bin_colors) or len(set(self.cup_colors)) != len(
            self.cup_colors
        ):
            raise SceneError("colour lists must not repeat a colour")
        if not 1 <= self.min_cups <= self.max_cups <= MAX_CUPS:
            raise SceneError(
                f"cups must satisfy 1 <= min <= max <= {MAX_CUPS} (a bin holds {BIN_CAPACITY}); "
                f"got {self.min_cups}-{self.max_cups}"
            )
        if not 1 <= self.min_bins <= self.max_bins <= MAX_BINS:
            raise SceneError(
                f"bins must satisfy 1 <= min <= max <= {MAX_BINS}; got {self.min_bins}-{self.max_bins}"
            )
        if self.max_bins > len(self.bin_colors):
            raise SceneError(
                f"{self.max_bins} bins need as many distinct bin colours; got {len(self.bin_colors)}: "
                f"{', '.join(self.bin_colors)}"
            )
        if self.world.crowd:
            changed = [f.name for f in fields(self) if f.name in COUNT_FIELDS and getattr(self, f.name) != f.default]
            if changed:
                raise SceneError(
                    f"the crowd axis sets its own counts ({CROWD_GRASPABLES[0]}-{CROWD_GRASPABLES[1]} graspables, "
                    f"{CROWD_BINS[0]}-{CROWD_BINS[1]} bins, {CROWD_OBJECTS[0]}-{CROWD_OBJECTS[1]} objects): leave the "
                    f"cup, bin and object limits (--cups, --bins, --max-objects) at their defaults; changed: {', '.join(changed)}"
                )
            if CROWD_BINS[1] > len(self.bin_colors):
                raise SceneError(f"the crowd axis's {CROWD_BINS[1]} bins need as many distinct bin colours; got "
                                 f"{len(self.bin_colors)}: {', '.join(self.bin_colors)}")
        if not 0.0 <= self.prefill <= 1.0:
            raise SceneError(f"prefill is a probability in [0, 1]; got {self.prefill}")
        if not 2 <= self.max_objects <= MAX_OBJECTS:
            raise SceneError(f"max_objects must be in 2..{MAX_OBJECTS}; got {self.max_objects}")
        if self.min_cups + self.min_bins > self.max_objects:
            raise SceneError(
                f"{self.min_cups} cups + {self.min_bins} bins exceed the limit of "
                f"{self.max_objects} objects"
            )

    def counts(self) -> list[tuple[int, int]]:
        """All (cups, bins) pairs the config allows (graspables, bins on the crowd axis)."""
        if self.world.crowd:
            return [
                (c, b)
                for c in range(CROWD_GRASPABLES[0], CROWD_GRASPABLES[1] + 1)
                for b in range(CROWD_BINS[0], CROWD_BINS[1] + 1)
                if CROWD_OBJECTS[0] <= c + b <= CROWD_OBJECTS[1]
            ]
        return [
            (c, b)
            for c in range(self.min_cups, self.max_cups + 1)
            for b in range(self.min_bins, self.max_bins + 1)
            if c + b <= self.max_objects
        ]


def scene_rng(seed: int, split: str = "train") -> np.random.Generator:
    """The random stream that defines scene ``seed`` of ``split``."""
    if split not in SPLITS:
        raise SceneError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    if seed < 0:
        raise SceneError(f"scene seeds are non-negative integers; got {seed}")
    return np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS[split]]))


def sample_scene(seed: int, config: SceneConfig | None = None, split: str = "train") -> SceneSpec:
    """Draw scene ``seed``: object counts, colours and non-colliding poses."""
    config = config or SceneConfig()
    rng = scene_rng(seed, split)
    counts = config.counts()
    n_cups, n_bins = counts[rng.integers(len(counts))]
    bin_colors = [config.bin_colors[i] for i in rng.permutation(len(config.bin_colors))[:n_bins]]
    cup_colors = [config.cup_colors[i] for i in rng.integers(len(config.cup_colors), size=n_cups)]
    grasp_kinds, bin_sizes = _kinds(seed, split, config.world, n_cups, n_bins)
    graspables = list(zip(cup_colors, grasp_kinds))
    bins_wanted = list(zip(bin_colors, bin_sizes))

    # A crowded table of large bins and large graspables (the crowd and shapes axes
    # together) may have no room for every graspable drawn: 10 of 600 evaluation seeds
    # for 6-7 of them beside three bins. It then holds one fewer, as long as the counts
    # stay the config's; any other table that does not fit is an error, as before.
    fewest = min(c for c, b in counts if b == n_bins) if config.world.crowd and config.world.shapes else n_cups
    for n in range(n_cups, fewest - 1, -1):
        for _ in range(200):  # layouts; a failed layout restarts from an empty table
            bins: list[ObjectSpec] = []
            cups: list[ObjectSpec] = []
            if _place_all(rng, bins_wanted, bins, _sample_bin) and _place_all(
                rng, graspables[:n], cups, lambda r, c: _sample_cup(r, c, bins, cups)
            ):
                inside = _prefill(seed, split, config, bins) if config.prefill > 0 else []
                objects = tuple(cups + inside + bins)
                return SceneSpec(objects=objects, seed=seed, split=split, world=sample_world(config.world, objects, seed, split))
    raise SceneError(f"could not lay out {n_cups} cups and {n_bins} bins without collisions")


def _kinds(seed: int, split: str, world: WorldConfig, n_graspables: int, n_bins: int):
    """Each graspable's (type, size) and each bin's size: the thesis's cup and bin, or
    (the shapes axis) drawn from a stream of their own, every type and size alike."""
    if not world.shapes:
        return [("cup", DEFAULT_SIZE["cup"])] * n_graspables, [DEFAULT_SIZE["bin"]] * n_bins
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS[split], 6, SHAPES_STREAM]))
    kinds = [(GRASPABLE_TYPES[int(rng.integers(len(GRASPABLE_TYPES)))], SIZES[int(rng.integers(len(SIZES)))])
             for _ in range(n_graspables)]
    return kinds, [SIZES[int(rng.integers(len(SIZES)))] for _ in range(n_bins)]


PREFILL_MAX = BIN_CAPACITY - 1  # a bin keeps room for at least one more cup
PREFILL_JITTER = 0.004  # metres: a placed cup's offset from its slot's centre, at most


def _prefill(seed: int, split: str, config: SceneConfig, bins: list[ObjectSpec]) -> list[ObjectSpec]:
    """Cups standing in the bins at the start. A stream of its own: the loose objects of
    a seed are the same with and without it."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS[split], 5]))
    out = []
    for b in bins:
        if rng.random() >= config.prefill:
            continue
        k = int(rng.integers(1, PREFILL_MAX + 1))
        for slot in rng.permutation(BIN_CAPACITY)[:k]:
            x, y = b.bin_slot_xy(int(slot))
            r, a = PREFILL_JITTER * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
            color = config.cup_colors[int(rng.integers(len(config.cup_colors)))]
            out.append(ObjectSpec("cup", color, x + r * math.cos(a), y + r * math.sin(a), float(rng.uniform(-math.pi, math.pi))))
    return out


def _place_all(rng, wanted, placed, sample_one) -> bool:
    for want in wanted:
        for _ in range(100):
            obj = sample_one(rng, want)
            if obj is not None and (obj.graspable or bin_fits(obj, placed)):
                placed.append(obj)
                break
        else:
            return False
    return True


def _sample_bin(rng, want) -> ObjectSpec | None:
    color, size = want
    yaw = float(rng.uniform(0.0, math.pi / 2))  # a square bin repeats every 90 degrees
    reach = bin_reach(yaw, size)
    x = float(rng.uniform(WORKSPACE_X[0] + reach, WORKSPACE_X[1] - reach))
    y = float(rng.uniform(WORKSPACE_Y[0] + reach, WORKSPACE_Y[1] - reach))
    return ObjectSpec("bin", color, x, y, yaw, size)


def bin_reach(yaw: float, size: str = DEFAULT_SIZE["bin"]) -> float:
    """Half the extent of a bin's footprint along x or y at ``yaw``."""
    return SHAPES[("bin", size)].half_x * (abs(math.cos(yaw)) + abs(math.sin(yaw)))


def _sample_cup(rng, want, bins, cups) -> ObjectSpec | None:
    color, (obj_type, size) = want
    r = SHAPES[(obj_type, size)].radius
    x = float(rng.uniform(WORKSPACE_X[0] + r, WORKSPACE_X[1] - r))
    y = float(rng.uniform(WORKSPACE_Y[0] + r, WORKSPACE_Y[1] - r))
    yaw = float(rng.uniform(-math.pi, math.pi))
    if any(math.hypot(x - c.x, y - c.y) < r + c.shape.radius + MIN_GAP for c in cups):
        return None
    if any(point_to_bin_distance(x, y, b) < r + MIN_BIN_GAP for b in bins):
        return None
    return ObjectSpec(obj_type, color, x, y, yaw, size)


def _bin_corners(b: ObjectSpec) -> list[tuple[float, float]]:
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    h = b.shape.half_x
    return [(b.x + c * lx - s * ly, b.y + s * lx + c * ly) for lx, ly in ((h, h), (-h, h), (-h, -h), (h, -h))]


def bin_fits(new: ObjectSpec, bins: list[ObjectSpec]) -> bool:
    """Separating-axis test: the largest gap along any square's edge normal is a lower
    bound on the wall-to-wall distance. Plain floats: this runs thousands of times
    for crowded tables, where numpy's per-call overhead dominated."""
    a = _bin_corners(new)
    for other in bins:
        b = _bin_corners(other)
        gap = -math.inf
        for yaw in (new.yaw, other.yaw):
            c, s = math.cos(yaw), math.sin(yaw)
            for ax, ay in ((c, s), (-s, c)):
                pa = [x * ax + y * ay for x, y in a]
                pb = [x * ax + y * ay for x, y in b]
                gap = max(gap, min(pb) - max(pa), min(pa) - max(pb))
        if gap < MIN_BIN_BIN_GAP:
            return False
    return True
