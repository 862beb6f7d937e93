"""What drives the robot inside one FSM state: an lcil checkpoint, or the scripted expert.

:class:`PolicyController` loads any checkpoint through LeRobot's own factory (the
config names its policy type; the plug-in is found as LeRobot finds plug-ins), and
drives it the way ``lerobot-eval`` does. :class:`ExpertController` is the oracle: it
ignores the words' meaning beyond type and colour and reads the simulator's state.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lcil.control.sequencer import ControllerError


def load_policy(checkpoint: str | Path, device: str = "cpu"):
    """(policy, preprocessor, postprocessor) of a saved checkpoint, via LeRobot's factory."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from lerobot.utils.import_utils import register_third_party_plugins

    checkpoint = str(checkpoint)
    register_third_party_plugins()
    cfg = PreTrainedConfig.from_pretrained(checkpoint)
    cfg.device = device
    policy = get_policy_class(cfg.type).from_pretrained(checkpoint, config=cfg)
    policy.eval()
    pre, post = make_pre_post_processors(
        cfg, pretrained_path=checkpoint, preprocessor_overrides={"device_processor": {"device": device}}
    )
    return policy, pre, post


class PolicyController:
    """An lcil checkpoint, driven the way lerobot-eval drives it."""

    def __init__(self, checkpoint: str | Path, device: str = "cpu"):
        self.policy, self.pre, self.post = load_policy(checkpoint, device)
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
    """The scripted expert on the same FSM: the oracle, with privileged state.

    It resolves each step's words against the simulator itself (the free object of
    that type and colour nearest the gripper's home, as the recorded demonstrations
    chose), so no ground truth travels on the step that a policy also sees.
    """

    def __init__(self, sim):
        from lcil.sim.expert import ScriptedExpert

        self.sim = sim
        self.expert = ScriptedExpert(sim)
        self.actions = np.zeros((1, 8), np.float32)
        self.t = 0
        self.attention = None
        self.selected_slot = None

    def start(self, subtask, observation: dict) -> None:
        from lcil.sim import checks
        from lcil.sim.expert import ExpertError, ExpertStep

        fits = checks.fitting_objects(self.sim, subtask.type, subtask.color, getattr(subtask, "size", None))
        if not fits:
            # Nothing the words fit is left (a spurious detection asked for one pick too
            # many, or an earlier place knocked the cup away): the FSM records why.
            raise ControllerError(f"{subtask.action}: no free {subtask.type} fits '{subtask.text}'")
        try:
            plan = self.expert.plan(ExpertStep(subtask.action, fits[0]))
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
