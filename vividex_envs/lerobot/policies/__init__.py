"""LeRobot policies shipped by vividex-envs; importing this package registers them with LeRobot.

=======================  ==============================================================
``--policy.type``        policy
=======================  ==============================================================
``vividex_dp3``          DP3 point-cloud encoder + LeRobot's diffusion UNet (DP3 sizes)
``vividex_dp3_cpu``      the same, UNet and PointNet sized to train on a CPU
``vividex_pointnet_bc``  PointNet behaviour cloning on the same encoder
=======================  ==============================================================

LeRobot finds them through the plugin distribution ``lerobot_policy_vividex``
(``plugins/lerobot_policy_vividex``, installed by ``scripts/setup.sh --lerobot``), whose import
imports this package. The modeling and processor modules are found by LeRobot's naming convention
(``configuration_X`` -> ``modeling_X`` / ``processor_X``).
"""

from __future__ import annotations

from .configuration_vividex_dp3 import OBS_POINT_CLOUD, VividexDP3Config, VividexDP3CpuConfig
from .configuration_vividex_pointnet_bc import VividexPointNetBCConfig

__all__ = ["OBS_POINT_CLOUD", "POLICY_TYPES", "VividexDP3Config", "VividexDP3CpuConfig", "VividexPointNetBCConfig"]

#: The registered policy types.
POLICY_TYPES = ("vividex_dp3", "vividex_dp3_cpu", "vividex_pointnet_bc")
