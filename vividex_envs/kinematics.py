"""Robot kinematics by robot name (``"adroit"``, ``"ur5_allegro"``), computed in Rust.

::

    from vividex_envs import kinematics
    pos = kinematics.forward("adroit", qpos)            # dict body name -> (T, 3) world positions
    info = kinematics.robot_info("adroit")               # joint names, limits, bodies, tables

Robots are loaded as the environments load them: ``"adroit"`` from ``data_dir`` (else
``$VIVIDEX_DATA``, else gymnasium-robotics' ``adroit_relocate.xml`` patched to the upstream hand);
``"ur5_allegro"`` from ``<data_dir>/robots/ur5_allegro`` once its URDF loader is registered in
``vividex_core::retarget::robots::load``.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np

from vividex_envs import _vividex
from vividex_envs.paths import gymnasium_robotics_adroit_xml, resolve_data_dir

__all__ = ["ROBOT_NAMES", "forward", "robot_info", "robot_sources", "urdf"]

#: Robot names the kinematics and retargeting APIs accept.
ROBOT_NAMES: tuple[str, ...] = tuple(_vividex.ROBOT_NAMES)


def robot_sources(data_dir: str | os.PathLike | None = None) -> dict[str, str | None]:
    """``data_dir`` / ``gym_adroit_xml`` keyword arguments of the Rust loaders.

    Raises:
        FileNotFoundError: ``data_dir`` (or ``$VIVIDEX_DATA``) names a missing directory.
    """
    data = resolve_data_dir(data_dir)
    gym_xml = gymnasium_robotics_adroit_xml() if data is None else None
    return {"data_dir": None if data is None else str(data), "gym_adroit_xml": None if gym_xml is None else str(gym_xml)}


def _check_robot(robot: str) -> None:
    if not isinstance(robot, str):
        raise TypeError(f"robot must be a robot name ({', '.join(ROBOT_NAMES)}), got {type(robot).__name__}")


def forward(
    robot: str,
    qpos: Any,
    links: Sequence[str] | None = None,
    *,
    data_dir: str | os.PathLike | None = None,
) -> dict[str, np.ndarray]:
    """World positions of robot bodies.

    Args:
        robot: ``"adroit"`` or ``"ur5_allegro"``.
        qpos: (T, dof) joint positions in the robot's qpos order (a (dof,) vector gives (3,) arrays).
        links: body names (default: every body).
        data_dir: data directory (default ``$VIVIDEX_DATA``, else built-in sources).

    Returns:
        dict body name -> (T, 3) float64 world positions.

    Raises:
        ValueError: wrong qpos shape or non-finite values. UnknownNameError: unknown robot or body.
    """
    _check_robot(robot)
    q = np.asarray(qpos, dtype=np.float64)
    single = q.ndim == 1
    if single:
        q = q[None, :]
    if q.ndim != 2:
        raise ValueError(f"qpos must have shape (T, dof) or (dof,), got {q.shape}")
    out = _vividex.robot_forward(robot, np.ascontiguousarray(q), None if links is None else list(links), **robot_sources(data_dir))
    return {k: v[0] for k, v in out.items()} if single else out


def robot_info(robot: str, *, data_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """dof, joint_names, joint_limits (dof, 2), body_names, jpos_bodies (what trajectories store
    in ``robot_jpos``), hand_table [(MANO index, body)], couplings [(leader, follower, coeff)] and
    initial_qpos (the mean of the joint limits, q_0 of Eq. 1)."""
    _check_robot(robot)
    return _vividex.robot_info(robot, **robot_sources(data_dir))


def urdf(robot: str, *, data_dir: str | os.PathLike | None = None) -> str:
    """A kinematics-only URDF of the robot (no geometry or inertia; joints in qpos order, the same
    forward kinematics as :func:`forward`; couplings are not written)."""
    _check_robot(robot)
    return _vividex.robot_urdf(robot, **robot_sources(data_dir))
