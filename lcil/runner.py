"""The hierarchical runner: detector -> parser -> sub-task FSM -> policy, in the simulator.

``run_command`` executes one high-level command in one scene and returns a
:class:`CommandOutcome` with everything the evaluation scores (thesis 4.1.3):
whether the parser's sub-tasks were right, detection, attention at the start of
each sub-task, and the physical outcome of every pick and place.

Controllers: :class:`PolicyController` (an lcil checkpoint) or
:class:`ExpertController` (the scripted expert, with privileged state: the oracle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lcil.commands import HOME_XY, Command, expand
from lcil.language.parser import ParseError, SceneObject, parse
from lcil.object_table import SLOTS
from lcil.objects import SceneSpec
from lcil.perception.detector import ColorDetector
from lcil.perception.evaluate import DetectionScore, match_detection
from lcil.sampler import point_to_bin_distance
from lcil.sequencer import RELEASED_OPENING, ControllerError, Sequencer, StateRecord
from lcil.sim.scene import CameraConfig, TableTop

ATTENTION_THRESHOLD = 0.95  # thesis 4.1.3
SETTLE_SECONDS = 1.0  # before judging where the cups ended up


# -- controllers -----------------------------------------------------------------------------


class PolicyController:
    """An lcil checkpoint, driven the way lerobot-eval drives it."""

    def __init__(self, checkpoint: str | Path, device: str = "cpu"):
        from lcil.policy_bench import load_policy

        self.policy, self.pre, self.post = load_policy(str(checkpoint), device)
        self.device = device
        self.text = ""

    def start(self, subtask, observation: dict) -> None:
        self.policy.reset()
        self.text = subtask.text

    def act(self, observation: dict) -> np.ndarray:
        import torch

        batch = {
            "observation.state": torch.as_tensor(observation["state"], dtype=torch.float32)[None],
            "observation.environment_state": torch.as_tensor(observation["table"].reshape(-1), dtype=torch.float32)[None],
            "task": [self.text],
        }
        with torch.inference_mode():
            action = self.post(self.policy.select_action(self.pre(batch)))
        return action[0].cpu().numpy()

    @property
    def phase(self) -> float:
        p = self.policy.last_phase
        return 0.0 if p is None else float(p[0])

    @property
    def attention(self) -> np.ndarray | None:
        a = self.policy.last_attention
        return None if a is None else a[0].cpu().numpy()

    @property
    def selected_slot(self) -> int | None:
        s = self.policy.selected_slot
        return None if s is None else int(s[0])


class ExpertController:
    """The scripted expert on the same FSM: it reads the simulator, not the words."""

    def __init__(self, sim: TableTop):
        from lcil.expert import ScriptedExpert

        self.sim = sim
        self.expert = ScriptedExpert(sim)
        self.actions = np.zeros((1, 8), np.float32)
        self.t = 0
        self.attention = None
        self.selected_slot = None

    def start(self, subtask, observation: dict) -> None:
        target = subtask.target_in_scene
        if target is None:
            # Nothing the words fit is left (a spurious detection asked for one pick too
            # many, or an earlier place knocked the cup away): the FSM records why.
            raise ControllerError(f"{subtask.action}: no free {subtask.type} fits '{subtask.text}'")
        from lcil.expert import ExpertError

        try:
            plan = self.expert.plan_pick(target) if subtask.action == "pick" else self.expert.plan_place(target)
        except ExpertError as exc:
            raise ControllerError(f"{subtask.action}: the expert cannot plan it: {exc}") from exc
        self.actions = plan.actions
        self.t = 0

    def act(self, observation: dict) -> np.ndarray:
        a = self.actions[min(self.t, len(self.actions) - 1)]
        self.t += 1
        return a

    @property
    def phase(self) -> float:
        return min(1.0, self.t / len(self.actions))


# -- the world the FSM acts in ----------------------------------------------------------------


@dataclass
class RunStep:
    """A sub-task as the runner executes it: the parser's step plus where it lands."""

    action: str
    type: str
    color: str | None
    text: str
    target_in_scene: int | None = None  # the scene object the words resolve to (oracle / scoring)


class SimWorld:
    """The simulator seen through the detector (or ground truth), as the FSM's world."""

    def __init__(self, sim: TableTop, detector: ColorDetector | None, record: bool = False):
        self.sim = sim
        self.detector = detector
        self.record = record
        self.frames: list[np.ndarray] = []
        self.frame_labels: list[str] = []  # the sub-task each recorded frame belongs to
        self.current_text = ""
        self.table = np.zeros((SLOTS, 7), np.float32)
        self.slot_objects: list[int | None] = []
        self.detection = DetectionScore()
        self.looks_clean: list[bool] = []  # per look: every object found, nothing spurious

    def look(self) -> None:
        """Detect at the start of each pick (the thesis's fix: the arm is home then)."""
        truth, truth_objects = self.sim.object_table()
        if self.detector is None:
            self.table, self.slot_objects = truth, truth_objects
            return
        image = self.sim.render()
        table, detections = self.detector.object_table(image)
        self.table = table
        self.slot_objects = [match_detection(d, truth, truth_objects) for d in detections]
        clean = self.detection.add(
            [(int(r[0]), tuple(r[1:5])) for r in truth if r[0]], [(d.class_id, d.bbox) for d in detections]
        )
        self.looks_clean.append(clean)

    def observe(self, subtask, first: bool) -> dict:
        if first and subtask.action == "pick":
            self.look()
        self.current_text = subtask.text
        return {"state": self.sim.state(), "table": self.table, "text": subtask.text}

    def step(self, action: np.ndarray) -> None:
        self.sim.step(action)
        if self.record:
            self.frames.append(self.sim.render())
            self.frame_labels.append(self.current_text)

    def gripper_opening(self) -> float:
        return float(self.sim.state()[7])


# -- one command ------------------------------------------------------------------------------


@dataclass
class SubTaskOutcome:
    action: str
    text: str
    attention_correct: bool | None = None  # None when the controller has no attention (expert)
    attention_targets: int = 0
    attention_pick: bool = True
    # Slot-level confusion at the threshold: [[target marked, target missed], [other marked, other left]].
    attention_confusion: list[list[int]] | None = None
    success: bool = False  # pick: a cup the words fit is held, lifted; place: over the right bin at release
    success_strict: bool | None = None  # place: the cup rests in the right bin at the end
    steps: int = 0
    reason: str | None = None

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
    detection: DetectionScore = field(default_factory=DetectionScore)
    detection_pick_starts: DetectionScore = field(default_factory=DetectionScore)
    failure: str | None = None  # the module that failed first, and why
    pick_starts_clean: list[bool] = field(default_factory=list)  # detection at each pick start, in order
    frames: list[np.ndarray] = field(default_factory=list)
    frame_labels: list[str] = field(default_factory=list)

    @property
    def completed(self) -> bool:
        """Every required sub-task succeeded, places judged strictly."""
        return (
            self.subtask_generation
            and len(self.subtasks) == self.expected_subtasks
            and all(s.succeeded for s in self.subtasks)
        )

    @property
    def completed_lenient(self) -> bool:
        return self.subtask_generation and len(self.subtasks) == self.expected_subtasks and all(s.success for s in self.subtasks)


def scene_objects(table: np.ndarray, camera: CameraConfig) -> list[SceneObject]:
    """Parser input from an object table: type, colour, position from the box."""
    from lcil.objects import decode_class

    out = []
    for row in table:
        decoded = decode_class(row[0])
        if decoded is None:
            continue
        obj_type, color = decoded
        out.append(SceneObject(obj_type, color, _xy_from_pixels((row[1] + row[3]) / 2, (row[2] + row[4]) / 2, camera)))
    return out


def _xy_from_pixels(u: float, v: float, camera: CameraConfig) -> tuple[float, float]:
    """Table-plane robot coordinates of a normalised image point (top-down camera)."""
    from lcil.perception.detector import CAMERA_X, pixels_per_metre

    ppm = pixels_per_metre(camera.height)
    col, row = u * camera.width, v * camera.height
    return CAMERA_X - (row - camera.height / 2) / ppm, -(col - camera.width / 2) / ppm


def run_command(
    scene: SceneSpec,
    command: Command | str,
    controller: str | PolicyController = "expert",
    camera: CameraConfig | None = None,
    detector: bool = True,
    record: bool = False,
    max_steps: int = 150,
    kind: str | None = None,
) -> CommandOutcome:
    """Execute ``command`` in ``scene`` with the policy (or the expert) and score it."""
    camera = camera or CameraConfig()
    text = command.text if isinstance(command, Command) else command
    outcome = CommandOutcome(int(scene.seed or 0), kind or getattr(command, "kind", "command"), text)
    sim = TableTop(scene, camera)
    try:
        world = SimWorld(sim, ColorDetector() if detector else None, record=record)
        # Sub-task generation: the parser on what the camera shows, against the
        # expansion of the command on the true scene.
        world.look()
        outcome.detection = world.detection
        world.detection = outcome.detection_pick_starts
        truth = expand(command, scene) if isinstance(command, Command) else None
        if truth is not None:  # known before parsing, so a parser failure still counts its sub-tasks
            outcome.expected_subtasks = len(truth)
        try:
            steps = parse(text, scene_objects(world.table, camera))
        except ParseError as exc:
            outcome.failure = f"parser: {exc}"
            return outcome
        if truth is not None:
            outcome.subtask_generation = [(s.action, s.type, s.color) for s in steps] == [
                (t.action, t.phrase.type, t.phrase.color) for t in truth
            ]
        else:
            outcome.expected_subtasks = len(steps)
            outcome.subtask_generation = True
        run_steps = [RunStep(s.action, s.type, s.color, s.text) for s in steps]
        ctrl = ExpertController(sim) if controller == "expert" else controller
        scorer = _Scorer(sim, world, ctrl, outcome)
        seq = Sequencer(run_steps, ctrl, max_steps=max_steps, on_start=scorer.start, on_step=scorer.step, on_end=scorer.end)
        result = seq.run(world)
        sim.settle(SETTLE_SECONDS)
        scorer.judge_places()
        failed = result.failure
        if failed is not None and outcome.failure is None:
            outcome.failure = f"control: {failed.reason}"
        if outcome.failure is None and not outcome.subtask_generation:
            outcome.failure = "parser: the sub-tasks differ from the command's expansion"
        if outcome.failure is None and not outcome.completed:
            bad = next(s for s in outcome.subtasks if not s.succeeded)
            outcome.failure = f"control: {bad.reason or bad.action + ' did not succeed'}"
        outcome.pick_starts_clean = world.looks_clean[1:]  # the first look is the first frame
        outcome.frames, outcome.frame_labels = world.frames, world.frame_labels
    finally:
        sim.close()
    return outcome


class _Scorer:
    """FSM hooks that judge each sub-task against the simulator's ground truth."""

    def __init__(self, sim: TableTop, world: SimWorld, controller, outcome: CommandOutcome):
        from lcil.expert import ScriptedExpert

        self.sim, self.world, self.ctrl, self.outcome = sim, world, controller, outcome
        self.checks = ScriptedExpert(sim)  # its physical success checks, whoever drives
        self.held: int | None = None  # the cup the last pick lifted
        self.places: list[tuple[SubTaskOutcome, int | None, list[int]]] = []  # outcome, cup, bins the words fit
        self._release_seen = False

    def _fits(self, step: RunStep) -> list[int]:
        """Free scene objects the step's words fit."""
        free = {i for i, _ in self.sim.free_objects()}
        if step.action == "place" and self.held is not None:
            free.discard(self.held)
        return [
            i
            for i, o in enumerate(self.sim.scene.objects)
            if i in free and o.type == step.type and (step.color is None or o.color == step.color)
        ]

    def start(self, state: StateRecord, observation: dict) -> None:
        """Before the controller starts: what the words fit, and (for the oracle) the
        object to act on: the fitting cup nearest the gripper's home, as recorded."""
        step: RunStep = state.subtask
        fits = self._fits(step)
        if step.action == "pick":
            fits.sort(key=lambda i: math.hypot(self.sim.scene.objects[i].x - HOME_XY[0], self.sim.scene.objects[i].y - HOME_XY[1]))
        step.target_in_scene = fits[0] if fits else None
        self.outcome.subtasks.append(SubTaskOutcome(step.action, step.text))
        self._release_seen = False
        self._fit_set = set(fits)

    def step(self, state: StateRecord, world) -> None:
        step: RunStep = state.subtask
        attention = getattr(self.ctrl, "attention", None)
        if state.steps == 1 and attention is not None:  # the policy scores the objects on its first step
            mask = np.array(
                [o in self._fit_set for o in self.world.slot_objects] + [False] * (SLOTS - len(self.world.slot_objects))
            )
            sub = self.outcome.subtasks[-1]
            sub.attention_targets = int(mask.sum())
            marked = np.asarray(attention)[: len(mask)] >= ATTENTION_THRESHOLD
            sub.attention_correct = bool(np.array_equal(marked, mask))
            n = len(self.world.slot_objects)  # filled slots only: empty padding is not a decision
            m, k = mask[:n], marked[:n]
            sub.attention_confusion = [
                [int((m & k).sum()), int((m & ~k).sum())],
                [int((~m & k).sum()), int((~m & ~k).sum())],
            ]
        if step.action != "place" or self._release_seen or self.held is None:
            return
        if world.gripper_opening() >= RELEASED_OPENING and not self.sim.cup_touches_pads(self.held):
            self._judge_release(self.outcome.subtasks[-1])

    def _judge_release(self, sub: SubTaskOutcome) -> None:
        """The thesis's place: the gripper is over a bin the words fit when it lets go."""
        self._release_seen = True
        x, y, _ = self.sim.tcp_position()
        sub.success = any(point_to_bin_distance(x, y, self.sim.scene.objects[b]) == 0.0 for b in self._fit_set)

    def end(self, state: StateRecord, world) -> None:
        sub = self.outcome.subtasks[-1]
        sub.steps = state.steps
        sub.reason = state.reason
        step: RunStep = state.subtask
        if step.action == "pick":
            self.held = None
            for cup in self.sim.scene.cups:
                if self.checks.pick_failure(cup) is None:  # the recorder's check: lifted, between both pads
                    self.held = cup
            sub.success = self.held is not None and self.held in self._fit_set
            if self.held is None and sub.reason is None:
                sub.reason = "pick: no cup was lifted"
            elif not sub.success and sub.reason is None:
                sub.reason = f"pick: lifted the {self.sim.scene.objects[self.held].label}, which the words do not fit"
        else:
            if not self._release_seen and self.held is not None and world.gripper_opening() >= RELEASED_OPENING:
                # The machine ended the state on the step the gripper opened, before the
                # pads had left the cup: judge the release where the gripper is now.
                self._judge_release(sub)
            self.places.append((sub, self.held, sorted(self._fit_set)))
            if not self._release_seen and sub.reason is None:
                sub.reason = "place: the cup was never released"
            self.held = None

    def judge_places(self) -> None:
        """The strict place: after the whole command, each placed cup stands in its bin."""
        for sub, cup, bins in self.places:
            sub.success_strict = cup is not None and any(self.sim.cup_in_bin(cup, b) for b in bins)
            if not sub.success_strict and sub.reason is None:
                where = "" if cup is None else f" (at {np.round(self.sim.object_state(cup).position[:2], 3).tolist()})"
                sub.reason = f"place: the cup is not standing in the bin at the end{where}"

