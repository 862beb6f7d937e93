"""The scripted expert through one scene's command, every sub-task recorded in memory.

This is the simulation half of recording (the recorder writes the records to
LeRobot datasets and MCAP logs) and what the detector benchmark, the env plug-in
and ``lcil detect`` use to bring a scene to the middle of its command.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from lcil.demos.records import CommandRecord, EpisodeRecord
from lcil.scene.commands import Command, SubTask, draw_command, expand
from lcil.scene.object_table import slot_mask
from lcil.scene.objects import SceneError, SceneSpec
from lcil.scene.sampler import SPLITS, SceneConfig, sample_scene
from lcil.sim import checks
from lcil.sim.expert import ExpertError, ScriptedExpert
from lcil.sim.panda import DEFAULT_VISUAL, VISUALS
from lcil.sim.table_top import CameraConfig, TableTop
from lcil.sim.views import check_views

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
class DemoSettings:
    """Everything that decides what a scene seed demonstrates, apart from the seed."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    fps: int = 10
    split: str = "train"
    labels: str = "varied"  # a key of LABELERS
    visual: str = DEFAULT_VISUAL  # the Panda's visual model (lcil.sim.panda.VISUALS): looks only, same physics
    cameras: tuple[str, ...] = ()  # extra views recorded beside the top camera (lcil.sim.views.VIEWS)

    def __post_init__(self) -> None:
        if self.labels not in LABELERS:
            raise SceneError(f"unknown label style {self.labels!r}; choose from {', '.join(LABELERS)}")
        if self.visual not in VISUALS:
            raise SceneError(f"unknown visual model {self.visual!r}; choose from {', '.join(VISUALS)}")
        try:
            object.__setattr__(self, "cameras", check_views(self.cameras))
        except ValueError as exc:
            raise SceneError(str(exc)) from None

    def table_top(self, scene: SceneSpec) -> TableTop:
        """The scene compiled with these settings' camera, control rate and visual model."""
        return TableTop(scene, self.camera, self.fps, self.visual, views=self.cameras)


def command_rng(seed: int, split: str) -> np.random.Generator:
    """The stream that draws a scene's command and labels, independent of its layout."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS[split], 1]))


def paraphrase_rng(seed: int, split: str) -> np.random.Generator:
    """A stream of its own for the command's paraphrases, so adding them changed no label."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS[split], 2]))


PARAPHRASES = 4  # wordings drawn per command; duplicates of the command or of each other dropped


def command_paraphrases(command: Command, seed: int, split: str, n: int = PARAPHRASES) -> tuple[str, ...]:
    """Other wordings of ``command`` ("move every red mug into the blue box", ...)."""
    from lcil.language.generator import command_wording, surface

    rng = paraphrase_rng(seed, split)
    seen, out = {command.text}, []
    for _ in range(n):
        text = surface(command_wording(command, rng))
        if text not in seen:
            seen.add(text)
            out.append(text)
    return tuple(out)


def plan_scene(seed: int, settings: DemoSettings) -> tuple[SceneSpec, Command, list[SubTask], np.random.Generator]:
    """The scene, its command and the sub-tasks, without simulating anything."""
    scene = sample_scene(seed, settings.scene, settings.split)
    rng = command_rng(seed, settings.split)
    command = draw_command(scene, rng)
    return scene, command, expand(command, scene), rng


def perform(sim: TableTop, subtasks: Sequence[SubTask]) -> None:
    """The expert performs ``subtasks`` in order, unrecorded (to set up a later state)."""
    expert = ScriptedExpert(sim)
    for subtask in subtasks:
        for action in expert.plan(subtask).actions:
            sim.step(action)


def record_command(seed: int, settings: DemoSettings, max_subtasks: int | None = None, images: bool = True) -> CommandRecord:
    """Simulate scene ``seed``: the expert performs its command's sub-tasks in order.

    Stops at the first failed sub-task (the scene no longer matches the command);
    the failure is kept in the record, flagged. ``max_subtasks`` cuts the command
    short (the recorder uses it to stop exactly at the requested episode count).
    ``images=False`` skips rendering (black frames): for measuring the physics alone.
    """
    scene, command, subtasks, rng = plan_scene(seed, settings)
    labeler = LABELERS[settings.labels]
    record = CommandRecord(
        scene, command.text, command.kind, len(subtasks), settings.fps,
        paraphrases=command_paraphrases(command, seed, settings.split),
    )
    sim = settings.table_top(scene)
    expert = ScriptedExpert(sim)
    table, slot_objects, held = None, None, None
    try:
        for index, subtask in enumerate(subtasks[:max_subtasks]):
            if subtask.action == "pick":
                # Like the runner, look at the table at the start of each pick: the arm is
                # at home then and hides nothing. The place that follows uses the same view.
                table, slot_objects = sim.object_table()
                held = subtask.target
            episode = _run_subtask(sim, expert, subtask, index, table, slot_objects, held, labeler(subtask, rng), images)
            record.episodes.append(episode)
            if not episode.success:
                break
    finally:
        sim.close()
    return record


def _run_subtask(sim, expert, subtask, index, table, slot_objects, held, label, render: bool) -> EpisodeRecord:
    episode = EpisodeRecord(
        subtask_index=index,
        action=subtask.action,
        task=label,
        canonical_task=subtask.text,
        target_slot=slot_objects.index(subtask.target),
        target_mask=slot_mask(slot_objects, subtask.matches).astype(np.float32),
        object_table=table.copy(),
        states=np.zeros((0, 8), np.float32),
        actions=np.zeros((0, 8), np.float32),
        images=np.zeros((0, sim.camera.height, sim.camera.width, 3), np.uint8),
        success=False,
        views={v: np.zeros((0, sim.camera.height, sim.camera.width, 3), np.uint8) for v in sim.views},
    )
    try:
        plan = expert.plan(subtask)
    except ExpertError as exc:
        episode.failure = f"{subtask.action}: {exc}"
        return episode
    n = len(plan.actions)
    states = np.empty((n, 8), np.float32)
    images = (np.empty if render else np.zeros)((n, sim.camera.height, sim.camera.width, 3), np.uint8)
    views = {v: (np.empty if render else np.zeros)(images.shape, np.uint8) for v in sim.views}
    for t, action in enumerate(plan.actions):
        states[t] = sim.state()
        if render:
            images[t] = sim.render()
            for v, frames in views.items():
                frames[t] = sim.render(v)
        sim.step(action)
    episode.states, episode.actions, episode.images, episode.views = states, plan.actions.copy(), images, views
    if subtask.action == "pick":
        episode.failure = checks.pick_failure(sim, subtask.target)
    else:
        episode.failure = checks.place_failure(sim, held, subtask.target)
    episode.success = episode.failure is None
    return episode
