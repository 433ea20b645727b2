"""Configuration of PointNet behaviour cloning (``--policy.type=vividex_pointnet_bc``).

The observation encoder is the DP3 one of the diffusion policy (``pointnet.ObservationEncoder``:
PointNet 64-128-256 + LayerNorm, max-pool, 64; state MLP 64-64); a head ``Linear 128-256, tanh,
Linear 256-256, tanh, Linear 256-A`` (the upstream BC head: FC 256 tanh x 2, spec section 5)
regresses the normalised action of the current step with an MSE loss. One observation step in,
one action out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.optim import AdamConfig
from lerobot.utils.constants import OBS_STATE

from .configuration_vividex_dp3 import OBS_POINT_CLOUD, drop_video_inputs
from .pointnet import check_cloud_channels

__all__ = ["VividexPointNetBCConfig"]


@PreTrainedConfig.register_subclass("vividex_pointnet_bc")
@dataclass
class VividexPointNetBCConfig(PreTrainedConfig):
    """PointNet BC. Args: the encoder fields of ``VividexDP3Config`` (``point_cloud_channels``
    included), ``head_dims`` (256, 256), and Adam ``optimizer_lr`` / ``optimizer_weight_decay``."""

    n_obs_steps: int = 1
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MIN_MAX,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )
    point_cloud_key: str = OBS_POINT_CLOUD
    pointnet_dims: tuple[int, ...] = (64, 128, 256)
    pointnet_out_dim: int = 64
    state_mlp_dims: tuple[int, ...] = (64, 64)
    pointnet_layernorm: bool = True
    point_cloud_channels: tuple[int, ...] | None = None
    head_dims: tuple[int, ...] = (256, 256)
    optimizer_lr: float = 3e-4
    optimizer_weight_decay: float = 1e-6

    def __post_init__(self):
        super().__post_init__()
        if self.n_obs_steps != 1:
            raise ValueError(f"vividex_pointnet_bc uses one observation step, got n_obs_steps={self.n_obs_steps}")

    @property
    def point_cloud_feature(self):
        return (self.input_features or {}).get(self.point_cloud_key)

    def validate_features(self) -> None:
        drop_video_inputs(self)
        if self.robot_state_feature is None:
            raise ValueError(f"the inputs need {OBS_STATE!r} (proprioception); got {sorted(self.input_features or {})}")
        ft = self.point_cloud_feature
        if ft is not None and (len(ft.shape) != 2 or ft.type is not FeatureType.STATE):
            raise ValueError(f"{self.point_cloud_key!r} must be a (points, channels) STATE feature, got {ft}")
        if ft is not None:
            check_cloud_channels(self.point_cloud_channels, ft.shape[-1])

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay)

    def get_scheduler_preset(self) -> None:
        return None

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None
