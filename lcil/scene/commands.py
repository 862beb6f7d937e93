"""High-level commands and their atomic pick / place sub-tasks, as plain data.

The recorder draws a sorting or kitting command for each scene (thesis 4.1.2),
only among those the scene can satisfy, and expands it into the sub-tasks the
scripted expert performs. Sub-task wording follows the command: a command that
names no colour ("put all the cups in the bin") gives colourless sub-tasks
("pick up the cup"), whose target is any matching object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lcil.scene.objects import SceneSpec

NUMBER_WORDS = ("zero", "one", "two", "three", "four", "five", "six")
# Picks go to the matching cup nearest the gripper's home position: every pick starts
# there, so this is "nearest to the gripper" and makes the order deterministic.
HOME_XY = (0.20, 0.0)


@dataclass(frozen=True)
class ObjectPhrase:
    """What a command says about some objects: type, optional colour and size, how many.

    ``count`` is an int, or None for "all". ``size`` (a size class) is named only
    where a scene holds the type in both sizes (the shapes axis).
    """

    type: str
    color: str | None = None
    count: int | None = 1
    size: str | None = None

    def matches(self, scene: SceneSpec, index: int) -> bool:
        o = scene.objects[index]
        return o.type == self.type and (self.color is None or o.color == self.color) and (
            self.size is None or o.size == self.size)

    @property
    def _adjectives(self) -> str:
        return "".join(f"{w} " for w in (self.size, self.color) if w)

    def describe(self) -> str:
        """The noun phrase: "the red cup", "all the cups", "two blue cups", "all the large blocks"."""
        adjective = self._adjectives
        if self.count is None:
            return f"all the {adjective}{self.type}s"
        if self.count == 1:
            return f"one {adjective}{self.type}"
        return f"{NUMBER_WORDS[self.count]} {adjective}{self.type}s"

    def singular(self) -> str:
        return f"the {self._adjectives}{self.type}"


@dataclass(frozen=True)
class SubTask:
    """One atomic step: pick up a graspable or place the held one in a bin."""

    action: str  # "pick" | "place"
    phrase: ObjectPhrase  # the object as the instruction names it (count 1)
    target: int  # index into the scene's objects that the expert acts on
    matches: tuple[int, ...]  # every object the instruction could mean

    @property
    def text(self) -> str:
        """Canonical instruction: "pick up the red cup" / "place it in the blue bin" /
        "pick up the small green block"."""
        if self.action == "pick":
            return f"pick up {self.phrase.singular()}"
        return f"place it in {self.phrase.singular()}"


@dataclass(frozen=True)
class Command:
    """A sorting or kitting command: graspables to move and the bin to move them to
    (``cups``: the phrases naming what to move, whatever its type)."""

    kind: str  # "sorting" | "kitting"
    cups: tuple[ObjectPhrase, ...]
    bin: ObjectPhrase

    @property
    def text(self) -> str:
        objects = " and ".join(p.describe() for p in self.cups)
        return f"put {objects} in {self.bin.singular()}"


class UnsatisfiableCommand(ValueError):
    """The scene does not hold the objects a command asks for."""


def expand(command: Command, scene: SceneSpec) -> list[SubTask]:
    """The command's pick / place pairs in the order it states them."""
    bins = [i for i in scene.bins if command.bin.matches(scene, i)]
    if len(bins) != 1:
        raise UnsatisfiableCommand(
            f"the command names {command.bin.singular()} but the scene has {len(bins)} matching bins"
        )
    remaining = set(scene.loose_graspables)
    subtasks: list[SubTask] = []
    place = ObjectPhrase("bin", command.bin.color, size=command.bin.size)
    for phrase in command.cups:
        candidates = sorted(
            (i for i in remaining if phrase.matches(scene, i)),
            key=lambda i: (_distance_to_home(scene, i), i),
        )
        n = len(candidates) if phrase.count is None else phrase.count
        if n == 0 or len(candidates) < n:
            raise UnsatisfiableCommand(
                f"the command asks for {phrase.describe()} but the scene has {len(candidates)} such {phrase.type}s"
            )
        pick = ObjectPhrase(phrase.type, phrase.color, size=phrase.size)
        for k, target in enumerate(candidates[:n]):
            # Any object still on the table that fits the words is a correct target.
            still_there = tuple(sorted(candidates[k:]))
            subtasks.append(SubTask("pick", pick, target, still_there))
            subtasks.append(SubTask("place", place, bins[0], (bins[0],)))
            remaining.discard(target)
    return subtasks


def _distance_to_home(scene: SceneSpec, i: int) -> float:
    o = scene.objects[i]
    return math.hypot(o.x - HOME_XY[0], o.y - HOME_XY[1])


def satisfiable_commands(scene: SceneSpec, kind: str) -> list[Command]:
    """Every sorting or kitting command of the thesis's templates that the scene allows.

    Sorting: "put all the X cups in the Z bin"; kitting: "put n_X X cups (and n_Y Y cups)
    in the Z bin". X, Y and Z are optional colours; "the bin" without a colour only
    when there is one bin. Only objects outside the bins are moved, and no more than
    the bin has room for (a scene may start with cups in a bin).

    With the shapes axis's objects the same templates name each type by its noun
    ("put all the red blocks in the blue bin"), and a size where the scene holds a type
    in both sizes ("put two large cylinders in the green bin"); a bin may be named by
    its size alone where it is the only one of that size ("in the large bin"). A
    thesis scene (cups of one size, bins of one size) gets the thesis's commands, in
    the same order.
    """
    loose = scene.loose_graspables
    objects = scene.objects
    types = sorted({objects[i].type for i in loose}, key=lambda t: (t != "cup", t))

    def n_matching(p: ObjectPhrase) -> int:
        return sum(p.matches(scene, i) for i in loose)

    def of(t: str, attr: str) -> list[str]:
        return sorted({getattr(objects[i], attr) for i in loose if objects[i].type == t})

    sized = {t: sizes if len(sizes := of(t, "size")) > 1 else [] for t in types}  # a size is named where a type has two
    bins = [(ObjectPhrase("bin", objects[i].color), scene.room(i)) for i in scene.bins]
    if len(bins) == 1:
        bins.append((ObjectPhrase("bin", None), bins[0][1]))
    bin_sizes = [objects[i].size for i in scene.bins]
    if len(set(bin_sizes)) > 1:
        bins += [(ObjectPhrase("bin", None, size=objects[i].size), scene.room(i)) for i in scene.bins
                 if bin_sizes.count(objects[i].size) == 1]
    if kind == "sorting":
        groups = []
        for t in types:
            groups += [(ObjectPhrase(t, c, None),) for c in of(t, "color")]
            groups += [(ObjectPhrase(t, None, None, size),) for size in sized[t]]
            groups.append((ObjectPhrase(t, None, None),))
    elif kind == "kitting":
        groups = []
        def counted(t: str, color: str | None = None, size: str | None = None) -> list[tuple[ObjectPhrase]]:
            """'one ...' up to every loose object the words fit."""
            return [(ObjectPhrase(t, color, n, size),) for n in range(1, n_matching(ObjectPhrase(t, color, None, size)) + 1)]

        for t in types:
            groups += counted(t)
            for c in of(t, "color"):
                groups += counted(t, c)
            for size in sized[t]:
                groups += counted(t, size=size)
        described = [(t, c) for t in types for c in of(t, "color")]
        for k, a in enumerate(described):  # two kinds, each named once: "two blue cups and one red block"
            for b in described[k + 1:]:
                pa, pb = ObjectPhrase(a[0], a[1], None), ObjectPhrase(b[0], b[1], None)
                groups += [
                    (ObjectPhrase(a[0], a[1], na), ObjectPhrase(b[0], b[1], nb))
                    for na in range(1, n_matching(pa) + 1)
                    for nb in range(1, n_matching(pb) + 1)
                ]
    else:
        raise ValueError(f"unknown command kind {kind!r}; expected 'sorting' or 'kitting'")

    def moved(group) -> int:  # objects a group of phrases moves ("all the red cups": every loose red one)
        return sum(p.count if p.count is not None else n_matching(p) for p in group)

    return [Command(kind, g, b) for g in groups for b, room in bins if moved(g) <= room]


def draw_command(scene: SceneSpec, rng: np.random.Generator, kind: str | None = None) -> Command:
    """A random satisfiable command for the scene; the kind is drawn too unless given."""
    drawn = kind is None
    kind = kind or ("sorting", "kitting")[int(rng.integers(2))]
    options = satisfiable_commands(scene, kind)
    if not options and drawn:  # sorting, where each bin is too full for the cups of any colour
        options = satisfiable_commands(scene, "kitting")
    if not options:
        raise UnsatisfiableCommand(f"scene {scene.seed} allows no {kind if not drawn else 'sorting or kitting'} command")
    return options[int(rng.integers(len(options)))]
