"""Pre/post-processors of ``vividex_dp3`` and ``vividex_dp3_cpu``: LeRobot's default pipeline.

Rename -> add batch dim -> device -> min-max normalise (state, cloud per channel, action); and
unnormalise -> cpu for the actions. The batch-dimension step only batches 1-D state and images:
give ``select_action`` a cloud that already has its batch dimension, ``(1, N, C)``.
"""

from __future__ import annotations

from lerobot.processor.factory import make_default_pre_post_processors

__all__ = ["make_vividex_dp3_pre_post_processors", "make_vividex_dp3_cpu_pre_post_processors"]


def make_vividex_dp3_pre_post_processors(config, dataset_stats=None):
    return make_default_pre_post_processors(config, dataset_stats)


def make_vividex_dp3_cpu_pre_post_processors(config, dataset_stats=None):
    return make_default_pre_post_processors(config, dataset_stats)
