"""Pre/post-processors of ``vividex_pointnet_bc``: LeRobot's default pipeline (see processor_vividex_dp3)."""

from __future__ import annotations

from lerobot.processor.factory import make_default_pre_post_processors

__all__ = ["make_vividex_pointnet_bc_pre_post_processors"]


def make_vividex_pointnet_bc_pre_post_processors(config, dataset_stats=None):
    return make_default_pre_post_processors(config, dataset_stats)
