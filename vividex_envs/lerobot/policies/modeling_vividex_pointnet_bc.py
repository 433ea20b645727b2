"""PointNet behaviour cloning: DP3 encoder + tanh MLP head, MSE on the normalised action."""

from __future__ import annotations

import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE

from .configuration_vividex_pointnet_bc import VividexPointNetBCConfig
from .pointnet import ObservationEncoder

__all__ = ["VividexPointNetBCPolicy"]


class VividexPointNetBCPolicy(PreTrainedPolicy):
    """LeRobot policy ``vividex_pointnet_bc``. Batch: ``observation.state`` ``(B, S)``,
    ``observation.point_cloud`` ``(B, N, C)``; ``action`` ``(B, A)`` for training."""

    config_class = VividexPointNetBCConfig
    name = "vividex_pointnet_bc"

    def __init__(self, config: VividexPointNetBCConfig, **kwargs):
        super().__init__(config)
        config.validate_features()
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
        layers: list[nn.Module] = []
        prev = self.encoder.out_dim
        for h in config.head_dims:
            layers += [nn.Linear(prev, h), nn.Tanh()]
            prev = h
        layers.append(nn.Linear(prev, config.action_feature.shape[0]))
        self.head = nn.Sequential(*layers)

    def get_optim_params(self):
        return self.parameters()

    def reset(self):
        """Nothing to clear: BC keeps no history."""

    def _predict(self, batch: dict[str, Tensor]) -> Tensor:
        state = batch[OBS_STATE]
        cloud = batch.get(self.config.point_cloud_key) if self.encoder.pointnet is not None else None
        if state.ndim == 3:  # (B, 1, S) from a dataset with observation deltas
            state = state[:, -1]
            cloud = None if cloud is None else cloud[:, -1]
        return self.head(self.encoder(state, cloud))

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        target = batch[ACTION]
        if target.ndim == 3:
            target = target[:, 0]
        loss = F.mse_loss(self._predict(batch), target)
        return loss, {"mse": float(loss.detach())}

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self._predict(batch).unsqueeze(1)

    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.eval()
        return self._predict(batch)
