"""Fixed observation normalisation stored inside the SB3 policy.

The ViViDex state vector (346-D, upstream feeds it raw) mixes centimetre-scale positions (std
0.02-0.06) with velocities (std 1.5-1.9, peaks near 20): unscaled, the fine positional signal that a
grasp needs is small next to the velocities. ``ObservationNormalizer`` is an SB3 features extractor
that maps ``obs -> clip((obs - mean) / std, -clip, clip)`` with ``mean`` and ``std`` held as torch
buffers, so they are saved in the policy's zip and every consumer of the checkpoint
(``PPO.load``, ``vividex evaluate``, the dataset collector) sees the same mapping without a separate
statistics file. The statistics are measured once, before training, from rollouts of the initial
policy (``observation_statistics``), and then frozen: a fixed affine map keeps the learning
problem stationary and the checkpoint self-contained.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["ObservationNormalizer", "observation_statistics", "install_statistics"]


class ObservationNormalizer(BaseFeaturesExtractor):
    """``clip((obs - mean) / std, -clip, clip)`` for a flat Box observation (identity until
    :func:`install_statistics` sets the buffers)."""

    def __init__(self, observation_space: gym.spaces.Box, clip: float = 10.0) -> None:
        n = int(np.prod(observation_space.shape))
        super().__init__(observation_space, features_dim=n)
        self.clip = float(clip)
        self.register_buffer("mean", th.zeros(n, dtype=th.float32))
        self.register_buffer("std", th.ones(n, dtype=th.float32))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        x = observations.flatten(1).float()
        return th.clamp((x - self.mean) / self.std, -self.clip, self.clip)


def observation_statistics(model: Any, venv: Any, steps: int, min_std: float = 1e-2) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std of the observations met by ``model``'s current (stochastic) policy on ``venv``
    over ``steps`` vector steps; std is floored at ``min_std`` (dimensions that barely move, such as
    the phase features during the pre-grasp, are not blown up). The envs are reset before and after."""
    obs = venv.reset()
    seen = [obs]
    for _ in range(int(steps)):
        action, _ = model.predict(obs, deterministic=False)
        obs, _, _, _ = venv.step(action)
        seen.append(obs)
    venv.reset()
    x = np.concatenate(seen, axis=0).astype(np.float64)
    return x.mean(0), np.maximum(x.std(0), min_std)


def install_statistics(model: Any, mean: np.ndarray, std: np.ndarray) -> None:
    """Writes ``mean`` / ``std`` into every ObservationNormalizer of ``model``'s policy."""
    found = False
    for m in model.policy.modules():
        if isinstance(m, ObservationNormalizer):
            m.mean.copy_(th.as_tensor(mean, dtype=th.float32))
            m.std.copy_(th.as_tensor(std, dtype=th.float32))
            found = True
    if not found:
        raise ValueError("the policy has no ObservationNormalizer features extractor")
