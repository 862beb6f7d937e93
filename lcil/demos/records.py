"""In-memory records of what the expert did: one per sub-task, grouped per command.

Both sinks (LeRobot dataset, MCAP log) write from these records, and the MCAP
reader rebuilds them, so a converted log and a direct recording go through the
same code into the dataset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lcil.scene.objects import COLOR_NAMES, SceneSpec


@dataclass
class EpisodeRecord:
    """One sub-task demonstration, frame-aligned: observation t, then action t."""

    subtask_index: int  # position in the command's sub-task list
    action: str  # "pick" | "place"
    task: str  # the instruction the dataset frames carry
    canonical_task: str  # the canonical wording of the same instruction
    target_slot: int  # object-table slot of the object acted on
    target_mask: np.ndarray  # (SLOTS,) 1 where an object fits the instruction
    object_table: np.ndarray  # (SLOTS, SLOT_FEATURES) as seen at the start of the sub-task's pick
    states: np.ndarray  # (T, 8) float32
    actions: np.ndarray  # (T, 8) float32
    images: np.ndarray  # (T, H, W, 3) uint8
    success: bool
    failure: str | None = None  # why it failed, when it did
    views: dict[str, np.ndarray] = field(default_factory=dict)  # extra cameras' (T, H, W, 3) frames, by view

    @property
    def length(self) -> int:
        return len(self.states)

    def phase(self) -> np.ndarray:
        """Phase targets phi* = t / (T - 1) (thesis 4.1.1)."""
        return np.linspace(0.0, 1.0, self.length, dtype=np.float32) if self.length > 1 else np.zeros(1, np.float32)

    def phase_step(self) -> float:
        """Phase progression target dphi* = 1 / (T - 1)."""
        return 1.0 / (self.length - 1) if self.length > 1 else 0.0


@dataclass
class CommandRecord:
    """One scene and one high-level command: the unit of an MCAP log file."""

    scene: SceneSpec
    command: str
    command_kind: str  # "sorting" | "kitting"
    subtask_count: int  # sub-tasks the command expands to (recorded or not)
    fps: int
    episodes: list[EpisodeRecord] = field(default_factory=list)
    # Other wordings of the same command, each expanding to the same sub-tasks (the
    # command episodes' ``task_aug`` annotations).
    paraphrases: tuple[str, ...] = ()

    @property
    def seed(self) -> int:
        return int(self.scene.seed)

    def successful(self) -> list[EpisodeRecord]:
        return [e for e in self.episodes if e.success]

    def failures(self) -> list[EpisodeRecord]:
        return [e for e in self.episodes if not e.success]

    def complete(self) -> bool:
        """Every sub-task of the command was recorded and succeeded: a whole command episode."""
        return len(self.episodes) == self.subtask_count and all(e.success for e in self.episodes)


def reason_kind(failure: str | None) -> str:
    """Group failure messages by their cause, without object-specific details."""
    text = failure or "unknown"
    head = text.split(" (")[0]
    for colour in COLOR_NAMES:
        head = head.replace(f"{colour} ", "")
    return head
