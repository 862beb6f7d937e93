"""Pre- and post-processing for the lcil policy.

Before the model: add a batch dimension, turn the ``task`` instruction into a
15 x 50 matrix of GloVe word vectors (thesis 3.2.3), move to the device,
normalise state and action. After: unnormalise the action, back to the CPU.

The training labels (``lcil.*`` columns: target slot, phase targets) are not
observations; they travel as complementary data (see ``label_passthrough``).

The word vectors are the plug-in's one dependency on lcil: its language module
(``lcil.language.vectors``, pure numpy), never the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from lerobot.configs import PipelineFeatureType, PolicyFeature
from lerobot.configs.types import FeatureType
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    NormalizerProcessorStep,
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    RenameObservationsProcessorStep,
    TransitionKey,
    UnnormalizerProcessorStep,
)
from lerobot.processor.converters import batch_to_transition, policy_action_to_transition, transition_to_batch, transition_to_policy_action

from lerobot.utils.constants import OBS_LANGUAGE, POLICY_POSTPROCESSOR_DEFAULT_NAME, POLICY_PREPROCESSOR_DEFAULT_NAME

from lcil.language.vectors import WordVectors

from .configuration_lcil import SUBTASK_TEXT, LcilConfig

OBS_WORD_VECTORS = OBS_LANGUAGE + ".word_vectors"  # (B, max_words, word_dim)
OBS_WORD_MASK = OBS_LANGUAGE + ".attention_mask"  # (B, max_words) bool: a word is there


class MissingTaskError(ValueError):
    """A batch without its ``task`` instruction."""


@ProcessorStepRegistry.register(name="lcil_word_vectors")
@dataclass
class WordVectorsProcessorStep(ObservationProcessorStep):
    """The instruction text (complementary data) -> GloVe word-vector matrix + word mask.

    The instruction is ``task``, or ``lcil.subtask`` where the batch has it: in a
    command episode ``task`` is the whole command and the policy acts on one sub-task.
    The vectors come from ``lcil setup``'s cut of GloVe 6B 50d; unknown words get a
    zero row and are counted (``unknown_counts``) and logged once each.
    """

    task_key: str = "task"
    max_words: int = 15
    subtask_key: str = SUBTASK_TEXT
    _vectors: Any = field(default=None, init=False, repr=False)

    @property
    def vectors(self):
        if self._vectors is None:  # loaded on first use: a pipeline built to be saved needs none
            self._vectors = WordVectors.load()
        return self._vectors

    def observation(self, observation: dict) -> dict:
        comp = self.transition.get(TransitionKey.COMPLEMENTARY_DATA) or {}
        task = comp.get(self.subtask_key)
        if task is None:
            task = comp.get(self.task_key)
        if task is None:
            raise MissingTaskError(
                f"the batch has no '{self.task_key}': lcil needs the instruction text (LeRobot datasets and "
                "lerobot-eval provide it)"
            )
        tasks = [task] if isinstance(task, str) else list(task)
        if not all(isinstance(t, str) for t in tasks):
            raise MissingTaskError(f"'{self.task_key}' must be text or a list of texts; got {type(task).__name__}")
        matrices, lengths = self.vectors.encode_batch(tasks)
        if matrices.shape[1] != self.max_words:
            raise ValueError(f"word vectors hold {matrices.shape[1]} words, the policy {self.max_words}")
        device = next((v.device for v in observation.values() if isinstance(v, torch.Tensor)), None)
        mats = torch.from_numpy(matrices)
        mask = torch.arange(self.max_words)[None, :] < torch.from_numpy(lengths)[:, None]
        observation = dict(observation)
        observation[OBS_WORD_VECTORS] = mats.to(device) if device is not None else mats
        observation[OBS_WORD_MASK] = mask.to(device) if device is not None else mask
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"task_key": self.task_key, "max_words": self.max_words, "subtask_key": self.subtask_key}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        obs = dict(features.get(PipelineFeatureType.OBSERVATION, {}))
        obs[OBS_WORD_VECTORS] = PolicyFeature(type=FeatureType.LANGUAGE, shape=(self.max_words, 50))
        obs[OBS_WORD_MASK] = PolicyFeature(type=FeatureType.LANGUAGE, shape=(self.max_words,))
        return {**features, PipelineFeatureType.OBSERVATION: obs}


def make_lcil_pre_post_processors(
    config: LcilConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    features = {**config.input_features, **config.output_features}
    preprocessor = PolicyProcessorPipeline[dict[str, Any], dict[str, Any]](
        steps=[
            RenameObservationsProcessorStep(rename_map={}),
            AddBatchDimensionProcessorStep(),
            WordVectorsProcessorStep(max_words=config.max_words),
            DeviceProcessorStep(device=config.device),
            NormalizerProcessorStep(features=features, norm_map=config.normalization_mapping, stats=dataset_stats),
        ],
        name=POLICY_PREPROCESSOR_DEFAULT_NAME,
        to_transition=batch_to_transition,
        to_output=transition_to_batch,
    )
    postprocessor = PolicyProcessorPipeline[PolicyAction, PolicyAction](
        steps=[
            UnnormalizerProcessorStep(features=config.output_features, norm_map=config.normalization_mapping, stats=dataset_stats),
            DeviceProcessorStep(device="cpu"),
        ],
        name=POLICY_POSTPROCESSOR_DEFAULT_NAME,
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )
    return preprocessor, postprocessor
