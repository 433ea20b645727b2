"""Configurations of the point-cloud diffusion policy (DP3 encoder + LeRobot's diffusion UNet).

Two registered types (``lerobot-train --policy.type=NAME``):

``vividex_dp3``
    DP3's settings (spec section 5, lerobot-notes.md): horizon 16, n_obs_steps 2, n_action_steps 8,
    UNet down dims 512/1024/2048, kernel 5, 8 groups; DDIM with 100 train / 10 inference steps,
    squaredcos_cap_v2, prediction ``sample``, clipped samples; AdamW lr 1e-4, weight decay 1e-6,
    cosine schedule with 500 warm-up steps.
``vividex_dp3_cpu``
    The same layers, sized to train on a CPU: UNet down dims 64/128/256, diffusion-step embedding
    64, PointNet widths 32/64/128 (the 64/128/256 PointNet alone cost 0.49 s of CPU per batch of
    64 x 2 x 512 points here; benchmarks/lerobot_throughput.py, docs/lerobot.md).

Inputs: ``observation.state`` (proprioception, 1-D) and, when the dataset has it,
``observation.point_cloud`` (``(N, C)`` float32, C = 3 world xyz or more frame-feature channels).
Both are min-max normalised per channel from the dataset stats (a cloud's stats are per channel,
pooled over points and time: DP3's per-xyz "limits" normaliser); actions are min-max normalised.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.utils.constants import OBS_STATE

from .pointnet import check_cloud_channels

__all__ = ["OBS_POINT_CLOUD", "VividexDP3Config", "VividexDP3CpuConfig", "drop_video_inputs"]

#: Dataset / batch key of the point cloud.
OBS_POINT_CLOUD = "observation.point_cloud"


def drop_video_inputs(config: PreTrainedConfig) -> None:
    """Remove the VISUAL inputs (a dataset's rendered video, ``vividex collect --video``) from
    ``config.input_features``: the video is for people to look at; these policies read the state
    and the cloud. Their checkpoints then list only the inputs they use."""
    if config.input_features:
        config.input_features = {k: ft for k, ft in config.input_features.items() if ft.type is not FeatureType.VISUAL}


@PreTrainedConfig.register_subclass("vividex_dp3")
@dataclass
class VividexDP3Config(DiffusionConfig):
    """DP3-style point-cloud diffusion policy. Fields beyond ``DiffusionConfig``:

    Args:
        point_cloud_key: batch key of the cloud (``observation.point_cloud``).
        pointnet_dims: per-point MLP widths (DP3: 64, 128, 256).
        pointnet_out_dim: cloud feature size after max-pool (DP3: 64).
        state_mlp_dims: proprioception MLP widths (DP3: 64, 64).
        pointnet_layernorm: LayerNorm after each PointNet layer (DP3: yes).
        point_cloud_channels: indices of the cloud channels the encoder reads (default: all); e.g.
            ``pointnet.cloud_frame_channels("world", 21)`` = (0, 1, 2), the world xyz of an Allegro
            ``frame="all"`` cloud (``vividex train-visual --cloud-frame``).
    """

    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    drop_n_last_frames: int = 7  # horizon - n_action_steps - n_obs_steps + 1

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MIN_MAX,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    down_dims: tuple[int, ...] = (512, 1024, 2048)
    kernel_size: int = 5
    n_groups: int = 8
    diffusion_step_embed_dim: int = 128
    noise_scheduler_type: str = "DDIM"
    num_train_timesteps: int = 100
    num_inference_steps: int | None = 10
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "sample"
    clip_sample: bool = True
    # No image backbone: do not download torchvision weights.
    pretrained_backbone_weights: str | None = None

    optimizer_lr: float = 1e-4
    optimizer_weight_decay: float = 1e-6
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 500

    point_cloud_key: str = OBS_POINT_CLOUD
    pointnet_dims: tuple[int, ...] = (64, 128, 256)
    pointnet_out_dim: int = 64
    state_mlp_dims: tuple[int, ...] = (64, 64)
    pointnet_layernorm: bool = True
    point_cloud_channels: tuple[int, ...] | None = None

    def __post_init__(self):
        super().__post_init__()
        if self.n_action_steps > self.horizon - self.n_obs_steps + 1:
            raise ValueError(
                f"n_action_steps ({self.n_action_steps}) must be <= horizon - n_obs_steps + 1 "
                f"({self.horizon - self.n_obs_steps + 1})"
            )

    @property
    def point_cloud_feature(self):
        """The cloud's PolicyFeature, or None when the inputs have no cloud (state-only diffusion)."""
        ft = (self.input_features or {}).get(self.point_cloud_key)
        return ft

    def validate_features(self) -> None:
        drop_video_inputs(self)
        if self.robot_state_feature is None:
            raise ValueError(f"the inputs need {OBS_STATE!r} (proprioception); got {sorted(self.input_features or {})}")
        if len(self.robot_state_feature.shape) != 1:
            raise ValueError(f"{OBS_STATE!r} must be 1-D, got shape {tuple(self.robot_state_feature.shape)}")
        ft = self.point_cloud_feature
        if ft is not None:
            if len(ft.shape) != 2:
                raise ValueError(f"{self.point_cloud_key!r} must have shape (points, channels), got {tuple(ft.shape)}")
            if ft.type is not FeatureType.STATE:
                raise ValueError(f"{self.point_cloud_key!r} must be a STATE feature (float32 array), got {ft.type}")
            check_cloud_channels(self.point_cloud_channels, ft.shape[-1])
        if self.image_features:
            raise ValueError(f"image inputs are not supported by this policy: {sorted(self.image_features)}")


@PreTrainedConfig.register_subclass("vividex_dp3_cpu")
@dataclass
class VividexDP3CpuConfig(VividexDP3Config):
    """``vividex_dp3`` sized for a CPU (UNet 64/128/256, step embedding 64, PointNet 32/64/128)."""

    down_dims: tuple[int, ...] = (64, 128, 256)
    diffusion_step_embed_dim: int = 64
    pointnet_dims: tuple[int, ...] = (32, 64, 128)
