"""lerobot_env_lcil: single lcil sub-tasks as gymnasium environments, for stock lerobot-eval.

Importing it registers the LeRobot env type ``lcil`` (``--env.type=lcil``) and the
gymnasium ids ``lerobot_env_lcil/LcilPick-v0`` and ``lerobot_env_lcil/LcilPlace-v0``.
"""

import gymnasium as gym

from .configuration import DEFAULT_EPISODE_STEPS, LcilEnv

for _task, _subtask in (("LcilPick-v0", "pick"), ("LcilPlace-v0", "place")):
    if f"lerobot_env_lcil/{_task}" not in gym.registry:
        gym.register(
            id=f"lerobot_env_lcil/{_task}",
            entry_point="lerobot_env_lcil.env:SubTaskEnv",
            kwargs={"subtask": _subtask},
            max_episode_steps=DEFAULT_EPISODE_STEPS,
        )

__all__ = ["LcilEnv"]
