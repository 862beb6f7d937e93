"""Run the scripted expert through one scene's command and record every sub-task."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lcil.commands import SubTask, draw_command, expand
from lcil.object_table import SLOTS
from lcil.objects import SceneError
from lcil.sampler import SPLITS, SceneConfig, sample_scene
from lcil.sim.scene import CameraConfig, TableTop
from lcil.expert import ExpertError, ScriptedExpert
from recorders.episode import CommandRecord, EpisodeRecord

# Chooses the instruction a frame carries for a sub-task: a wording from the
# language generator ("grab the red mug", "pick the red cup up", ...), or the
# canonical text. The canonical text is kept beside it in every case.
Labeler = Callable[[SubTask, np.random.Generator], str]


def canonical_label(subtask: SubTask, rng: np.random.Generator) -> str:
    return subtask.text


def varied_label(subtask: SubTask, rng: np.random.Generator) -> str:
    from lcil.language.generator import paraphrase_subtask

    return paraphrase_subtask(subtask, rng)


LABELERS: dict[str, Labeler] = {"varied": varied_label, "canonical": canonical_label}


@dataclass(frozen=True)
class RecordSettings:
    """Everything that decides what a scene seed records, apart from the seed."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    fps: int = 10
    split: str = "train"
    labels: str = "varied"  # a key of LABELERS

    def __post_init__(self) -> None:
        if self.labels not in LABELERS:
            raise SceneError(f"unknown label style {self.labels!r}; choose from {', '.join(LABELERS)}")


def command_rng(seed: int, split: str) -> np.random.Generator:
    """The stream that draws a scene's command and labels, independent of its layout."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS[split], 1]))


def plan_scene(seed: int, settings: RecordSettings):
    """The scene, its command and the sub-tasks, without simulating anything."""
    scene = sample_scene(seed, settings.scene, settings.split)
    rng = command_rng(seed, settings.split)
    command = draw_command(scene, rng)
    return scene, command, expand(command, scene), rng


def record_command(seed: int, settings: RecordSettings, max_subtasks: int | None = None) -> CommandRecord:
    """Simulate scene ``seed``: the expert performs its command's sub-tasks in order.

    Stops at the first failed sub-task (the scene no longer matches the command);
    the failure is kept in the record, flagged. ``max_subtasks`` cuts the command
    short (the recorder uses it to stop exactly at the requested episode count).
    """
    scene, command, subtasks, rng = plan_scene(seed, settings)
    labeler = LABELERS[settings.labels]
    record = CommandRecord(scene, command.text, command.kind, len(subtasks), settings.fps)
    sim = TableTop(scene, settings.camera, settings.fps)
    expert = ScriptedExpert(sim)
    table, order, held = None, None, None
    try:
        for index, subtask in enumerate(subtasks[:max_subtasks]):
            if subtask.action == "pick":
                # Like the runner, look at the table at the start of each pick: the arm is
                # at home then and hides nothing. The place that follows uses the same view.
                table, slot_objects = sim.object_table()
                slot_of = {obj: slot for slot, obj in enumerate(slot_objects)}
                held = subtask.target
            episode = _run_subtask(sim, expert, subtask, index, table, slot_of, held, labeler(subtask, rng))
            record.episodes.append(episode)
            if not episode.success:
                break
    finally:
        sim.close()
    return record


def _run_subtask(sim, expert, subtask, index, table, slot_of, held, label) -> EpisodeRecord:
    mask = np.zeros(SLOTS, dtype=np.float32)
    mask[[slot_of[i] for i in subtask.matches]] = 1.0
    episode = EpisodeRecord(
        subtask_index=index,
        action=subtask.action,
        task=label,
        canonical_task=subtask.text,
        target_slot=slot_of[subtask.target],
        target_mask=mask,
        object_table=table.copy(),
        states=np.zeros((0, 8), np.float32),
        actions=np.zeros((0, 8), np.float32),
        images=np.zeros((0, sim.camera.height, sim.camera.width, 3), np.uint8),
        success=False,
    )
    try:
        plan = expert.plan_pick(subtask.target) if subtask.action == "pick" else expert.plan_place(subtask.target)
    except ExpertError as exc:
        episode.failure = f"{subtask.action}: {exc}"
        return episode
    n = len(plan.actions)
    states = np.empty((n, 8), np.float32)
    images = np.empty((n, sim.camera.height, sim.camera.width, 3), np.uint8)
    for t, action in enumerate(plan.actions):
        states[t] = sim.state()
        images[t] = sim.render()
        sim.step(action)
    episode.states, episode.actions, episode.images = states, plan.actions.copy(), images
    if subtask.action == "pick":
        episode.failure = expert.pick_failure(subtask.target)
    else:
        episode.failure = expert.place_failure(held, subtask.target)
    episode.success = episode.failure is None
    return episode
