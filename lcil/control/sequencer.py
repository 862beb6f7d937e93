"""The sub-task sequencer (thesis 3.2.5): a finite-state machine over the parser's sub-tasks.

Each sub-task is a state. In a state the controller (the lcil policy, or the
scripted expert as the oracle) runs closed loop until its phase says the sub-task
is done and the gripper agrees (holding something after a pick, open after a
place); then the machine moves to the next state. A state that runs out of steps,
or whose gripper contradicts it for good (closed on nothing after a pick), fails
the task with the reason recorded. The machine never waits without a bound.

With ``recovery`` (:class:`Recovery`) the machine also has failure and retry
states, each bounded: a pick that ends without the cup is tried again (up to
``MAX_RETRIES``); a state whose target is seen to move (``Recovery.track`` says so)
stops and starts again (up to ``MAX_RESTARTS``, a budget of its own); a cup that leaves the hand during a place sends the machine back
to a pick of it, then the place; a place after which the cup is still seen outside
the bins is tried once more (pick and place); and before the command is declared
done, ``grow`` may add sub-tasks for objects that appeared ("all the red cups").
Every attempt is a state of its own, with the required sub-task (``slot``) it
serves and the reason it was made.

Pure Python: the world it acts in and the controller are passed in.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

DONE_PHASE = 0.98  # the primitive's phase counts as finished here (the last step lands past 1)
HELD_OPENING = (0.01, 0.075)  # metres between the pads while a 5 cm cup is held
RELEASED_OPENING = 0.058  # wider than a held cup: let go
DEFAULT_MAX_STEPS = 150  # 15 s at 10 fps; the expert's sub-tasks take 3-6 s
MAX_RETRIES = 2  # extra attempts a sub-task gets (recovery on)
MAX_PLACE_RETRIES = 1  # a place whose cup missed the bin is tried once more
MAX_GROWTHS = 2  # times a command may grow before it is declared done
MAX_RESTARTS = 2  # a pick restarted because its cup moved (its own budget: not the pick's fault)


class ControllerError(RuntimeError):
    """A controller cannot run its sub-task; the state fails with this reason."""


class Status(enum.Enum):
    PENDING = "pending"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


class Controller(Protocol):
    """What drives the robot within one sub-task."""

    def start(self, subtask: Any, observation: dict) -> None: ...

    def act(self, observation: dict) -> np.ndarray: ...

    @property
    def phase(self) -> float: ...


class World(Protocol):
    """What the machine acts in."""

    def observe(self, subtask: Any, first: bool) -> dict: ...

    def step(self, action: np.ndarray) -> None: ...

    def gripper_opening(self) -> float: ...


@dataclass
class StateRecord:
    """One FSM state: a sub-task and how it went."""

    index: int
    subtask: Any
    status: Status = Status.PENDING
    steps: int = 0
    final_phase: float = 0.0
    reason: str | None = None
    slot: int = 0  # the required sub-task this attempt serves
    attempt: int = 0  # 0: the first attempt at that sub-task
    retry_reason: str | None = None  # why this attempt was made (None: the first)
    slipped: bool = False  # a place during which the cup left the hand
    moved: bool = False  # stopped because what it acts on moved (``Recovery.track``)


@dataclass
class SequenceResult:
    states: list[StateRecord]  # every attempt, in the order run

    def final(self) -> list[StateRecord]:
        """The last attempt at each required sub-task, in slot order."""
        last: dict[int, StateRecord] = {}
        for s in self.states:
            last[s.slot] = s
        return [last[k] for k in sorted(last)]

    @property
    def completed(self) -> bool:
        """The last attempt at every sub-task reached DONE (whether the sub-tasks *succeeded*
        is judged outside)."""
        return all(s.status is Status.DONE for s in self.final())

    @property
    def failure(self) -> StateRecord | None:
        return next((s for s in self.final() if s.status is Status.FAILED), None)

    @property
    def retries(self) -> list[StateRecord]:
        return [s for s in self.states if s.retry_reason is not None]


@dataclass(frozen=True)
class Recovery:
    """What the machine may do when a state fails (``Sequencer(recovery=...)``).

    ``place_missed(pick_state, place_state)``: after a place, True when the cup is still
    seen outside the bins (the world looks again). ``grow()``: sub-tasks to add before
    the command is declared done (an empty list: none). ``track(state)``: called on
    every step of a state; the world may re-detect and update the controller's view, and
    a reason it returns (the target moved away from where the state is heading) fails
    the state now, so that its retry starts afresh.
    """

    place_missed: Callable[[StateRecord, StateRecord], bool] | None = None
    grow: Callable[[], list] | None = None
    track: Callable[[StateRecord], str | None] | None = None
    retreat: Callable[[], int] | None = None  # before a retry: back home (returns the steps it took)


def gripper_agrees(action: str, opening: float) -> bool:
    if action == "pick":
        return HELD_OPENING[0] <= opening <= HELD_OPENING[1]
    return opening >= RELEASED_OPENING


class Sequencer:
    """Runs sub-tasks in order; ``on_start`` / ``on_step`` hooks let an evaluator watch."""

    def __init__(
        self,
        subtasks: list,
        controller: Controller,
        max_steps: int = DEFAULT_MAX_STEPS,
        on_start: Callable[[StateRecord, dict], None] | None = None,
        on_step: Callable[[StateRecord, World], None] | None = None,
        on_end: Callable[[StateRecord, World], None] | None = None,
        recovery: Recovery | None = None,
    ):
        self.plan = list(subtasks)  # the required sub-tasks (slots); grows with recovery
        self.states: list[StateRecord] = []
        self.controller = controller
        self.max_steps = max_steps
        self.on_start = on_start
        self.on_step = on_step
        self.on_end = on_end
        self.recovery = recovery

    def run(self, world: World) -> SequenceResult:
        queue: list[tuple[int, int, str | None]] = [(k, 0, None) for k in range(len(self.plan))]  # slot, attempt, why
        attempts = [0] * len(self.plan)
        place_retries = [0] * len(self.plan)
        restarts = [0] * len(self.plan)
        growths = 0
        last_pick: dict[int, StateRecord] = {}  # place slot -> the pick state before it
        while queue:
            slot, attempt, why = queue.pop(0)
            state = StateRecord(len(self.states), self.plan[slot], slot=slot, attempt=attempt, retry_reason=why)
            self.states.append(state)
            if attempt > 0 and self.plan[slot].action == "pick" and self.recovery.retreat is not None:
                self.recovery.retreat()
            self._run_state(state, world)
            if self.on_end is not None:
                self.on_end(state, world)
            pick_slot = self._pick_before(slot)
            if state.subtask.action == "pick" and state.status is Status.DONE and slot + 1 < len(self.plan):
                last_pick[slot + 1] = state
            r = self.recovery
            if state.status is Status.DONE:
                missed = (
                    r is not None and r.place_missed is not None and state.subtask.action == "place"
                    and slot in last_pick and place_retries[slot] < MAX_PLACE_RETRIES
                    and r.place_missed(last_pick[slot], state)
                )
                if missed and pick_slot is not None:
                    place_retries[slot] += 1
                    why = "place: the cup was seen outside the bin after the place"
                    queue[:0] = [(pick_slot, attempts[pick_slot] + 1, why), (slot, attempts[slot] + 1, why)]
                    attempts[pick_slot] += 1
                    attempts[slot] += 1
                if not queue and r is not None and r.grow is not None and growths < MAX_GROWTHS:
                    added = r.grow()
                    if added:
                        growths += 1
                        start = len(self.plan)
                        self.plan += added
                        attempts += [0] * len(added)
                        place_retries += [0] * len(added)
                        restarts += [0] * len(added)
                        queue += [(start + k, 0, "grow: the command covers objects that appeared") for k in range(len(added))]
                continue
            if r is None:
                break
            if state.moved and restarts[slot] < MAX_RESTARTS:
                restarts[slot] += 1
                attempts[slot] += 1
                queue.insert(0, (slot, attempts[slot], f"moved: {state.reason}"))
                continue
            if state.subtask.action == "pick" and attempts[slot] - restarts[slot] < MAX_RETRIES:
                attempts[slot] += 1
                queue.insert(0, (slot, attempts[slot], f"retry: {state.reason}"))
                continue
            if state.subtask.action == "place" and state.slipped and pick_slot is not None and attempts[pick_slot] - restarts[pick_slot] < MAX_RETRIES:
                attempts[pick_slot] += 1
                attempts[slot] += 1
                why = "slip: the cup left the hand; pick it again"
                queue[:0] = [(pick_slot, attempts[pick_slot], why), (slot, attempts[slot], why)]
                continue
            break
        tried = {s.slot for s in self.states}
        for slot in range(len(self.plan)):  # never started: the machine stopped before them
            if slot not in tried:
                self.states.append(StateRecord(len(self.states), self.plan[slot], slot=slot))
        return SequenceResult(self.states)

    def _pick_before(self, slot: int) -> int | None:
        """The pick whose cup the place at ``slot`` puts away."""
        return next((k for k in range(slot - 1, -1, -1) if self.plan[k].action == "pick"), None)

    def _run_state(self, state: StateRecord, world: World) -> None:
        action_kind = state.subtask.action
        state.status = Status.RUNNING
        observation = world.observe(state.subtask, first=True)
        if self.recovery is not None and self.recovery.track is not None:
            self.recovery.track(state)  # step 0: what changed since the last look (a moved bin)
            observation = world.observe(state.subtask, first=False)
        if self.on_start is not None:
            self.on_start(state, observation)
        try:
            self.controller.start(state.subtask, observation)
        except ControllerError as exc:
            state.status = Status.FAILED
            state.reason = str(exc)
            return
        while state.steps < self.max_steps:
            world.step(self.controller.act(observation))
            state.steps += 1
            if self.on_step is not None:
                self.on_step(state, world)
            phase = float(self.controller.phase)
            state.final_phase = phase
            opening = world.gripper_opening()
            if self.recovery is not None and action_kind == "place" and opening < HELD_OPENING[0]:
                # The fingers closed past any cup before the place let go: the cup is gone.
                state.status, state.slipped = Status.FAILED, True
                state.reason = "place: the cup left the hand during transport"
                return
            if self.recovery is not None and self.recovery.track is not None:
                lost = self.recovery.track(state)
                if lost:  # the world changed under the state: it stops now and starts again
                    state.status, state.reason, state.moved = Status.FAILED, lost, True
                    return
            if phase >= DONE_PHASE:
                if gripper_agrees(action_kind, opening):
                    state.status = Status.DONE
                    return
                if action_kind == "pick" and opening < HELD_OPENING[0]:
                    state.status = Status.FAILED
                    state.reason = "pick: the gripper closed on nothing"
                    return
            observation = world.observe(state.subtask, first=False)
        state.status = Status.FAILED
        state.reason = (
            f"{action_kind}: timed out after {state.steps} steps at phase {state.final_phase:.2f} "
            f"(gripper {world.gripper_opening() * 100:.1f} cm open)"
        )
