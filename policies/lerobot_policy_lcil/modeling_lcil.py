"""The lcil policy: language-conditioned attention feeding movement primitives.

Thesis chapter 3, as a LeRobot ``PreTrainedPolicy``:

    words (B, 15, 50) --GRU--> s (B, 32)                                     (3.2.3)
    [f_c, s] --f_a, w_a--> a (B, C): one score per object slot                (3.3, 3.4)
    Pi(a): the slot to act on; e = ReLU(W [F . Pi(a), s] + b) (B, 32)        (3.5)
    GRU cell(r_t, h_0 = g(r_0)) --> h_r; w = f_w([h_r, e]) (B, K, D),
    phi = f_phi([h_r, e, tau]), dphi = f_Delta(e); next action = H(phi + dphi) w  (3.6, 3.7)

The robot encoder is the thesis's GRU cell initialised with the sub-task's start
configuration r_0, applied to the current state r_t; it is not unrolled over the
states in between. Unrolling would need every past state in every training sample,
and LeRobot's reader pays per offset (measured here: 2.7 ms a sample for 16 offsets,
11.6 ms for 128, against 0.16 ms for none; a window over observations would also
decode that many video frames). Start and current configuration are what the
primitive needs to know where it began and how far it got. What an unrolled GRU
also carries is time: it has been stepped t times. Without it the phase estimate
is ambiguous wherever the demonstrations pause (the end of each min-jerk segment,
the gripper closing), and a first policy trained without it stopped at such a
point and never moved on (0/30 picks). So the phase head also sees tau, the time
since the sub-task began (LeRobot's ``timestamp``; at run time, steps / fps). At
run time the policy remembers r_0 from the first step after ``reset``; in training
it reads the recorded ``lcil.start_state``.
"""

from __future__ import annotations

import re

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from torch import Tensor, nn

from . import dmp
from .configuration_lcil import (
    ACTION_WINDOW,
    ACTION_WINDOW_PAD,
    KEY_ACTION,
    KEY_PHASE,
    LABELS,
    PHASE,
    PHASE_STEP,
    START_STATE,
    SUBTASK_START,
    TABLE_FIELDS,
    TABLE_SLOTS,
    TARGET_MASK,
    TARGET_SLOT,
    LcilConfig,
)
from .processor_lcil import OBS_WORD_MASK, OBS_WORD_VECTORS

NORMALIZER_EPS = 1e-8  # LeRobot's NormalizerProcessorStep default: (x - mean) / (std + eps)

MAX_PHASE_STEP = 0.25  # dphi = 0.25 sigmoid(.): sub-tasks last at least 5 steps
TAU_SCALE = 10.0  # seconds; sub-tasks last 3-6 s


class MalformedBatchError(ValueError):
    """A batch that lacks a key or has a wrong shape; the message names it."""


def _mlp(inp: int, hidden: int, out: int, layers: int = 2) -> nn.Sequential:
    mods: list[nn.Module] = []
    width = inp
    for _ in range(layers):
        mods += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    mods.append(nn.Linear(width, out))
    return nn.Sequential(*mods)


class LcilModel(nn.Module):
    """The network itself: plain ``nn.Module``, shapes in comments."""

    def __init__(self, config: LcilConfig, state_dim: int):
        super().__init__()
        self.config = config
        self.state_dim = state_dim
        c = config
        self.sentence = nn.GRU(c.word_dim, c.sentence_dim, batch_first=True)
        joint = c.object_dim + c.sentence_dim
        self.att_value = nn.Linear(joint, c.attention_dim)  # tanh(W x + b)
        self.att_gate = nn.Linear(joint, c.attention_dim)  # sigmoid(W' x + b')
        self.att_score = nn.Linear(c.attention_dim, 1, bias=False)  # w_a
        self.embed = nn.Linear(joint, c.embedding_dim)
        self.robot_init = nn.Linear(state_dim, c.robot_hidden_dim)  # h_0 from r_0
        self.robot = nn.GRUCell(state_dim, c.robot_hidden_dim)
        ctrl_in = c.robot_hidden_dim + c.embedding_dim
        self.f_w = _mlp(ctrl_in, c.control_hidden_dim, c.n_basis * state_dim)
        self.f_phi = _mlp(ctrl_in + 1, c.control_hidden_dim, 1, layers=1)  # + tau
        self.f_dphi = _mlp(c.embedding_dim, c.control_hidden_dim, 1, layers=1)
        self.register_buffer("centres", dmp.basis_centres(c.n_basis), persistent=False)

    # -- perception and language ------------------------------------------------------------

    def objects(self, table: Tensor) -> tuple[Tensor, Tensor]:
        """(B, C * F) table -> slot encodings (B, C, object_dim) and valid mask (B, C)."""
        c = self.config
        slots = table.view(table.shape[0], c.slots, c.slot_features)  # B, C, F
        cls = slots[..., 0].round().long()
        valid = cls > 0
        rest = slots[..., 1:]
        if c.class_encoding == "id":
            head = slots[..., :1]
        else:
            k = (cls - 1).clamp_min(0)
            if int(k.max()) >= c.n_types * c.n_colors:
                raise ValueError(
                    f"the object table holds class id {int(k.max()) + 1}, beyond this policy's {c.n_types} object types "
                    f"x {c.n_colors} colours (the shapes axis's blocks and cylinders are ids 13-24: a policy trained "
                    "before them knows cups and bins only; retrain with --policy.n_types=4, the default)"
                )
            head = torch.cat(
                [F.one_hot(k // c.n_colors, c.n_types), F.one_hot(k % c.n_colors, c.n_colors)], dim=-1
            ).to(table.dtype)
        enc = torch.cat([head, rest], dim=-1) * valid.unsqueeze(-1)
        return enc, valid

    def language(self, words: Tensor, mask: Tensor) -> Tensor:
        """(B, W, 50) word vectors + (B, W) mask -> sentence embedding s (B, sentence_dim)."""
        lengths = mask.sum(dim=1).clamp_min(1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(words, lengths, batch_first=True, enforce_sorted=False)
        _, h = self.sentence(packed)  # 1, B, S
        return h[0]

    def attention(self, objects: Tensor, valid: Tensor, s: Tensor) -> Tensor:
        """a^c = w_a^T (tanh(W x + b) * sigmoid(W' x + b')), x = [f_c, s]: logits (B, C);
        empty slots get -inf."""
        x = torch.cat([objects, s.unsqueeze(1).expand(-1, objects.shape[1], -1)], dim=-1)  # B, C, O + S
        fa = torch.tanh(self.att_value(x)) * torch.sigmoid(self.att_gate(x))
        logits = self.att_score(fa).squeeze(-1)
        return logits.masked_fill(~valid, float("-inf"))

    def select(self, logits: Tensor, valid: Tensor, table: Tensor) -> Tensor:
        """Pi: among slots the attention accepts, the one nearest the gripper's home;
        the best-scored slot when none passes. (B,) slot indices."""
        c = self.config
        points = table.view(table.shape[0], c.slots, c.slot_features)[..., 5:7]
        home = torch.tensor(c.home_point, dtype=points.dtype, device=points.device)
        dist = (points - home).norm(dim=-1)
        accepted = (torch.sigmoid(logits) >= c.attention_threshold) & valid
        nearest = dist.masked_fill(~accepted, float("inf")).argmin(dim=1)
        return torch.where(accepted.any(dim=1), nearest, logits.argmax(dim=1))

    def embedding(self, objects: Tensor, slot: Tensor, s: Tensor) -> Tensor:
        """e = ReLU(W [F . Pi(a), s] + b): (B, embedding_dim)."""
        chosen = objects[torch.arange(objects.shape[0], device=objects.device), slot]  # B, O
        return F.relu(self.embed(torch.cat([chosen, s], dim=-1)))

    # -- control ----------------------------------------------------------------------------

    def control(self, start: Tensor, state: Tensor, e: Tensor, tau: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(weights (B, K, D), phase (B,), phase step (B,)) from the sub-task's start state
        r_0 and the current state r_t (both normalised); tau (B,) seconds since the
        sub-task began. h_r = GRUCell(r_t, h_0 = tanh(W r_0)) feeds both the weights and
        the phase.

        Weights from h_0 alone (the path fixed by where the sub-task began, the current
        state only moving the arm along it) were measured and rejected: same data and
        seed, strict task completion 0.662 against 0.965, nearly all of it places
        (BENCHMARKS.md, issue 13). The current state is what keeps each step's targets
        precise.
        """
        h = self.robot(state, torch.tanh(self.robot_init(start)))
        he = torch.cat([h, e], dim=-1)
        w = self.f_w(he).view(h.shape[0], self.config.n_basis, self.state_dim)
        scaled_tau = (tau / TAU_SCALE).unsqueeze(-1).to(he.dtype)
        phi = torch.sigmoid(self.f_phi(torch.cat([he, scaled_tau], dim=-1))).squeeze(-1)
        dphi = MAX_PHASE_STEP * torch.sigmoid(self.f_dphi(e)).squeeze(-1)
        return w, phi, dphi

    def primitive(self, phase: Tensor, w: Tensor) -> Tensor:
        return dmp.evaluate(phase, w, self.centres)


def _within_subtask(actions: Tensor, pad: Tensor, phase: Tensor, phase_step: Tensor) -> tuple[Tensor, Tensor]:
    """Pad and mask the window's actions past the end of the frame's sub-task.

    Action t + k belongs to the sub-task while k <= T - 1 - t = (1 - phi*) / dphi*. In a
    sub-task episode that is LeRobot's own padding at the episode's end (no change);
    in a command episode the window would otherwise run into the next sub-task. Padded
    actions repeat the sub-task's last one, as LeRobot pads at an episode's end.
    """
    left = torch.where(phase_step > 0, torch.round((1 - phase) / phase_step.clamp_min(1e-9)), torch.zeros_like(phase))
    k = torch.arange(actions.shape[1], device=actions.device)
    beyond = k[None, :] > left[:, None]
    if not beyond.any():
        return actions, pad
    last = torch.minimum(k[None, :], left[:, None].long())  # B, K: the step each offset reads
    actions = torch.gather(actions, 1, last[..., None].expand(-1, -1, actions.shape[2]))
    return actions, pad | beyond


LABEL_ELEMENT = re.compile(r"^(?P<key>.+)\[(?P<i>\d+)\]$")


def label_layout(names) -> tuple[tuple[str, int, int], ...]:
    """Where each label lies in the training copy's ``lcil.labels`` row: (label, start,
    end), from the row's element names as the copy's info.json gives them ("label[i]",
    each label's elements together and in order)."""
    layout: list[tuple[str, int, int]] = []
    for at, name in enumerate(names if isinstance(names, (list, tuple)) else ()):
        m = LABEL_ELEMENT.match(str(name))
        if m is None:
            raise MalformedBatchError(f"'{LABELS}' element {at} is named {name!r}, not '<label>[i]'")
        key, i = m["key"], int(m["i"])
        if layout and layout[-1][0] == key and i == layout[-1][2] - layout[-1][1]:
            layout[-1] = (key, layout[-1][1], at + 1)
        elif i == 0 and key not in (k for k, _, _ in layout):
            layout.append((key, at, at + 1))
        else:
            raise MalformedBatchError(f"'{LABELS}' element {at} ({name!r}) is out of order: each label's elements together, from [0]")
    if not layout:
        raise MalformedBatchError(f"'{LABELS}' has no element names (the copy's info.json names each, '<label>[i]')")
    return tuple(layout)


def _require(batch: dict, key: str, shape_tail: tuple[int, ...] | None = None) -> Tensor:
    if key not in batch:
        raise MalformedBatchError(f"the batch has no '{key}' (keys: {sorted(batch)})")
    value = batch[key]
    if not isinstance(value, Tensor):
        raise MalformedBatchError(f"'{key}' must be a tensor, got {type(value).__name__}")
    if shape_tail is not None and tuple(value.shape[-len(shape_tail) :]) != shape_tail:
        raise MalformedBatchError(f"'{key}' must end in shape {shape_tail}; got {tuple(value.shape)}")
    return value


class LcilPolicy(PreTrainedPolicy):
    """LeRobot wrapper: training loss, closed-loop ``select_action``, run-time read-outs
    (``last_phase``, ``last_attention``, ``selected_slot``) for the sub-task sequencer."""

    config_class = LcilConfig
    name = "lcil"

    def __init__(self, config: LcilConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.state_dim = config.input_features[OBS_STATE].shape[0]
        if dataset_meta is not None and getattr(dataset_meta, "fps", None):
            config.fps = int(dataset_meta.fps)  # the control rate the phase clock runs at
        self.model = LcilModel(config, self.state_dim)
        # The recorded start state (a label, not an observation) is normalised here with
        # the state's statistics, which travel with the checkpoint as buffers.
        mean, std = torch.zeros(self.state_dim), torch.ones(self.state_dim)
        stats = (dataset_stats or {}).get(OBS_STATE)
        if stats is not None:
            mean = torch.as_tensor(stats["mean"], dtype=torch.float32).reshape(-1)
            std = torch.as_tensor(stats["std"], dtype=torch.float32).reshape(-1)
        self.register_buffer("state_mean", mean)
        self.register_buffer("state_std", std)
        # A one-row action window (`action_window="column"`) bypasses LeRobot's normaliser,
        # so it is normalised here as that step normalises `action`. Not saved: only
        # training reads it, and training always has the dataset's statistics.
        amean, astd = torch.zeros(self.state_dim), torch.ones(self.state_dim)
        stats = (dataset_stats or {}).get(ACTION)
        self._action_stats = stats is not None
        if stats is not None:
            amean = torch.as_tensor(stats["mean"], dtype=torch.float32).reshape(-1)
            astd = torch.as_tensor(stats["std"], dtype=torch.float32).reshape(-1)
        self.register_buffer("action_mean", amean, persistent=False)
        self.register_buffer("action_std", astd, persistent=False)
        # The training copy's one label row is split by the element names it was written with.
        labels = (getattr(dataset_meta, "features", None) or {}).get(LABELS)
        self._label_layout = label_layout(labels.get("names")) if labels else None
        self.reset()

    def get_optim_params(self):
        return self.parameters()

    def reset(self) -> None:
        """Start of a sub-task: the next call re-reads the instruction, the objects and r_0."""
        self._episode: tuple[Tensor, Tensor, Tensor] | None = None  # e, attention, slot
        self._table: Tensor | None = None  # the object table e was computed from
        self._start: Tensor | None = None
        self._steps = 0
        self.last_phase: Tensor | None = None
        self.last_phase_step: Tensor | None = None
        self.last_attention: Tensor | None = None
        self.selected_slot: Tensor | None = None

    # -- inference ------------------------------------------------------------------------------

    def _object_table(self, batch: dict) -> Tensor:
        """The batch's object table in this policy's layout. A table in lcil's layout
        (TABLE_SLOTS x TABLE_FIELDS: what the runner and the env give) is cut to a
        policy trained on an older, smaller one (the thesis's 6 slots x 7 fields), and
        refused where it holds more objects than that policy has slots."""
        c = self.config
        own = (c.slots * c.slot_features,)
        table = _require(batch, OBS_ENV_STATE)
        wider = c.slots <= TABLE_SLOTS and c.slot_features <= TABLE_FIELDS
        if table.shape[-1:] != own and table.shape[-1] == TABLE_SLOTS * TABLE_FIELDS and wider:
            rows = table.reshape(*table.shape[:-1], TABLE_SLOTS, TABLE_FIELDS)
            if (rows[..., c.slots :, 0] > 0).any():
                raise MalformedBatchError(
                    f"'{OBS_ENV_STATE}': the scene holds more than {c.slots} objects, beyond this policy's {c.slots} "
                    f"slots (retrain it on the {TABLE_SLOTS}-slot layout)"
                )
            return rows[..., : c.slots, : c.slot_features].reshape(*table.shape[:-1], c.slots * c.slot_features)
        return _require(batch, OBS_ENV_STATE, own)

    def _perceive(self, batch: dict) -> tuple[Tensor, Tensor, Tensor]:
        table = self._object_table(batch)
        words = _require(batch, OBS_WORD_VECTORS, (self.config.max_words, self.config.word_dim))
        mask = _require(batch, OBS_WORD_MASK, (self.config.max_words,))
        objects, valid = self.model.objects(table)
        s = self.model.language(words, mask)
        logits = self.model.attention(objects, valid, s)
        slot = self.model.select(logits, valid, table)
        return self.model.embedding(objects, slot, s), torch.sigmoid(logits), slot

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The next action (B, D), recomputing the primitive from the current state."""
        self.eval()
        state = _require(batch, OBS_STATE, (self.state_dim,))
        table = batch.get(OBS_ENV_STATE)
        if self._episode is None or (table is not None and not torch.equal(table, self._table)):
            # A new sub-task, or the objects moved (a runner that re-detects during the
            # sub-task): the target is re-read, the primitive goes on from the current
            # state, and r_0, the elapsed time and the phase carry on.
            self._episode = self._perceive(batch)
            self._table = None if table is None else table.clone()
            if self._start is None:
                self._start = state.clone()
            self.last_attention, self.selected_slot = self._episode[1], self._episode[2]
        e = self._episode[0]
        tau = torch.full_like(state[:, 0], self._steps / self.config.fps)
        w, phi, dphi = self.model.control(self._start, state, e, tau)
        if self.last_phase is not None:  # the phase never runs backwards within a sub-task
            phi = torch.maximum(phi, self.last_phase)
        self.last_phase, self.last_phase_step = phi, dphi
        self._steps += 1
        return self.model.primitive(phi + dphi, w)  # B, D

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The primitive over the configured horizon from the current state (B, horizon, D)."""
        self.eval()
        state = _require(batch, OBS_STATE, (self.state_dim,))
        e, _, _ = self._episode if self._episode is not None else self._perceive(batch)
        start = self._start if self._start is not None else state
        tau = torch.full_like(state[:, 0], self._steps / self.config.fps)
        w, phi, dphi = self.model.control(start, state, e, tau)
        k = torch.arange(1, self.config.horizon + 1, device=state.device, dtype=phi.dtype)
        return self.model.primitive(phi[:, None] + k[None, :] * dphi[:, None], w)

    # -- training -----------------------------------------------------------------------------

    def _action_window(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """The demonstrated actions t .. t+K-1 (normalised) and their padding mask."""
        c = self.config
        if c.action_window == "delta":
            return _require(batch, ACTION, (c.horizon, self.state_dim)), _require(batch, "action_is_pad", (c.horizon,))
        device = batch[OBS_STATE].device
        window, shape = _require(batch, ACTION_WINDOW), (c.horizon, self.state_dim)
        if window.dim() == 2 and window.shape[-1] == c.horizon * self.state_dim:  # the copy's flat row
            window = window.view(-1, *shape)
        if tuple(window.shape[-2:]) != shape:
            raise MalformedBatchError(
                f"'{ACTION_WINDOW}' must be (B, {shape[0] * shape[1]}) or end in shape {shape}; got {tuple(window.shape)}"
            )
        window = window.to(device)
        pad = _require(batch, ACTION_WINDOW_PAD, (c.horizon,)).to(device).bool()
        return self._normalised_action(window, "action_window='column'"), pad

    def _unpack_labels(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """The batch with the training copy's ``lcil.labels`` row split into its labels
        (as views); a batch without it is returned as it is."""
        if LABELS not in batch:
            return batch
        if self._label_layout is None:
            raise MalformedBatchError(
                f"'{LABELS}' is split by the element names of the dataset's info.json: build the policy with "
                "dataset_meta (lerobot-train does)"
            )
        row, width = _require(batch, LABELS), self._label_layout[-1][2]
        if row.dim() != 2 or row.shape[-1] != width:
            raise MalformedBatchError(f"'{LABELS}' must be (B, {width}) as the dataset names it; got {tuple(row.shape)}")
        return {**batch, **{key: row[:, a:b] for key, a, b in self._label_layout}}

    def _normalised_action(self, action: Tensor, what: str) -> Tensor:
        """A column of actions the batch carries past LeRobot's normaliser, normalised
        as that step normalises ``action``; ``what`` names the option that reads it."""
        if not self._action_stats:
            raise MalformedBatchError(
                f"{what} trains on the dataset's action statistics; build the policy with dataset_stats (lerobot-train does)"
            )
        return (action - self.action_mean) / (self.action_std + NORMALIZER_EPS)

    def _key_phase(self, batch: dict[str, Tensor], what: str) -> Tensor:
        """The phase of each frame's sub-task key action (B,); ``what`` names the option
        that reads the training copy's key columns."""
        if KEY_ACTION not in batch:
            raise MalformedBatchError(
                f"{what} > 0 needs '{KEY_ACTION}' and '{KEY_PHASE}' in the batch: train on lcil train's training "
                f"copy, which writes them, or set {what}=0 (keys: {sorted(batch)})"
            )
        return _require(batch, KEY_PHASE).view(-1).to(batch[OBS_STATE].device)

    def _key_action(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """The sub-task's key action (normalised, (B, D)) and its phase (B,)."""
        phase = self._key_phase(batch, "key_weight")
        key = _require(batch, KEY_ACTION, (self.state_dim,)).to(phase.device)
        return self._normalised_action(key, "key_weight > 0"), phase

    def _key_window(self, batch: dict[str, Tensor], phases: Tensor) -> Tensor:
        """Each window step's trajectory weight (B, K): 1, plus key_window_weight times
        a Gaussian in phase around the sub-task's key action."""
        c = self.config
        z = (phases - self._key_phase(batch, "key_window_weight")[:, None]) / c.key_window_width
        return 1.0 + c.key_window_weight * torch.exp(-0.5 * z * z)

    def _labels(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """The recorded labels a training frame is read with: (target slot (B,), start
        state r_0 (B, D) normalised, tau (B,) seconds into the sub-task, target mask (B, C))."""
        c = self.config
        device = batch[OBS_STATE].device
        target_slot = _require(batch, TARGET_SLOT).long().view(-1).to(device)
        target_mask = _require(batch, TARGET_MASK, (c.slots,)).to(device)
        start = (_require(batch, START_STATE, (self.state_dim,)).to(device) - self.state_mean) / self.state_std
        tau = _require(batch, "timestamp").view(-1).to(device)
        if SUBTASK_START in batch:  # a command episode: time since the active sub-task began
            tau = tau - batch[SUBTASK_START].view(-1).to(device)
        return target_slot, start, tau, target_mask

    @torch.no_grad()
    def planned_actions(self, batch: dict[str, Tensor], phases: Tensor) -> Tensor:
        """Teacher-forced: the primitive a recorded frame plans (its demonstrated target,
        start state and elapsed time, the state as recorded), at ``phases`` (B, K):
        normalised actions (B, K, D). What ``lcil bench precision`` reads."""
        c = self.config
        batch = self._unpack_labels(batch)
        state = _require(batch, OBS_STATE, (self.state_dim,))
        table = self._object_table(batch)
        target_slot, start, tau, _ = self._labels(batch)
        objects, _ = self.model.objects(table)
        s = self.model.language(
            _require(batch, OBS_WORD_VECTORS, (c.max_words, c.word_dim)), _require(batch, OBS_WORD_MASK, (c.max_words,))
        )
        w, _, _ = self.model.control(start, state, self.model.embedding(objects, target_slot, s), tau)
        return self.model.primitive(phases.to(state.device, state.dtype), w)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        c = self.config
        batch = self._unpack_labels(batch)
        state = _require(batch, OBS_STATE, (self.state_dim,))
        table = self._object_table(batch)
        device = state.device
        actions, pad = self._action_window(batch)  # B, K, D: steps t .. t+K-1 (normalised)
        target_slot, start, tau, target_mask = self._labels(batch)
        phase = _require(batch, PHASE).view(-1).to(device)
        phase_step = _require(batch, PHASE_STEP).view(-1).to(device)
        actions, pad = _within_subtask(actions, pad.to(device), phase, phase_step)
        words = _require(batch, OBS_WORD_VECTORS, (c.max_words, c.word_dim))
        word_mask = _require(batch, OBS_WORD_MASK, (c.max_words,))
        valid_actions = (~pad.to(device)).float()

        objects, valid = self.model.objects(table)
        s = self.model.language(words, word_mask)
        logits = self.model.attention(objects, valid, s)
        # "the cup" can mean several cups: one binary cross-entropy per object slot
        # (the thesis's sigmoid scores, each near 1 for every object the words fit).
        loss_att = F.binary_cross_entropy_with_logits(logits[valid], target_mask[valid])
        e = self.model.embedding(objects, target_slot, s)  # the demonstrated target

        if self.training and c.state_noise_std > 0:
            state = state + c.state_noise_std * torch.randn_like(state)
        # The weights at t and one step on (the command a_t stands in for the next
        # measured state, which the batch lacks; their difference is the smoothness
        # term below), in one pass of the control model over both halves.
        both = self.model.control(
            start.repeat(2, 1), torch.cat([state, actions[:, 0]]), e.repeat(2, 1), torch.cat([tau, tau + 1.0 / c.fps])
        )
        (w, w_next), (phi, _), (dphi, _) = (x.chunk(2) for x in both)
        loss_phase = F.mse_loss(phi, phase)
        loss_step = F.mse_loss(dphi, phase_step)

        # The primitive must reproduce the demonstration ahead: action t + k sits at
        # phase phi*_t + (k + 1) dphi* (an action is the target of the next state).
        k = torch.arange(c.horizon, device=device, dtype=phase.dtype)
        phases = phase[:, None] + (k[None, :] + 1) * phase_step[:, None]
        pred = self.model.primitive(phases, w)  # B, K, D
        err = ((pred - actions) ** 2).mean(dim=-1)
        count = valid_actions.sum().clamp_min(1)
        loss_traj = (err * valid_actions).sum() / count  # logged unweighted, comparable across weightings
        loss_traj_weighted = (
            (err * valid_actions * self._key_window(batch, phases)).sum() / count if c.key_window_weight > 0 else loss_traj
        )

        # Weights should change smoothly: w_t against w_{t+1}.
        has_next = valid_actions[:, 1] if c.horizon > 1 else torch.ones_like(phase)
        loss_w = (((w - w_next) ** 2).mean(dim=(1, 2)) * has_next).sum() / has_next.sum().clamp_min(1)

        loss_key = torch.zeros((), device=device)
        if c.key_weight > 0:
            key, key_phase = self._key_action(batch)
            loss_key = F.mse_loss(self.model.primitive(key_phase, w), key)

        loss = (
            c.key_weight * loss_key
            + c.attention_weight * loss_att
            + c.phase_weight * loss_phase
            + c.phase_step_weight * loss_step
            + c.weights_weight * loss_w
            + c.trajectory_weight * loss_traj_weighted
        )
        with torch.no_grad():
            chosen = (torch.sigmoid(logits) >= c.attention_metric_threshold) & valid
            att_ok = ((chosen == (target_mask > 0.5)) | ~valid).all(dim=1).float().mean()
            next_err = (pred[:, 0] - actions[:, 0]).abs().mean()
        return loss, {
            "loss_attention": loss_att.item(),
            "loss_phase": loss_phase.item(),
            "loss_phase_step": loss_step.item(),
            "loss_weights": loss_w.item(),
            "loss_trajectory": loss_traj.item(),
            "loss_key": loss_key.item(),
            "attention_accuracy": att_ok.item(),
            "next_action_error": next_err.item(),
        }
