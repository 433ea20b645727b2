"""Retargeting human hand keypoints to robot joint trajectories (the ViViDex paper's Eq. 1).

Per frame ``t`` the Rust optimiser (``vividex_core::retarget``) solves::

    q_t = argmin_q  sum_j ||x_j(q) - psi_j,t||^2 + alpha ||q - q_{t-1}||^2,   q within joint limits

with ``x_j`` the forward-kinematics positions of the chosen robot bodies, ``psi_j,t`` the targets,
``alpha = 4e-3`` and ``q_{-1}`` the mean of the joint limits, warm-starting from the previous frame
(projected Levenberg-Marquardt, analytic Jacobians; Adroit finger couplings held exactly).

Two levels::

    from vividex_envs.retarget import retarget, retarget_dexycb
    qpos = retarget("adroit", ["palm", "thdistal_point"], targets)          # targets (T, 2, 3)
    ref = retarget_dexycb(joint_3d, pose_y, "006_mustard_bottle", out="ref.npz", data_dir=...)

``retarget_dexycb`` writes the npz format of ``trajectories/ycb`` (robot_qpos, robot_jpos,
object_translation, object_orientation wxyz, length, pregrasp_step) that
``gym.make("ViViDex-Relocate-v0", trajectory=path)`` loads. Keypoint correspondence (MANO 21-joint
order -> robot bodies) is documented per hand in ``rust/core/src/retarget/correspondence.rs`` and
docs/retarget.md; :func:`hand_table` returns it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vividex_envs import _vividex
from vividex_envs.kinematics import ROBOT_NAMES, robot_info, robot_sources

__all__ = ["ALPHA", "ROBOT_NAMES", "retarget", "retarget_dexycb", "load_dexycb_labels", "hand_table", "matrix_to_wxyz"]

#: Weight of the temporal term of Eq. 1 (ViViDex paper, Sec. III-A).
ALPHA = 4e-3

#: Number of hand joints of MANO / DexYCB ``joint_3d``.
MANO_JOINTS = 21


def hand_table(robot: str, *, data_dir: str | os.PathLike | None = None) -> list[tuple[int, str]]:
    """``[(MANO index, robot body)]`` pairs the DexYCB helper retargets for ``robot``."""
    return [tuple(p) for p in robot_info(robot, data_dir=data_dir)["hand_table"]]


def retarget(
    robot: str,
    link_names: Sequence[str],
    targets: Any,
    alpha: float = ALPHA,
    *,
    q_init: Any = None,
    data_dir: str | os.PathLike | None = None,
    return_info: bool = False,
) -> np.ndarray | tuple[np.ndarray, dict[str, np.ndarray]]:
    """Joint positions whose bodies ``link_names`` follow ``targets`` (Eq. 1).

    Args:
        robot: ``"adroit"`` (30 DoF incl. the free root) or ``"ur5_allegro"``.
        link_names: K robot body names.
        targets: (T, K, 3) world positions (m), one per link and frame.
        alpha: temporal weight (>= 0).
        q_init: (dof,) warm start and temporal anchor of frame 0 (default: mean of joint limits).
        data_dir: data directory (default ``$VIVIDEX_DATA``, else built-in sources).
        return_info: also return ``{"keypoint_error": (T,) mean distance (m), "iterations": (T,)}``.

    Returns:
        (T, dof) float64 joint positions within the joint limits.

    Raises:
        ValueError: bad shapes, non-finite values, alpha < 0. UnknownNameError: unknown robot/body.
    """
    if isinstance(link_names, str):
        raise TypeError("link_names must be a sequence of body names, not a single string")
    names = [str(n) for n in link_names]
    tg = np.asarray(targets, dtype=np.float64)
    if tg.ndim != 3 or tg.shape[1] != len(names) or tg.shape[2] != 3:
        raise ValueError(f"targets must have shape (T, {len(names)}, 3) for {len(names)} link names, got {tg.shape}")
    if tg.shape[0] == 0:
        raise ValueError("targets must have at least one frame")
    qi = None if q_init is None else np.ascontiguousarray(np.asarray(q_init, dtype=np.float64).reshape(-1))
    q, err, iters = _vividex.retarget_keypoints(
        robot, names, np.ascontiguousarray(tg), alpha=float(alpha), q_init=qi, **robot_sources(data_dir)
    )
    if return_info:
        return q, {"keypoint_error": err, "iterations": iters}
    return q


def matrix_to_wxyz(rot: Any) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to unit quaternions (..., 4) wxyz (w >= 0)."""
    r = np.asarray(rot, dtype=np.float64)
    m = r.reshape(-1, 3, 3)
    out = np.empty((m.shape[0], 4))
    for i, a in enumerate(m):
        tr = np.trace(a)
        if tr > 0:
            s = 2.0 * np.sqrt(tr + 1.0)
            q = [0.25 * s, (a[2, 1] - a[1, 2]) / s, (a[0, 2] - a[2, 0]) / s, (a[1, 0] - a[0, 1]) / s]
        else:
            k = int(np.argmax(np.diag(a)))
            i1, i2 = (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(max(1.0 + a[k, k] - a[i1, i1] - a[i2, i2], 1e-300))
            q = [0.0] * 4
            q[0] = (a[i2, i1] - a[i1, i2]) / s
            q[1 + k] = 0.25 * s
            q[1 + i1] = (a[i1, k] + a[k, i1]) / s
            q[1 + i2] = (a[i2, k] + a[k, i2]) / s
        q = np.asarray(q)
        q /= np.linalg.norm(q)
        out[i] = q if q[0] >= 0 else -q
    return out.reshape(r.shape[:-2] + (4,))


def _as_transform(camera_to_world: Any) -> np.ndarray:
    m = np.asarray(camera_to_world, dtype=np.float64)
    if m.shape == (3, 4):
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise ValueError(f"camera_to_world must be a finite (4, 4) or (3, 4) rigid transform, got shape {m.shape}")
    r = m[:3, :3]
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
        raise ValueError("camera_to_world's 3x3 block must be a rotation (orthonormal, det +1)")
    return m


def retarget_dexycb(
    joint_3d: Any,
    pose_y: Any,
    object_name: str,
    *,
    robot: str = "adroit",
    out: str | os.PathLike | None = None,
    camera_to_world: Any = None,
    grasp_index: int | None = None,
    hand_scale: float = 1.0,
    alpha: float = ALPHA,
    q_init: Any = None,
    data_dir: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Turns DexYCB labels into a robot reference trajectory (npz format of ``trajectories/ycb``).

    Args:
        joint_3d: (T, 21, 3) or (T, 1, 21, 3) hand joints in MANO order (DexYCB ``joint_3d``, m).
        pose_y: (T, 3, 4) object pose [R | t] per frame, or (T, N, 3, 4) with ``grasp_index``
            (DexYCB ``pose_y`` and ``ycb_grasp_ind``). The pose is that of the object's model frame,
            taken as the simulator's object body origin.
        object_name: YCB id or short name of the object (``006_mustard_bottle``).
        robot: ``"adroit"`` or ``"ur5_allegro"``.
        out: write the trajectory npz here.
        camera_to_world: (4, 4) transform from the labels' frame to the simulator world (table top
            at z = 0); default: the labels are already in the world frame.
        grasp_index: which object of ``pose_y`` is grasped when it holds several.
        hand_scale: human keypoints are scaled by this factor about the wrist (human -> robot size).
        alpha, q_init, data_dir: as in :func:`retarget`.

    Returns:
        dict with the trajectory arrays (robot_qpos, robot_jpos, object_translation,
        object_orientation, length, pregrasp_step, object_name) plus keypoint_error (T,),
        first_contact (frame or None), links (retargeted bodies) and path.

    Raises:
        ValueError: bad shapes, missing-hand frames (DexYCB marks them with -1), bad transform.
    """
    j = np.asarray(joint_3d, dtype=np.float64)
    if j.ndim == 4 and j.shape[1] == 1:
        j = j[:, 0]
    if j.ndim != 3 or j.shape[1:] != (MANO_JOINTS, 3):
        raise ValueError(f"joint_3d must have shape (T, 21, 3) or (T, 1, 21, 3), got {np.asarray(joint_3d).shape}")
    missing = np.where(np.all(j == -1.0, axis=(1, 2)) | ~np.all(np.isfinite(j), axis=(1, 2)))[0]
    if missing.size:
        raise ValueError(
            f"joint_3d has no hand (all -1 or non-finite) in frames {missing[:10].tolist()}"
            f"{' ...' if missing.size > 10 else ''}; trim or fill them before retargeting"
        )
    p = np.asarray(pose_y, dtype=np.float64)
    if p.ndim == 4:
        if grasp_index is None:
            if p.shape[1] != 1:
                raise ValueError(f"pose_y holds {p.shape[1]} objects per frame: pass grasp_index")
            grasp_index = 0
        if not 0 <= grasp_index < p.shape[1]:
            raise ValueError(f"grasp_index {grasp_index} out of range for pose_y with {p.shape[1]} objects")
        p = p[:, grasp_index]
    if p.ndim != 3 or p.shape[1:] != (3, 4) or p.shape[0] != j.shape[0]:
        raise ValueError(f"pose_y must have shape ({j.shape[0]}, 3, 4) (one [R|t] per frame), got {np.asarray(pose_y).shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("pose_y has non-finite values")
    if camera_to_world is not None:
        m = _as_transform(camera_to_world)
        j = j @ m[:3, :3].T + m[:3, 3]
        rot = np.einsum("ij,tjk->tik", m[:3, :3], p[:, :, :3])
        trans = p[:, :, 3] @ m[:3, :3].T + m[:3, 3]
    else:
        rot, trans = p[:, :, :3], p[:, :, 3]
    det = np.linalg.det(rot)
    bad = np.where(np.abs(det - 1.0) > 1e-3)[0]
    if bad.size:
        raise ValueError(f"pose_y rotation of frame {int(bad[0])} is not a rotation (det {det[bad[0]]:.4f})")
    quat = matrix_to_wxyz(rot)
    qi = None if q_init is None else np.ascontiguousarray(np.asarray(q_init, dtype=np.float64).reshape(-1))
    res = _vividex.retarget_human_demo(
        robot, str(object_name), np.ascontiguousarray(j), np.ascontiguousarray(trans), np.ascontiguousarray(quat),
        out=None if out is None else os.fspath(out), hand_scale=float(hand_scale), alpha=float(alpha), q_init=qi,
        **robot_sources(data_dir),
    )
    return res


def load_dexycb_labels(source: str | os.PathLike | Sequence[str | os.PathLike], grasp_index: int | None = None) -> dict[str, np.ndarray]:
    """Reads DexYCB labels: a directory of per-frame ``labels_*.npz`` (keys ``joint_3d`` (1, 21, 3)
    and ``pose_y`` (N, 3, 4)), a list of such files, or one npz holding stacked ``joint_3d``
    (T, 21, 3) and ``pose_y`` (T, 3, 4) or (T, N, 3, 4) (optionally ``camera_to_world`` (4, 4)).

    Returns:
        dict joint_3d (T, 21, 3), pose_y (T, 3, 4) [grasped object], and camera_to_world if stored.
    """
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if path.is_dir():
            files = sorted(path.glob("labels_*.npz"))
            if not files:
                raise FileNotFoundError(f"{path}: no labels_*.npz files (DexYCB per-frame labels)")
        elif path.is_file():
            files = [path]
        else:
            raise FileNotFoundError(f"{path}: no such DexYCB labels file or directory")
    else:
        files = [Path(f) for f in source]
    def read(f: Path) -> dict[str, np.ndarray]:
        with np.load(f) as d:
            for key in ("joint_3d", "pose_y"):
                if key not in d:
                    raise ValueError(f"{f}: missing key {key!r} (found: {', '.join(d.files)})")
            return {k: d[k] for k in d.files}
    if len(files) == 1 and not files[0].name.startswith("labels_"):
        d = read(files[0])
        j, p = d["joint_3d"], d["pose_y"]
        extra = {"camera_to_world": d["camera_to_world"]} if "camera_to_world" in d else {}
    else:
        frames = [read(f) for f in files]
        j = np.stack([fr["joint_3d"].reshape(-1, MANO_JOINTS, 3)[0] for fr in frames])
        p = np.stack([fr["pose_y"].reshape(-1, 3, 4) for fr in frames])
        extra = {}
    if p.ndim == 4:
        if grasp_index is None:
            if p.shape[1] != 1:
                raise ValueError(f"pose_y holds {p.shape[1]} objects per frame: pass grasp_index (DexYCB ycb_grasp_ind)")
            grasp_index = 0
        p = p[:, grasp_index]
    return {"joint_3d": np.asarray(j, dtype=np.float64).reshape(-1, MANO_JOINTS, 3), "pose_y": np.asarray(p, dtype=np.float64), **extra}
