"""The hierarchical runner: detector -> parser -> sub-task FSM -> controller.

:func:`run_command` looks at the table, parses the command against what the
camera shows (thesis 3.2.2), and runs the sub-tasks through the
:class:`~lcil.control.sequencer.Sequencer` with a controller (the lcil policy or
the scripted expert). Whoever watches (the evaluation's scorer) hooks into the
FSM's state starts, steps and ends; the runner itself judges nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from lcil.control.sequencer import (
    DEFAULT_MAX_STEPS,
    HELD_OPENING,
    Controller,
    Recovery,
    SequenceResult,
    Sequencer,
    StateRecord,
)
from lcil.control.world import SimWorld, box_centre, xy_from_pixels
from lcil.language.parser import ParseError, can_grow, parse
from lcil.scene.objects import class_id

TRACK_EVERY = 2  # steps between looks while a state runs (recovery on)
MISSED_RADIUS = 0.08  # image widths (about 5 cm): a cup this close to its bin's box was dropped there
MISSED_SAME = 0.03  # image widths (about 2 cm): a cup this close to where one lay before is that one
MISSED_HAND = 0.08  # metres: a cup the hand dropped lies this close below where it let go
# What a pick does when a cup its words fit is seen to move during the approach:
# "restart" fails the state so that it starts again from home with a fresh look (the
# start every demonstration had); "follow" hands the policy the updated table and
# lets the primitive go on from the current state. Measured in BENCHMARKS.md
# (displace): restart is the default.
ON_MOVE = ("restart", "follow")


def _classes(obj_type: str) -> tuple[int, ...]:
    from lcil.scene.objects import COLOR_NAMES

    return tuple(class_id(obj_type, c) for c in COLOR_NAMES)


# What a pick's tracking follows: every graspable type (the thesis's tables hold cups only).
CUP_CLASSES, BIN_CLASSES = _classes("cup") + _classes("block") + _classes("cylinder"), _classes("bin")


@dataclass(frozen=True)
class RunStep:
    """A sub-task as the runner executes it: the parser's words, nothing more."""

    action: str  # "pick" | "place"
    type: str
    color: str | None
    text: str
    size: str | None = None  # the size class the words name ("the large block"), if any


class Watcher(Protocol):
    """FSM hooks (see :class:`~lcil.control.sequencer.Sequencer`)."""

    def start(self, state: StateRecord, observation: dict) -> None: ...

    def step(self, state: StateRecord, world: SimWorld) -> None: ...

    def end(self, state: StateRecord, world: SimWorld) -> None: ...


@dataclass
class RunResult:
    steps: list[RunStep] | None  # the parser's sub-tasks; None when the command did not parse
    sequence: SequenceResult | None
    parse_error: ParseError | None = None
    grown: list[RunStep] | None = None  # sub-tasks recovery added (a grown command)


def run_command(
    text: str,
    world: SimWorld,
    controller: Controller,
    max_steps: int = DEFAULT_MAX_STEPS,
    watcher: Watcher | None = None,
    recovery: bool = False,
    on_move: str = "restart",
) -> RunResult:
    """Parse ``text`` against the world as the camera shows it, then run its sub-tasks.

    ``recovery``: the FSM's retry states (:class:`~lcil.control.sequencer.Recovery`)
    with closed-loop perception: within a pick the world looks again every
    ``TRACK_EVERY`` steps while the hand is open and follows the cups, within a place
    it follows the bins; after a place it checks the cup is no longer seen outside the
    bins; a command that names its cups by a property is re-expanded from a fresh look
    before it is declared done. ``on_move`` (see ``ON_MOVE``): what a pick does when
    its cup is seen to move during the approach.
    """
    if on_move not in ON_MOVE:
        raise ValueError(f"on_move must be one of {', '.join(ON_MOVE)}; got {on_move!r}")
    world.look()
    try:
        parsed = parse(text, world.scene_objects())
    except ParseError as exc:
        return RunResult(None, None, exc)
    steps = [_step(s) for s in parsed]
    hooks = {} if watcher is None else {"on_start": watcher.start, "on_step": watcher.step, "on_end": watcher.end}
    rec = _recovery(text, world, hooks, restart=on_move == "restart") if recovery else None
    sequence = Sequencer(steps, controller, max_steps=max_steps, recovery=rec, **hooks).run(world)
    return RunResult(steps, sequence, grown=sequence_growth(sequence, steps))


def _step(s) -> RunStep:
    return RunStep(s.action, s.type, s.color, s.text, s.size)


def sequence_growth(sequence: SequenceResult, steps: list[RunStep]) -> list[RunStep]:
    """The sub-tasks recovery added to the plan (a grown command), in order."""
    seen = {s.slot: s.subtask for s in sequence.states}
    return [seen[k] for k in sorted(seen) if k >= len(steps)]


def _recovery(text: str, world: SimWorld, hooks: dict, restart: bool) -> Recovery:
    """The runner's side of recovery: what it sees, not what the simulator knows."""
    at_pick: dict[int, list[tuple[float, float]]] = {}  # pick state -> where its kind of cup lay at its start
    start = hooks.get("on_start")

    def on_start(state: StateRecord, observation: dict) -> None:
        if state.subtask.action == "pick":
            at_pick[state.index] = [box_centre(r) for r in world.table if _is(r, state.subtask.type, state.subtask.color)]
        if start is not None:
            start(state, observation)

    hooks["on_start"] = on_start
    def place_missed(pick: StateRecord, place: StateRecord) -> bool:
        """A cup of the picked kind is seen right by the bin, and below where the hand let
        go, where none lay when the pick began: the place dropped it there (a cup that
        tipped over inside the walls is the bin's; a cup that was there before is not this
        place's, nor is one that appeared away from the hand)."""
        bins = [row for row in world.table if _is(row, "bin", place.subtask.color)]
        before = at_pick.get(pick.index, [])
        hand = world.sim.tcp_position()[:2]  # the arm's own kinematics: where it let go
        for row in world.fresh_table():
            if not _is(row, pick.subtask.type, pick.subtask.color):
                continue
            c = box_centre(row)
            new = all(np.hypot(c[0] - p[0], c[1] - p[1]) > MISSED_SAME for p in before)
            below = np.hypot(*(np.asarray(xy_from_pixels(*c, world.sim.table_calibration())) - hand)) < MISSED_HAND
            if new and below and any(_box_distance(c, b) < MISSED_RADIUS for b in bins):
                return True
        return False

    def grow() -> list:
        if not can_grow(text):
            return []
        world.look(report=False)
        try:
            return [_step(s) for s in parse(text, world.scene_objects())]
        except ParseError:  # nothing (more) to do
            return []

    def track(state: StateRecord) -> str | None:
        if state.steps % TRACK_EVERY:
            return None
        if state.subtask.action == "pick" and world.gripper_opening() > HELD_OPENING[1]:  # before the grasp
            moved = world.track(kinds=CUP_CLASSES)
            if restart and any(_is(world.table[k], state.subtask.type, state.subtask.color) for k in moved):
                return "pick: a cup it may be going for moved during the approach"
        elif state.subtask.action == "place":
            world.track(kinds=BIN_CLASSES)
        return None

    return Recovery(place_missed=place_missed, grow=grow, track=track, retreat=world.retreat)


def _is(row, obj_type: str, color: str | None) -> bool:
    from lcil.scene.objects import decode_class

    d = decode_class(row[0])
    return d is not None and d[0] == obj_type and (color is None or d[1] == color)


def _box_distance(p: tuple[float, float], row) -> float:
    """From a point to an object's box, in image widths and heights (0 inside)."""
    dx = max(float(row[1]) - p[0], 0.0, p[0] - float(row[3]))
    dy = max(float(row[2]) - p[1], 0.0, p[1] - float(row[4]))
    return float(np.hypot(dx, dy))
