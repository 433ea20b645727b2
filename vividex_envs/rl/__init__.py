"""Reinforcement learning for the ViViDex state policies (stable-baselines3 PPO).

* ``presets``: the ``"upstream"`` and ``"fast"`` training recipes (``PRESETS``, ``get_preset``).
* ``train_state``: ``train()``, PPO with evaluation, curriculum, checkpoints and resume.
* ``evaluate``: ``evaluate()`` of a policy zip or of the reference replay.

The submodules import stable-baselines3 / torch only when used. ``train`` and the presets are
re-exported here; import ``evaluate`` from ``vividex_envs.rl.evaluate`` (the name is its module's).
"""

from __future__ import annotations

__all__ = ["PRESETS", "get_preset", "train"]


def __getattr__(name: str):
    if name in ("PRESETS", "get_preset"):
        from vividex_envs.rl import presets

        return getattr(presets, name)
    if name == "train":
        from vividex_envs.rl.train_state import train

        return train
    raise AttributeError(f"module 'vividex_envs.rl' has no attribute {name!r}")
