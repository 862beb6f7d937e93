"""lerobot_policy_lcil: the lcil policy as a LeRobot plug-in.

LeRobot imports installed distributions named ``lerobot_policy_*``; importing this
package registers the ``lcil`` policy type, and LeRobot's factory finds
``modeling_lcil.LcilPolicy`` and ``processor_lcil.make_lcil_pre_post_processors``
by naming convention.
"""

from .configuration_lcil import LcilConfig
from .label_passthrough import keep_labels_in_batches

keep_labels_in_batches()

__all__ = ["LcilConfig"]
