"""Scoring one command: the runner in the simulator, judged against ground truth (thesis 4.1.3).

:func:`score_command` executes a command with :func:`lcil.control.runner.run_command`
and returns a :class:`CommandOutcome` with everything the evaluation reports:
whether the parser's sub-tasks were right, detection on the first frame and at
each later pick start, attention at the start of each sub-task, and the physical
outcome of every pick and place (:mod:`lcil.sim.checks`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lcil.control.controllers import ExpertController
from lcil.control.runner import RunStep, run_command
from lcil.control.sequencer import DEFAULT_MAX_STEPS, RELEASED_OPENING, Controller, StateRecord
from lcil.control.world import SimWorld
from lcil.evaluation.metrics import ATTENTION_THRESHOLD
from lcil.language.natural import NaturalCommand
from lcil.perception.select import scene_detector
from lcil.perception.scoring import DetectionScore, slot_errors
from lcil.scene.commands import Command, expand
from lcil.scene.object_table import slot_mask
from lcil.scene.objects import SceneSpec
from lcil.sim import checks
from lcil.sim.panda import DEFAULT_VISUAL
from lcil.sim.table_top import CameraConfig, TableTop

SETTLE_SECONDS = 1.0  # before judging where the cups ended up
# When a place's cup stopped standing in its bin: it never stood there after its release;
# it stood and was knocked over during a later pick or place; it fell while the scene
# settled after the last step.
FALLS = ("release", "pick", "place", "settle")


@dataclass
class _Placed:
    """A placed cup the scorer watches until the command ends."""

    sub: "SubTaskOutcome"
    cup: int | None
    bins: list[int]
    stood: bool = False  # seen standing in one of ``bins`` since its release


@dataclass
class SubTaskOutcome:
    action: str
    text: str
    attention_correct: bool | None = None  # None when the controller has no attention (expert)
    # Slot-level confusion at the threshold: [[target marked, target missed], [other marked, other left]].
    attention_confusion: list[list[int]] | None = None
    success: bool = False  # pick: a cup the words fit is held, lifted; place: over the right bin at release
    success_strict: bool | None = None  # place: the cup rests in the right bin at the end
    steps: int = 0
    reason: str | None = None
    slot: int = 0  # the required sub-task this attempt served (recovery retries one)
    attempt: int = 0  # 0: the first attempt
    retry_reason: str | None = None
    # place: at release, the tool centre's distance (mm, seen from above) to the free slot
    # the expert would have used in the nearest bin the words fit
    release_offset_mm: float | None = None
    # place: when its cup stopped standing in a bin the words fit (None: it stands at the
    # end); one of FALLS, with the moment and the hand's whereabouts in ``fell_detail``
    fell: str | None = None
    fell_detail: str | None = None

    @property
    def succeeded(self) -> bool:
        """Successful, and for a place also strictly, once that has been judged."""
        return self.success and self.success_strict is not False


@dataclass
class CommandOutcome:
    seed: int
    kind: str
    command: str
    subtask_generation: bool = False
    expected_subtasks: int = 0
    subtasks: list[SubTaskOutcome] = field(default_factory=list)
    detection: DetectionScore = field(default_factory=DetectionScore)  # the first frame
    detection_pick_starts: DetectionScore = field(default_factory=DetectionScore)  # each later pick start's frame
    failure: str | None = None  # the module that failed first, and why
    construction: str | None = None  # a natural command's construction (lcil.language.natural)
    pick_starts_clean: list[bool] = field(default_factory=list)  # detection at each pick start after the first
    # At each pick start after the first, metres from every true bin's next free slot to
    # the detector's (bins it found): the slot the place that follows goes to.
    pick_start_slot_errors: list[list[float]] = field(default_factory=list)
    # Bins the runner sent past a slot the detector read as free where it had let go of a
    # cup (lcil.control.world.SimWorld), over every look
    slot_corrections: int = 0
    perturbation: str | None = None  # lcil.sim.perturb kind applied, if any
    perturbations: list[dict] = field(default_factory=list)  # its events: step, sub-task, object, size
    perturbation_checks: list[dict] = field(default_factory=list)  # what it requires of the end state
    recovery: bool = False
    attempts: list[SubTaskOutcome] = field(default_factory=list)  # every attempt; subtasks = the last per slot
    frames: list[np.ndarray] = field(default_factory=list)
    frame_labels: list[str] = field(default_factory=list)

    @property
    def completed(self) -> bool:
        """Every required sub-task succeeded, places judged strictly."""
        return (
            self.subtask_generation
            and len(self.subtasks) == self.expected_subtasks
            and all(s.succeeded for s in self.subtasks)
            and all(c["ok"] for c in self.perturbation_checks)
        )

    @property
    def completed_lenient(self) -> bool:
        return self.subtask_generation and len(self.subtasks) == self.expected_subtasks and all(s.success for s in self.subtasks)

    @property
    def retries(self) -> list[SubTaskOutcome]:
        return [a for a in self.attempts if a.retry_reason is not None]

    @property
    def completed_first_attempt(self) -> bool:
        """Completed with no retry: what the same run without recovery would have scored
        (a state that failed ended it there)."""
        return self.completed and not self.retries

    def to_dict(self) -> dict:
        """The verdicts, as ``lcil run`` prints them."""
        return {
            "command": self.command,
            "completed": self.completed,
            "failure": self.failure,
            "subtasks": [
                {"text": s.text, "success": s.success, "success_strict": s.success_strict, "steps": s.steps, "reason": s.reason,
                 "fell": s.fell}
                for s in self.subtasks
            ],
        }


def score_command(
    scene: SceneSpec,
    command: Command | NaturalCommand | str,
    controller: Controller | Callable[[TableTop], Controller] | str = "expert",
    camera: CameraConfig | None = None,
    detector: bool | str = True,
    record: bool = False,
    max_steps: int = DEFAULT_MAX_STEPS,
    kind: str | None = None,
    visual: str = DEFAULT_VISUAL,
    perturb: str | None = None,
    recovery: bool = False,
    on_move: str = "restart",
) -> CommandOutcome:
    """Execute ``command`` in ``scene`` with a controller and score it.

    ``controller``: a controller (an lcil checkpoint's), ``"expert"`` (the oracle), or
    a function that makes one for the simulated scene (controllers that need
    privileged state, such as the oracle or a test's scripted mistakes).
    ``perturb``: a :mod:`lcil.sim.perturb` kind applied while the command runs (thesis
    sorting and kitting commands). ``recovery``: the runner's retry states and
    closed-loop perception (:func:`lcil.control.runner.run_command`, as ``on_move``).
    ``detector``: True for the hue detector, a trained detector's folder
    (:mod:`lcil.perception.learned`), False for ground-truth tables.
    """
    camera = camera or CameraConfig()
    text = command if isinstance(command, str) else command.text
    outcome = CommandOutcome(int(scene.seed or 0), kind or getattr(command, "kind", "command"), text)
    outcome.construction = getattr(command, "construction", None)
    outcome.recovery = recovery
    perturber, spares = None, ()
    if perturb is not None:
        from lcil.sim.perturb import PerturbError, Perturber, command_facts, spare_color

        if not isinstance(command, Command):
            raise PerturbError("perturbations run on the thesis's sorting and kitting commands (lcil.scene.commands)")
        facts = command_facts(command, scene)
        perturber = Perturber(perturb, outcome.seed, facts)
        spare = spare_color(perturb, facts, scene, outcome.seed)
        spares = (spare,) if spare else ()
        outcome.perturbation = perturb
    sim = TableTop(scene, camera, visual=visual, spare_cups=spares)
    try:
        scorer = Scorer(sim, outcome)
        world = SimWorld(sim, scene_detector(detector, sim.calibration(), sim.scene.world), record=record, on_look=scorer.look, perturber=perturber)
        # Sub-task generation: the parser on what the camera shows, against the
        # expansion of the command on the true scene.
        if isinstance(command, Command):
            truth = expand(command, scene)
        else:  # a natural command knows its meaning; plain text has none to check against
            truth = command.subtasks(scene) if hasattr(command, "subtasks") else None
        if truth is not None:  # known before parsing, so a parser failure still counts its sub-tasks
            outcome.expected_subtasks = len(truth)
        ctrl = _make_controller(controller, sim)
        scorer.controller = ctrl
        run = run_command(text, world, ctrl, max_steps=max_steps, watcher=scorer, recovery=recovery, on_move=on_move)
        outcome.frames, outcome.frame_labels = world.frames, world.frame_labels
        outcome.slot_corrections = world.slot_corrections
        if perturber is not None:
            perturber.finish()
            outcome.perturbations = [e.to_dict() for e in perturber.events]
        if run.parse_error is not None:
            outcome.failure = f"parser: {run.parse_error}"
            return outcome
        if truth is not None:
            outcome.subtask_generation = [(s.action, s.type, s.color, s.size) for s in run.steps] == [
                (t.action, t.phrase.type, t.phrase.color, t.phrase.size) for t in truth
            ]
        else:
            outcome.expected_subtasks = len(run.steps)
            outcome.subtask_generation = True
        sim.settle(SETTLE_SECONDS)
        scorer.judge_places()
        outcome.attempts = list(outcome.subtasks)
        last = {a.slot: a for a in outcome.attempts}  # judged per attempt, reported per required sub-task
        outcome.subtasks = [last[k] for k in sorted(last)]
        if perturber is not None:
            outcome.perturbation_checks = perturber.requirements(sim)
            if perturber.added is not None and perturber.facts.grows:
                outcome.expected_subtasks += 2  # the command now covers one more cup
        failed = run.sequence.failure
        if failed is not None:
            outcome.failure = f"control: {failed.reason}"
        if outcome.failure is None and not outcome.subtask_generation:
            outcome.failure = "parser: the sub-tasks differ from the command's expansion"
        if outcome.failure is None and not outcome.completed:
            bad = next((s for s in outcome.subtasks if not s.succeeded), None)
            unmet = next((c["reason"] for c in outcome.perturbation_checks if not c["ok"]), None)
            if bad is not None:
                outcome.failure = f"control: {bad.reason or bad.action + ' did not succeed'}"
            elif unmet is not None:  # every sub-task succeeded, but the perturbation's requirement was not met
                outcome.failure = f"control: {unmet}"
            else:  # fewer sub-tasks than the command requires (a grown command not followed)
                outcome.failure = (f"control: {len(outcome.subtasks)} of the {outcome.expected_subtasks} sub-tasks "
                                   "the command requires were carried out")
    finally:
        sim.close()
    return outcome


def _make_controller(controller, sim: TableTop) -> Controller:
    if isinstance(controller, str):
        if controller != "expert":
            raise ValueError(f"unknown controller {controller!r}; pass a controller or 'expert'")
        return ExpertController(sim)
    if not hasattr(controller, "act"):
        return controller(sim)
    return controller


class Scorer:
    """The runner's watcher: judges each look and each sub-task against the simulator's ground truth."""

    def __init__(self, sim: TableTop, outcome: CommandOutcome):
        self.sim, self.outcome = sim, outcome
        self.controller = None  # set before the run; its attention (if any) is read on the first step
        self.held: int | None = None  # the cup the last pick lifted
        self.places: list[_Placed] = []  # each place's outcome, cup and the bins its words fit
        self._fits: list[int] = []
        self._release_seen = False
        self._looks = 0

    # -- detection: the first look is the command's first frame, the rest are pick starts --

    def look(self, truth: np.ndarray, truth_objects: list[int], detections: list) -> None:
        score = self.outcome.detection if self._looks == 0 else self.outcome.detection_pick_starts
        clean = score.add([(int(r[0]), tuple(r[1:5])) for r in truth if r[0]], [(d.class_id, d.bbox) for d in detections])
        if self._looks > 0:
            self.outcome.pick_starts_clean.append(clean)
            self.outcome.pick_start_slot_errors.append(slot_errors(truth, detections, self.sim.table_calibration()))
        self._looks += 1

    # -- the FSM's hooks -------------------------------------------------------------------

    def start(self, state: StateRecord, observation: dict) -> None:
        """Before the controller starts: which free objects the words fit."""
        step: RunStep = state.subtask
        self._fits = checks.fitting_objects(self.sim, step.type, step.color, step.size)
        self.outcome.subtasks.append(
            SubTaskOutcome(step.action, step.text, slot=state.slot, attempt=state.attempt, retry_reason=state.retry_reason)
        )
        self._release_seen = False

    def step(self, state: StateRecord, world: SimWorld) -> None:
        step: RunStep = state.subtask
        self._watch_places(state)
        attention = getattr(self.controller, "attention", None)
        if state.steps == 1 and attention is not None:  # the policy scores the objects on its first step
            self._judge_attention(self.outcome.subtasks[-1], np.asarray(attention), world.slot_objects)
        if step.action != "place" or self._release_seen or self.held is None:
            return
        if checks.released(self.sim, self.held, world.gripper_opening(), RELEASED_OPENING):
            self._judge_release(self.outcome.subtasks[-1])

    def end(self, state: StateRecord, world: SimWorld) -> None:
        sub = self.outcome.subtasks[-1]
        sub.steps = state.steps
        sub.reason = state.reason
        step: RunStep = state.subtask
        if step.action == "pick":
            self.held = checks.held_cup(self.sim)  # the recorder's check: lifted, between both pads
            sub.success = self.held is not None and self.held in self._fits
            if self.held is None and sub.reason is None:
                sub.reason = "pick: no cup was lifted"
            elif not sub.success and sub.reason is None:
                sub.reason = f"pick: lifted the {self.sim.scene.objects[self.held].label}, which the words do not fit"
        else:
            if not self._release_seen and self.held is not None and world.gripper_opening() >= RELEASED_OPENING:
                # The machine ended the state on the step the gripper opened, before the
                # pads had left the cup: judge the release where the gripper is now.
                self._judge_release(sub)
            self.places.append(_Placed(sub, self.held, list(self._fits)))
            self._watch_places(state)  # a cup set down upright stands from here
            if not self._release_seen and sub.reason is None:
                sub.reason = "place: the cup was never released"
            self.held = None

    # -- verdicts ----------------------------------------------------------------------------

    def _judge_attention(self, sub: SubTaskOutcome, attention: np.ndarray, slot_objects: list[int | None]) -> None:
        """Thesis 4.1.3: attention is right when exactly the slots the words fit pass the threshold."""
        mask = slot_mask(slot_objects, self._fits)
        marked = attention[: len(mask)] >= ATTENTION_THRESHOLD
        sub.attention_correct = bool(np.array_equal(marked, mask))
        n = len(slot_objects)  # filled slots only: empty padding is not a decision
        m, k = mask[:n], marked[:n]
        sub.attention_confusion = [
            [int((m & k).sum()), int((m & ~k).sum())],
            [int((~m & k).sum()), int((~m & ~k).sum())],
        ]

    def _judge_release(self, sub: SubTaskOutcome) -> None:
        """The thesis's place: the gripper is over a bin the words fit when it lets go."""
        self._release_seen = True
        sub.success = checks.over_any_bin(self.sim, self._fits)
        sub.release_offset_mm = checks.release_offset(self.sim, self._fits, self.held)

    def _standing(self, placed: _Placed) -> bool:
        return placed.cup is not None and any(checks.cup_in_bin(self.sim, placed.cup, b) for b in placed.bins)

    def _watch_places(self, state: StateRecord) -> None:
        """Every step: which placed cups stand in their bins, and the moment one that stood
        stops (knocked by the hand, or by the next cup put down beside it)."""
        for placed in self.places:
            if self._standing(placed):
                placed.stood = True
                placed.sub.fell = placed.sub.fell_detail = None  # knocked, but it stands again
            elif placed.stood and placed.sub.fell is None:
                step: RunStep = state.subtask
                c = self.sim.object_state(placed.cup).position
                hand = self.sim.tcp_position()
                placed.sub.fell = step.action
                placed.sub.fell_detail = (
                    f"knocked over during {step.action} '{step.text}' at its step {state.steps}, the hand "
                    f"{1000 * float(np.hypot(*(hand[:2] - c[:2]))):.0f} mm from it and {1000 * float(hand[2]):.0f} mm "
                    "above the table"
                )

    def judge_places(self) -> None:
        """The strict place: after the whole command, each placed cup stands in its bin;
        for one that does not, when it stopped standing there."""
        for placed in self.places:
            sub, cup = placed.sub, placed.cup
            sub.success_strict = self._standing(placed)
            if sub.success_strict:
                sub.fell = sub.fell_detail = None
                continue
            if sub.fell is None:
                sub.fell = "settle" if placed.stood else "release"
                sub.fell_detail = (
                    "fell after the last step, while the scene settled" if placed.stood
                    else "never stood in the bin after its release"
                )
            if sub.reason is None:
                where = "" if cup is None else f" (at {np.round(self.sim.object_state(cup).position[:2], 3).tolist()})"
                sub.reason = f"place: the cup is not standing in the bin at the end{where}; {sub.fell_detail}"
