"""Point-cloud diffusion policy: the DP3 encoder conditioning LeRobot's diffusion UNet.

``VividexDP3Model`` subclasses LeRobot's ``DiffusionModel``: it keeps its UNet
(``DiffusionConditionalUnet1d``, FiLM), noise scheduler, sampling and action extraction, and replaces
the observation encoding (``_prepare_global_conditioning``) by the DP3 encoder of
``pointnet.ObservationEncoder`` applied to every observation step: global conditioning
``(state 64 + cloud 64) * n_obs_steps``. ``VividexDP3Policy`` subclasses ``DiffusionPolicy`` and adds
the cloud to the observation queues, so ``select_action`` returns one action at a time out of
``n_action_steps``-long chunks exactly as LeRobot's diffusion policy does.

Batches (after the preprocessor): ``observation.state`` ``(B, n_obs, S)``,
``observation.point_cloud`` ``(B, n_obs, N, C)``, ``action`` ``(B, horizon, A)`` for training.
For ``select_action`` pass one step: ``(1, S)`` and ``(1, N, C)``.
"""

from __future__ import annotations

from collections import deque

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot.policies.diffusion.modeling_diffusion import (
    DiffusionConditionalUnet1d,
    DiffusionModel,
    DiffusionPolicy,
    _make_noise_scheduler,
)
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE

from .configuration_vividex_dp3 import VividexDP3Config, VividexDP3CpuConfig
from .pointnet import ObservationEncoder

__all__ = ["VividexDP3Model", "VividexDP3Policy", "VividexDP3CpuPolicy"]


class VividexDP3Model(DiffusionModel):
    def __init__(self, config: VividexDP3Config):
        nn.Module.__init__(self)
        self.config = config
        cloud = config.point_cloud_feature
        self.encoder = ObservationEncoder(
            state_dim=config.robot_state_feature.shape[0],
            cloud_channels=None if cloud is None else cloud.shape[-1],
            pointnet_dims=config.pointnet_dims,
            pointnet_out_dim=config.pointnet_out_dim,
            state_mlp_dims=config.state_mlp_dims,
            use_layernorm=config.pointnet_layernorm,
            cloud_channel_index=config.point_cloud_channels,
        )
        self.unet = DiffusionConditionalUnet1d(config, global_cond_dim=self.encoder.out_dim * config.n_obs_steps)
        self.noise_scheduler = _make_noise_scheduler(
            config.noise_scheduler_type,
            num_train_timesteps=config.num_train_timesteps,
            beta_start=config.beta_start,
            beta_end=config.beta_end,
            beta_schedule=config.beta_schedule,
            clip_sample=config.clip_sample,
            clip_sample_range=config.clip_sample_range,
            prediction_type=config.prediction_type,
        )
        self.num_inference_steps = (
            config.num_train_timesteps if config.num_inference_steps is None else config.num_inference_steps
        )

    def _prepare_global_conditioning(self, batch: dict[str, Tensor]) -> Tensor:
        """``(B, n_obs, S)`` state and ``(B, n_obs, N, C)`` cloud -> ``(B, n_obs * 128)``."""
        cloud = batch.get(self.config.point_cloud_key) if self.encoder.pointnet is not None else None
        return self.encoder(batch[OBS_STATE], cloud).flatten(start_dim=1)

    def compute_loss(self, batch: dict[str, Tensor]) -> Tensor:
        """Denoising loss; as ``DiffusionModel.compute_loss`` without its image / env-state assertion."""
        for key in (OBS_STATE, ACTION):
            if key not in batch:
                raise KeyError(f"training batch needs {key!r}; it has {sorted(batch)}")
        if batch[OBS_STATE].shape[1] != self.config.n_obs_steps:
            raise ValueError(f"{OBS_STATE} has {batch[OBS_STATE].shape[1]} steps, n_obs_steps is {self.config.n_obs_steps}")
        if batch[ACTION].shape[1] != self.config.horizon:
            raise ValueError(f"{ACTION} has {batch[ACTION].shape[1]} steps, horizon is {self.config.horizon}")
        global_cond = self._prepare_global_conditioning(batch)
        trajectory = batch[ACTION]
        eps = torch.randn(trajectory.shape, device=trajectory.device)
        timesteps = torch.randint(0, self.noise_scheduler.config.num_train_timesteps, (trajectory.shape[0],),
                                  device=trajectory.device).long()
        noisy = self.noise_scheduler.add_noise(trajectory, eps, timesteps)
        pred = self.unet(noisy, timesteps, global_cond=global_cond)
        target = eps if self.config.prediction_type == "epsilon" else trajectory
        loss = F.mse_loss(pred, target, reduction="none")
        if self.config.do_mask_loss_for_padding and "action_is_pad" in batch:
            mask = (~batch["action_is_pad"]).unsqueeze(-1)
            return (loss * mask).sum() / (mask.sum() * loss.shape[-1]).clamp_min(1)
        return loss.mean()


class VividexDP3Policy(DiffusionPolicy):
    """LeRobot policy ``vividex_dp3``: see the module docstring."""

    config_class = VividexDP3Config
    name = "vividex_dp3"

    def __init__(self, config: VividexDP3Config, **kwargs):
        PreTrainedPolicy.__init__(self, config)
        config.validate_features()
        self.config = config
        self._queues = None
        self.diffusion = VividexDP3Model(config)
        self.reset()

    def reset(self):
        """Clear the observation and action queues (call on every env reset)."""
        self._queues = {
            OBS_STATE: deque(maxlen=self.config.n_obs_steps),
            ACTION: deque(maxlen=self.config.n_action_steps),
        }
        if self.config.point_cloud_feature is not None:
            self._queues[self.config.point_cloud_key] = deque(maxlen=self.config.n_obs_steps)


class VividexDP3CpuPolicy(VividexDP3Policy):
    """LeRobot policy ``vividex_dp3_cpu``: ``vividex_dp3`` with the CPU-sized UNet."""

    config_class = VividexDP3CpuConfig
    name = "vividex_dp3_cpu"
