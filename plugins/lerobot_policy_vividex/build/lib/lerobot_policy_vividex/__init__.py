"""LeRobot plugin entry of vividex-envs: importing it registers the vividex policy types.

``lerobot-train --policy.type=vividex_dp3`` (or ``vividex_dp3_cpu``, ``vividex_pointnet_bc``)
finds them once this distribution is installed next to vividex-envs.
"""

from vividex_envs.lerobot.policies import *  # noqa: F401,F403
from vividex_envs.lerobot.policies import POLICY_TYPES  # noqa: F401
