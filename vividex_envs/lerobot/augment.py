"""Training-time augmentation of point-cloud batches (``vividex train-visual --cloud-jitter/--cloud-resample``).

Applied by ``train_visual`` to the raw batch (metres, before the policy's normaliser), never at
evaluation. Two transforms, both of which keep every channel of a cloud consistent with its world
points, so that a jittered cloud is one the observer could have rendered:

================  ==========================================================================
``jitter``        Gaussian noise of ``jitter`` m (per axis) on every visible point. The same
                  world offset ``n`` moves ``p`` (channels 0-2), ``p - goal`` (3-5, when present)
                  and every hand-frame block ``R_k^T (p - t_k)`` by ``R_k^T n``. ``R_k`` is not
                  stored; it is recovered from the cloud itself, exactly, by least squares of
                  the hand block on the world points (the block is an affine function of them).
                  Padding points (``(1, 1, 1)`` m, ``render/pointcloud.rs``) are left as they are.
``resample``      Each cloud's ``N`` points are redrawn from its own points with replacement
                  (about 63 % distinct): with a max-pooled encoder, a random sub-cloud.
================  ==========================================================================

Channel layouts (``render/pointcloud.rs`` ``FrameFeatures``): 3 world; 6 target ``[p, p - goal]``;
``3 + 3K`` hand ``[p, hand frames]``; ``6 + 3K`` all ``[p, p - goal, hand frames]``. The layout is
read from the channel count and the frame the dataset was collected with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["CloudAugmentation", "PAD_POINT"]

#: Padding point of a cloud with fewer visible points (world frame, m; ``render/pointcloud.rs``).
PAD_POINT = np.array([1.0, 1.0, 1.0], dtype=np.float32)


@dataclass(frozen=True)
class CloudAugmentation:
    """``jitter``: noise sd in m (0: off); ``resample``: redraw the points with replacement;
    ``frame``: the frame the clouds were collected with (``world``, ``target``, ``hand``, ``all``)."""

    jitter: float = 0.0
    resample: bool = False
    frame: str = "all"

    def __post_init__(self):
        if not np.isfinite(self.jitter) or self.jitter < 0 or self.jitter > 0.05:
            raise ValueError(f"cloud jitter must be in [0, 0.05] m, got {self.jitter!r}")
        if self.frame not in ("world", "target", "hand", "all"):
            raise ValueError(f"unknown cloud frame {self.frame!r}: expected world, target, hand or all")

    @property
    def active(self) -> bool:
        return self.jitter > 0 or self.resample

    def to_dict(self) -> dict:
        return asdict(self)

    def _layout(self, channels: int) -> tuple[int | None, int]:
        """(offset of the ``p - goal`` block or None, offset of the first hand block)."""
        if self.frame == "world":
            ok, target, hand0 = channels == 3, None, 3
        elif self.frame == "target":
            ok, target, hand0 = channels == 6, 3, 6
        elif self.frame == "hand":
            ok, target, hand0 = channels >= 6 and channels % 3 == 0, None, 3
        else:
            ok, target, hand0 = channels >= 6 and channels % 3 == 0, 3, 6
        if not ok:
            raise ValueError(f"a frame={self.frame!r} cloud cannot have {channels} channels")
        return target, hand0

    def __call__(self, cloud: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``cloud`` ``(..., N, C)`` float32 -> an augmented copy of the same shape."""
        if not self.active:
            return cloud
        shape = cloud.shape
        if cloud.ndim < 2:
            raise ValueError(f"point cloud batch must be (..., points, channels), got shape {shape}")
        x = np.array(cloud, dtype=np.float32).reshape(-1, shape[-2], shape[-1])  # (M, N, C), a copy
        if self.resample:
            idx = rng.integers(0, shape[-2], size=x.shape[:2])
            x = np.take_along_axis(x, idx[..., None], axis=1)
        if self.jitter > 0:
            x = self._jitter(x, rng)
        return x.reshape(shape)

    def _jitter(self, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        target, hand0 = self._layout(x.shape[-1])
        world = x[..., :3]
        visible = ~np.all(world == PAD_POINT, axis=-1)  # (M, N)
        noise = rng.normal(0.0, self.jitter, size=world.shape).astype(np.float32) * visible[..., None]
        blocks = range(hand0, x.shape[-1], 3)
        rots = [self._frame_rotation(world, x[..., k:k + 3], visible) for k in blocks]
        x[..., :3] += noise
        if target is not None:
            x[..., target:target + 3] += noise
        for k, r in zip(blocks, rots):
            x[..., k:k + 3] += noise @ r  # row form: (R^T n)^T = n^T R
        return x

    @staticmethod
    def _frame_rotation(world: np.ndarray, local: np.ndarray, visible: np.ndarray) -> np.ndarray:
        """Per cloud, ``R`` (M, 3, 3) with ``local = (world - t) R`` (rows), by least squares on the
        visible points; a cloud with too few points to fix it gets ``R = 0`` (no noise there)."""
        w = visible[..., None].astype(np.float64)
        n = np.maximum(w.sum(axis=1, keepdims=True), 1.0)
        pc = world - (world * w).sum(axis=1, keepdims=True) / n
        qc = local - (local * w).sum(axis=1, keepdims=True) / n
        pc, qc = pc * w, qc * w
        a = np.einsum("mni,mnj->mij", pc, pc)
        b = np.einsum("mni,mnj->mij", pc, qc)
        good = np.linalg.det(a) > 1e-12
        r = np.zeros_like(a)
        if good.any():
            r[good] = np.linalg.solve(a[good], b[good])
        return r.astype(np.float32)
