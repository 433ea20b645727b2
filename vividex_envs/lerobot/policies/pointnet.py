"""The DP3 point-cloud encoder and state MLP shared by the diffusion policy and PointNet BC.

DP3 ("3D Diffusion Policy", Ze et al. 2024; spec section 5 and lerobot-notes.md "DP3 encoder"):
per point ``Linear C-64-128-256``, each followed by LayerNorm and ReLU, max-pool over the points,
then ``Linear 256->64`` and LayerNorm. The proprioception goes through ``Linear state-64, ReLU,
Linear 64-64``. One observation step is encoded as ``cat(cloud 64, state 64)`` = 128 numbers.

``cloud_channel_index`` (the configs' ``point_cloud_channels``) makes the encoder read a subset of
the cloud's channels: a dataset collected with ``frame="all"`` (``[p, p - goal, hand frames]``)
then trains the world-frame, target-frame and hand-frame variants of the paper's Table V
(``cloud_frame_channels``) without being collected again.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

__all__ = ["DP3PointNet", "StateMLP", "ObservationEncoder", "cloud_frame_channels", "check_cloud_channels"]

#: Channel layout of a ``frame="all"`` cloud (``render/pointcloud.rs`` ``FrameFeatures::All``): world
#: xyz (0-2), ``p - goal`` (3-5), then 3 per hand frame.
_ALL_WORLD, _ALL_TARGET, _ALL_HAND0 = (0, 1, 2), (3, 4, 5), 6


def cloud_frame_channels(frame: str, channels: int) -> tuple[int, ...]:
    """Indices of the channels of a ``frame="all"`` cloud with ``channels`` channels that make up the
    ``frame`` features (``"world"``: p; ``"target"``: p, p - goal; ``"hand"``: p and the hand frames;
    ``"all"``: every channel)."""
    if channels < 6 or (channels - 6) % 3:
        raise ValueError(f"a frame='all' cloud has 6 + 3 x hand frames channels, got {channels}")
    hand = tuple(range(_ALL_HAND0, channels))
    table = {"world": _ALL_WORLD, "target": _ALL_WORLD + _ALL_TARGET, "hand": _ALL_WORLD + hand,
             "all": tuple(range(channels))}
    if frame not in table:
        raise ValueError(f"unknown cloud frame {frame!r}: expected one of {sorted(table)}")
    return table[frame]


def check_cloud_channels(index: Sequence[int] | None, channels: int, name: str = "point_cloud_channels") -> None:
    """Raise ``ValueError`` naming ``name`` unless ``index`` is None or distinct ints in [0, channels)."""
    if index is None:
        return
    idx = list(index)
    if not idx or any(not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < channels for i in idx) \
            or len(set(idx)) != len(idx):
        raise ValueError(f"{name} must be distinct channel indices in [0, {channels}), got {tuple(index)!r}")


class DP3PointNet(nn.Module):
    """``(..., N, C)`` points -> ``(..., out_dim)``; invariant to the order and number of points."""

    def __init__(self, in_channels: int, hidden_dims: Sequence[int] = (64, 128, 256), out_dim: int = 64,
                 use_layernorm: bool = True):
        super().__init__()
        layers: list[nn.Module] = []
        prev = in_channels
        for h in hidden_dims:
            layers += [nn.Linear(prev, h), nn.LayerNorm(h) if use_layernorm else nn.Identity(), nn.ReLU()]
            prev = h
        self.point_mlp = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(prev, out_dim), nn.LayerNorm(out_dim) if use_layernorm else nn.Identity())
        self.in_channels = in_channels
        self.out_dim = out_dim

    def forward(self, points: Tensor) -> Tensor:
        """``head(max_n point_mlp(points))``, computed in a cheaper order that gives the same numbers.

        Two rewrites, exact up to ties of the max (benchmarks/lerobot_throughput.py, docs/lerobot.md):
        the ReLUs run in place on the LayerNorm outputs (LayerNorm's and Linear's backward read
        their inputs, not their outputs), and the last layer's ReLU runs after the max-pool, on
        ``(..., H)`` instead of ``(..., N, H)`` (ReLU is monotonic, so ``max_n relu(y_n) =
        relu(max_n y_n)``). On this CPU, forward + backward at 512 points: 0.182 s against 0.215 s
        in the plain order (benchmarks/README.md, session 32).
        """
        if points.shape[-1] != self.in_channels:
            raise ValueError(f"point cloud has {points.shape[-1]} channels, the encoder expects {self.in_channels}")
        layers = list(self.point_mlp)  # (Linear, LayerNorm or Identity, ReLU) per width
        feats = points
        for k in range(0, len(layers), 3):
            feats = layers[k + 1](layers[k](feats))  # (..., N, H)
            if k + 3 < len(layers):
                feats = torch.relu_(feats)
        return self.head(torch.relu(feats.max(dim=-2).values))


class StateMLP(nn.Module):
    """``(..., state_dim)`` -> ``(..., dims[-1])``: Linear, ReLU between layers, none after the last."""

    def __init__(self, state_dim: int, dims: Sequence[int] = (64, 64)):
        super().__init__()
        layers: list[nn.Module] = []
        prev = state_dim
        for i, h in enumerate(dims):
            layers.append(nn.Linear(prev, h))
            if i < len(dims) - 1:
                layers.append(nn.ReLU())
            prev = h
        self.net = nn.Sequential(*layers)
        self.out_dim = prev

    def forward(self, state: Tensor) -> Tensor:
        return self.net(state)


class ObservationEncoder(nn.Module):
    """One observation step ``(state (..., S), cloud (..., N, C) or None)`` -> ``(..., out_dim)``."""

    def __init__(self, state_dim: int, cloud_channels: int | None, pointnet_dims: Sequence[int],
                 pointnet_out_dim: int, state_mlp_dims: Sequence[int], use_layernorm: bool = True,
                 cloud_channel_index: Sequence[int] | None = None):
        super().__init__()
        self.state_mlp = StateMLP(state_dim, state_mlp_dims)
        read, index = cloud_channels, None
        if cloud_channels is not None and cloud_channel_index is not None:
            check_cloud_channels(cloud_channel_index, cloud_channels)
            index = torch.tensor(list(cloud_channel_index), dtype=torch.long)
            read = len(cloud_channel_index)
        # Not persistent: the config holds it, and checkpoints without it still load.
        self.register_buffer("cloud_channel_index", index, persistent=False)
        self.pointnet = (None if read is None
                         else DP3PointNet(read, pointnet_dims, pointnet_out_dim, use_layernorm))
        self.out_dim = self.state_mlp.out_dim + (0 if self.pointnet is None else self.pointnet.out_dim)

    def forward(self, state: Tensor, cloud: Tensor | None) -> Tensor:
        feats = [self.state_mlp(state)]
        if self.pointnet is not None:
            if cloud is None:
                raise ValueError("this policy was built with a point-cloud encoder: the batch needs the point cloud")
            if self.cloud_channel_index is not None:
                cloud = cloud.index_select(-1, self.cloud_channel_index)
            feats.append(self.pointnet(cloud))
        return torch.cat(feats, dim=-1)
