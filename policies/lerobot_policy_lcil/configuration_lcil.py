"""Configuration of the lcil policy: language-conditioned attention + movement primitives.

Sizes default to the thesis's (sections 3.2.3-3.2.6; loss weights from 4.1.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig, OptimizerConfig
from lerobot.optim.schedulers import CosineAnnealingWithWarmupSchedulerConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

# Dataset columns with the training labels (written by `lcil record`).
TARGET_SLOT = "lcil.target_slot"
TARGET_MASK = "lcil.target_mask"
PHASE = "lcil.phase"
PHASE_STEP = "lcil.phase_step"
START_STATE = "lcil.start_state"
# The action window as one row (written by `lcil train` into its training copy, see
# `action_window` below): the next `horizon` actions, and which of them lie past the
# episode's end (repeats of its last action, as LeRobot pads them).
ACTION_WINDOW = "lcil.action_window"
ACTION_WINDOW_PAD = "lcil.action_window_is_pad"
# Command episodes (`lcil record --episode command`): `task` is the whole command, so
# the active sub-task's instruction and start time are columns of their own.
SUBTASK_TEXT = "lcil.subtask"
SUBTASK_START = "lcil.subtask_start"
# The sub-task's key action (a pick's first closing command, a place's first opening
# one) and its phase, on every frame of the sub-task (written by `lcil train` into its
# training copy): where the hand must be when it grasps or lets go.
KEY_ACTION = "lcil.key_action"
KEY_PHASE = "lcil.key_phase"
# `lcil train`'s training copy holds the labels above (target slot and mask, phase and
# step, start state, window and its padding, the key action where asked) side by side
# in one float row, each element named "<label>[i]" in the copy's info.json; the
# policy splits the row back into the labels by those names. `datasets` reads a row
# column by column, so one column for seven took a third off a sample's read.
LABELS = "lcil.labels"
LABEL_KEYS = (
    TARGET_SLOT, TARGET_MASK, PHASE, PHASE_STEP, START_STATE, ACTION_WINDOW, ACTION_WINDOW_PAD, SUBTASK_TEXT, SUBTASK_START,
    KEY_ACTION, KEY_PHASE, LABELS,
)
ACTION_WINDOW_SOURCES = ("delta", "column")
# The object table lcil records and its runner and env give (lcil.scene.object_table's
# SLOTS x SLOT_FEATURES), repeated here: the plug-in reads lcil's language module only.
# A checkpoint of an older, smaller layout (the thesis's 6 slots x 7 fields) reads such
# a table cut to its own.
TABLE_SLOTS, TABLE_FIELDS = 10, 10
SIX_SLOT_LAYOUT = (6, 7)


@OptimizerConfig.register_subclass("lcil_adam")
@dataclass
class LcilAdamConfig(AdamConfig):
    """Adam as LeRobot's preset builds it, stepping every tensor in one pass. On a CPU
    torch's Adam loops over the tensors one by one unless ``foreach`` is asked for
    (the same update; 4.2 -> 2.3 ms a step for lcil's 31 tensors on one core), and
    LeRobot's ``AdamConfig`` has no such field."""

    foreach: bool = True


@PreTrainedConfig.register_subclass("lcil")
@dataclass
class LcilConfig(PreTrainedConfig):
    """lcil policy (thesis chapter 3), as a LeRobot policy.

    Inputs: ``observation.state`` (joint angles + gripper), ``observation.environment_state``
    (the object table: slots of [class, box, action point, size, yaw]) and the ``task`` text,
    which the processor turns into GloVe word vectors. Images are not used: the
    object table is the image's summary (thesis 3.2.1).
    """

    n_obs_steps: int = 1
    fps: int = 10  # control rate; set from the dataset when training
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
            # The object table is already in [0, 1] image units plus class ids,
            # which the model one-hot encodes: normalising would blur the ids.
            "ENV": NormalizationMode.IDENTITY,
            "VISUAL": NormalizationMode.IDENTITY,
        }
    )

    # Language (3.2.3): up to 15 words of 50-d GloVe vectors, a GRU to s in R^32.
    max_words: int = 15
    word_dim: int = 50
    sentence_dim: int = 32

    # Objects (3.2.1): C slots of [class, x1, y1, x2, y2, px, py, size, turns, turn]
    # (lcil.scene.object_table). Checkpoints of the older 6 x 7 layout still load and
    # serve scenes of at most 6 objects (the table cut to their layout).
    slots: int = 10
    slot_features: int = 10
    # Class ids become one-hot type and colour (the thesis fed the raw id, a number
    # whose size means nothing to the network); "id" keeps the thesis's encoding.
    class_encoding: str = "onehot"
    n_colors: int = 6
    n_types: int = 4  # cup, bin, block, cylinder (ids 1-24); checkpoints from before the shapes axis: 2

    # Attention (3.3, 3.4): f_a maps [f_c, s] to 64, w_a to one score per slot.
    attention_dim: int = 64
    # Sub-task embedding (3.5): e = ReLU(W [F . Pi(a), s] + b) in R^32.
    embedding_dim: int = 32
    # Where the gripper starts every pick, in normalised image coordinates (the robot's
    # home, straight below the image's bottom edge); among slots that fit the words,
    # Pi picks the one nearest it, as the recorded demonstrations do.
    home_point: tuple[float, float] = (0.5, 1.0)
    # Slots scoring at least this (sigmoid) may be selected: a decision, not a metric.
    attention_threshold: float = 0.5
    # The training log's `attention_accuracy` counts a slot as attended at this score:
    # thesis 4.1.3's 0.95, the threshold `lcil eval` reports attention at.
    attention_metric_threshold: float = 0.95

    # Control (3.6, 3.7): a GRU cell initialised from the sub-task's start state gives
    # h_r; MLPs give the primitive's weights (B Gaussian kernels per DoF), phase and
    # phase step.
    robot_hidden_dim: int = 8  # thesis: h_r in R^7 for 7 joints; here 7 joints + gripper
    n_basis: int = 11
    control_hidden_dim: int = 128
    # Future demonstrated actions the primitive is scored on (LeRobot's action window):
    # 1.6 s at 10 fps. Each extra offset costs LeRobot's reader ~0.07 ms per sample.
    horizon: int = 16
    # Where training reads that window. "delta": LeRobot's delta timestamps over
    # `action` (any lcil dataset). "column": the `lcil.action_window` columns of one
    # row (the window flat, horizon x action dim numbers, or 2-D), alone or inside the
    # training copy's `lcil.labels` row. The same numbers either way, but LeRobot's
    # reader formats every column of each of the 16 rows it fetches for a delta window:
    # 2.4 ms a sample against 0.2 ms for one row (measured on 2 cores), which made
    # training loader-bound.
    action_window: str = "delta"

    # Training only: Gaussian noise (in normalised units: 0.01-0.06 rad a joint at
    # 0.1) added to the current robot state the control model reads, the
    # demonstrated actions kept as targets, so the policy learns to steer back onto
    # the demonstration from the states near it that closed-loop execution produces,
    # instead of copying its own drift forward. Off, the hand closed 5.0 mm from a
    # cup's axis on average (p90 13 mm), and a cup held off-centre and released ~9 mm
    # from its slot's centre lands on the slot's wall or its neighbour (12.5 mm to
    # spare); at 0.05, 1.8 mm (p90 3.6). Strict task completion 0.965 off, 0.993 at
    # 0.05 (same data and seed, 600 scenes). Over three training seeds 0.05 gave
    # 0.995, 0.993 and 0.972, 0.1 gives 0.993, 0.993 and 0.988: the worst seed's
    # closed loop is what the extra noise buys (BENCHMARKS.md); 0.15 gave 0.988,
    # 0.988 and 0.997, the same mean (the plan a little less precise, the closed loop
    # no better). 0 turns it off.
    state_noise_std: float = 0.1

    # Loss weights (4.1.1).
    attention_weight: float = 1.0
    phase_weight: float = 1.0
    phase_step_weight: float = 14.0
    weights_weight: float = 50.0
    trajectory_weight: float = 5.0
    # The primitive planned from every frame, evaluated at the key action's phase,
    # against the key action (a loss on where the hand grasps or lets go, not only on
    # the next 16 steps). Needs the training copy's `lcil.key_action` columns; 0 (the
    # thesis's loss) reads any lcil dataset.
    key_weight: float = 0.0
    # The trajectory term's weight on each demonstrated action near its sub-task's key
    # action (where the hand closes on a cup or lets it go, and the descent to it):
    # 1 + key_window_weight * exp(-((phi - phi_key) / key_window_width)^2 / 2). The
    # places that fail are lost on that descent, a few frames of a 46-frame place that
    # the mean over every frame's window weighs like the rest. Needs the training
    # copy's `lcil.key_action` columns as key_weight does; 0 (the thesis's loss) reads
    # any lcil dataset. `make train` sets 4: over three seeds strict task completion
    # 0.992 -> 0.997, lost places 16 -> 4 of ~2,800 (BENCHMARKS.md).
    key_window_weight: float = 0.0
    key_window_width: float = 0.1  # phase units; a place's frame is ~0.022 of phase

    # Optimiser (4.1.1: Adam, lr 1e-4, constant). "cosine" anneals from optimizer_lr
    # to zero after a warm-up, which `make train` uses with a larger peak rate.
    optimizer_lr: float = 1e-4
    optimizer_weight_decay: float = 0.0
    optimizer_grad_clip_norm: float = 10.0
    scheduler: str = "constant"  # or "cosine"
    scheduler_warmup_steps: int = 500

    def __post_init__(self):
        super().__post_init__()
        if self.scheduler not in ("constant", "cosine"):
            raise ValueError(f"`scheduler` must be 'constant' or 'cosine'. Got {self.scheduler!r}.")
        if self.action_window not in ACTION_WINDOW_SOURCES:
            raise ValueError(f"`action_window` must be one of {ACTION_WINDOW_SOURCES}. Got {self.action_window!r}.")
        if self.class_encoding not in ("onehot", "id"):
            raise ValueError(f"`class_encoding` must be 'onehot' or 'id'. Got {self.class_encoding!r}.")
        for name in (
            "max_words",
            "word_dim",
            "sentence_dim",
            "slots",
            "attention_dim",
            "embedding_dim",
            "robot_hidden_dim",
            "control_hidden_dim",
            "horizon",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"`{name}` must be positive. Got {getattr(self, name)}.")
        for name in ("attention_threshold", "attention_metric_threshold"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f"`{name}` must lie strictly between 0 and 1. Got {getattr(self, name)}.")
        if self.key_weight < 0:
            raise ValueError(f"`key_weight` must not be negative. Got {self.key_weight}.")
        if self.key_window_weight < 0:
            raise ValueError(f"`key_window_weight` must not be negative. Got {self.key_window_weight}.")
        if self.key_window_width <= 0:
            raise ValueError(f"`key_window_width` must be positive. Got {self.key_window_width}.")
        if self.state_noise_std < 0:
            raise ValueError(f"`state_noise_std` must not be negative. Got {self.state_noise_std}.")
        if self.n_basis < 2:
            raise ValueError(f"`n_basis` must be at least 2. Got {self.n_basis}.")
        if self.slot_features < 5:
            raise ValueError(f"`slot_features` must be at least 5 (class + box). Got {self.slot_features}.")
        if self.n_obs_steps != 1:
            raise ValueError(f"lcil reads one observation per step; history comes from its GRU. Got `n_obs_steps={self.n_obs_steps}`.")

    @property
    def object_dim(self) -> int:
        """Width of one slot as the network sees it."""
        rest = self.slot_features - 1
        return (self.n_types + self.n_colors if self.class_encoding == "onehot" else 1) + rest

    def get_optimizer_preset(self) -> LcilAdamConfig:
        return LcilAdamConfig(
            lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay, grad_clip_norm=self.optimizer_grad_clip_norm
        )

    def get_scheduler_preset(self) -> CosineAnnealingWithWarmupSchedulerConfig | None:
        if self.scheduler == "cosine":
            return CosineAnnealingWithWarmupSchedulerConfig(num_warmup_steps=self.scheduler_warmup_steps)
        return None

    def validate_features(self) -> None:
        state, env = self.input_features.get(OBS_STATE), self.input_features.get(OBS_ENV_STATE)
        if state is None:
            raise ValueError(f"lcil needs '{OBS_STATE}' among the input features; got {sorted(self.input_features)}")
        if env is None:
            raise ValueError(
                f"lcil needs the object table '{OBS_ENV_STATE}' among the input features; got {sorted(self.input_features)}"
            )
        if tuple(env.shape) != (self.slots * self.slot_features,):
            slots, fields = SIX_SLOT_LAYOUT
            hint = (
                f" (a dataset recorded before the {TABLE_SLOTS}-slot table: train with --policy.slots={slots} "
                f"--policy.slot_features={fields})"
                if tuple(env.shape) == (slots * fields,) else ""
            )
            raise ValueError(
                f"'{OBS_ENV_STATE}' must hold {self.slots} slots of {self.slot_features} values "
                f"({self.slots * self.slot_features},). Got shape {tuple(env.shape)}{hint}."
            )
        action = self.output_features.get(ACTION)
        if action is None or tuple(action.shape) != tuple(state.shape):
            raise ValueError(
                f"lcil's action is the next robot state: '{ACTION}' must have the shape of '{OBS_STATE}' "
                f"{tuple(state.shape)}. Got {None if action is None else tuple(action.shape)}."
            )

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int] | None:
        return list(range(self.horizon)) if self.action_window == "delta" else None

    @property
    def reward_delta_indices(self) -> None:
        return None
