"""The LeRobot env config for lcil sub-tasks (``--env.type=lcil``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lcil.scene.object_table import SLOT_FEATURES, SLOTS

DEFAULT_EPISODE_STEPS = 120  # 12 s at 10 fps; the expert's sub-tasks take 3-6 s


@EnvConfig.register_subclass("lcil")
@dataclass
class LcilEnv(EnvConfig):
    """One pick or place sub-task of an lcil command, in an evaluation-split scene.

    Each episode samples a scene (``reset(seed)``), draws its command, lets the
    scripted expert do the sub-tasks before the chosen one, and hands over.
    """

    task: str | None = "LcilPick-v0"  # or "LcilPlace-v0"
    fps: int = 10
    episode_length: int = DEFAULT_EPISODE_STEPS
    obs_type: str = "pixels_agent_pos"  # "agent_pos" skips rendering the camera each step
    observation_height: int = 240
    observation_width: int = 320
    split: str = "eval"
    object_table: str = "detector"  # or "ground_truth"
    labels: str = "varied"  # instruction wording, as the recorder's --labels
    visual: str = "low"  # the Panda's visual model in the camera, as the recorder's --visual
    perturb: str | None = None  # a perturbation of lcil.sim.perturb, as lcil eval --perturb
    world: str = "thesis"  # how scenes look, as lcil eval --world: thesis or varied
    axis: str | None = None  # with world varied, only this axis (lighting, table, camera, clutter, shapes, crowd), looks (the four look axes), or None: all
    detector: str = "hue"  # with object_table detector: hue, or the folder of a detector from lcil train-detector
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(8,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(8,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(SLOTS * SLOT_FEATURES,)),  # the object table
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
            "pixels/top": f"{OBS_IMAGES}.top",
        }
    )

    def __post_init__(self):
        if self.obs_type not in ("pixels_agent_pos", "agent_pos"):
            raise ValueError(f"`obs_type` must be 'pixels_agent_pos' or 'agent_pos'. Got {self.obs_type!r}.")
        if self.object_table not in ("detector", "ground_truth"):
            raise ValueError(f"`object_table` must be 'detector' or 'ground_truth'. Got {self.object_table!r}.")
        from lcil.scene.world import WorldConfig

        WorldConfig.preset(self.world, self.axis)  # an unknown world or axis fails here, naming it
        if self.obs_type == "pixels_agent_pos":
            self.features["pixels/top"] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.observation_height, self.observation_width, 3)
            )

    @property
    def package_name(self) -> str:
        return "lerobot_env_lcil"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "obs_type": self.obs_type,
            "image_height": self.observation_height,
            "image_width": self.observation_width,
            "split": self.split,
            "object_table": self.object_table,
            "labels": self.labels,
            "visual": self.visual,
            "perturb": self.perturb,
            "world": self.world,
            "axis": self.axis,
            "detector": self.detector,
            "max_episode_steps": self.episode_length,
        }
