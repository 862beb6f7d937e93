"""Keep the ``lcil.*`` training labels in LeRobot's processed batches.

LeRobot's ``batch_to_transition`` keeps only observations, the action and a fixed
tuple of complementary keys (``task``, ``index``, ...); anything else in a
dataset batch is dropped before the policy sees it. A custom ``to_transition``
on the pipeline is not enough: ``lerobot-train --resume`` and every other
``from_pretrained`` path rebuild the pipeline with the stock converter. So the
plug-in, on import, adds its label names to that tuple, which the converter
reads at call time.
"""

from __future__ import annotations

from lerobot.processor import converters

from .configuration_lcil import LABEL_KEYS


def keep_labels_in_batches() -> None:
    keys = getattr(converters, "_COMPLEMENTARY_KEYS", None)
    if not isinstance(keys, tuple) or not callable(getattr(converters, "_extract_complementary_data", None)):
        raise ImportError(
            "lerobot_policy_lcil: this LeRobot version no longer has "
            "lerobot.processor.converters._COMPLEMENTARY_KEYS; the lcil labels "
            f"{LABEL_KEYS} would be dropped from training batches. Pin the LeRobot version in requirements.lock."
        )
    missing = tuple(k for k in LABEL_KEYS if k not in keys)
    if missing:
        converters._COMPLEMENTARY_KEYS = keys + missing
