"""ViViDex-Pour-v0: pour particles from a mug into a container with the Adroit hand."""

from __future__ import annotations

import os
from typing import Any

from vividex_envs.envs.relocate import OBSERVATION_LAYOUT, RelocateEnv
from vividex_envs.vector import RelocateVectorEnv

#: The 358-D state observation: relocate's 346 dims, then the container's state (12).
CONTAINER_LAYOUT: tuple[tuple[str, int], ...] = (
    ("container_qpos", 6),
    ("container_qvel", 6),
)
POUR_OBSERVATION_LAYOUT: tuple[tuple[str, int], ...] = OBSERVATION_LAYOUT + CONTAINER_LAYOUT


class _ContainerTaskEnv(RelocateEnv):
    """Shared base of the container tasks: the relocate machinery with a Rust task name, the
    task options and the pickling of the constructor arguments."""

    TASK = ""

    def _init_common(self, task_options: dict[str, Any] | None, **kwargs: Any) -> None:
        self._task_options = task_options
        self._init_args = dict(kwargs, **(task_options or {}))
        RelocateEnv.__init__(self, **kwargs)

    def __getstate__(self):
        return {"init_args": self._init_args}

    def __setstate__(self, state):
        self.__init__(**state["init_args"])


class PourEnv(_ContainerTaskEnv):
    """Pour particles from the 025_mug into a container with the 30-DoF Adroit hand, imitating a
    human video (ViViDex, Chen et al., ICRA 2025, Table III "pour").

    ## Description
    The mug stands on the table with particles in it; a free tank (0.15 m x 0.15 m, 2.5 kg, the
    upstream `water_tank`) stands at (-0.08, -0.1). The reference (upstream:
    `ycb-025_mug-20200709-subject-01-20200709_150949`; without data a built-in scripted
    reach-grasp-lift of the stand-in mug) is cut where the mug rose 12 cm and its tail is bent
    to the goal (-0.025, -0.1) at that height, tilting the mug about world y linearly to -120 deg,
    so that its opening faces the tank. The trajectory-guided reward, stages and termination are
    relocate's (`RelocateEnv`).

    ## Action Space
    `Box(-1, 1, (30,), float32)`: as `ViViDex-Relocate-v0` (absolute or residual servo targets).

    ## Observation Space
    `Box(-inf, inf, (358,), float32)` (upstream size 358): relocate's 346-D state vector, then

    | Slice | Size | Observation |
    |-------|------|-------------|
    | 0:346 | 346 | as `ViViDex-Relocate-v0` (the mug is the object) |
    | 346:352 | 6 | tank position and rotation vector relative to its start |
    | 352:358 | 6 | tank linear and angular velocity |

    `POUR_OBSERVATION_LAYOUT` gives the same table programmatically.

    ## Rewards
    As `ViViDex-Relocate-v0`: pre-grasp keypoint reward, then contact, object-pose, lift and hand
    terms (info keys `reward_*`) against the tilting reference. The pour success is not a reward
    term (as upstream).

    ## Starting State
    Hand at qpos = 0; mug at x = 0.22, y = 0 (stage 0); particles stacked in hexagonal layers on
    the mug's floor (they settle within a few steps); tank at (-0.08, -0.1) on the table.

    ## Randomizations (per reset, seeded)
    From stage 1: mug x = 0.22 + U(-0.06, 0.04), y = U(0, 0.1), no rotation (upstream). The goal
    is fixed.

    ## Success Conditions
    `info["success"]`, every step: the fraction of particles inside the tank's volume (|x|, |y| <
    7.5 cm around its centre, 0 < z < 8 cm above its bottom, in the tank's frame: upstream's box
    for a tank that may move). The same value at the last step is `info["episode_metrics"]["success"]`.

    ## Episode End
    As relocate (train mode: early termination); truncated after 100 steps.

    ## Arguments
    Those of `ViViDex-Relocate-v0` (`object` defaults to `025_mug`, the only object allowed;
    `trajectory` to the upstream pour sequence when `data_dir` is set), plus:

    | Argument | Default | Meaning |
    |----------|---------|---------|
    | `particle_count` | 12 | number of particles (upstream: 12) |
    | `particle_radius` | 0.01 | particle radius in m (upstream: 0.01; 2 mm to 2 cm), water density |

    Particles that do not fit below the mug's rim are a `ValueError` (e.g. 300 of radius 4 mm fit).

    `hand="allegro"` raises `ValueError`: the SAPIEN version's pour and place references
    (`trajectories/allegro/pour.npz`, `place.npz`) have no containers (spec section 8: their tails
    only lift the object to 0.2 m), and this task's containers stand at MuJoCo-table positions
    (tank at (-0.08, -0.1), big mug at (0.01, 0)), at or beyond the edge of the SAPIEN table
    (x from 0 to 1.125 m) and away from the UR5's workspace there.

    ## Version History
    * v0: initial release.
    """

    TASK = "pour"

    def __init__(
        self,
        object: str | None = None,
        trajectory: str | os.PathLike | None = None,
        data_dir: str | os.PathLike | None = None,
        mode: str = "train",
        stage: int | None = None,
        action_mode: str | None = None,
        residual_scale: float | None = None,
        residual_finger_scale: float | None = None,
        grasp_squeeze: float = 0.0,
        reward: dict[str, Any] | None = None,
        sim: dict[str, Any] | None = None,
        render_mode: str | None = None,
        hand_init: str = "zero",
        obs_mode: str = "state",
        point_cloud: dict[str, Any] | None = None,
        render_camera: str | dict[str, Any] | None = None,
        render_size: tuple[int, int] = (480, 480),
        hand: str = "adroit",
        particle_count: int | None = None,
        particle_radius: float | None = None,
    ) -> None:
        opts = {k: v for k, v in (("particle_count", particle_count), ("particle_radius", particle_radius))
                if v is not None}
        self._init_common(
            opts or None, object=object, trajectory=trajectory, data_dir=data_dir, mode=mode, stage=stage,
            action_mode=action_mode, residual_scale=residual_scale, residual_finger_scale=residual_finger_scale,
            grasp_squeeze=grasp_squeeze, reward=reward, sim=sim, render_mode=render_mode, hand_init=hand_init,
            obs_mode=obs_mode, point_cloud=point_cloud, render_camera=render_camera, render_size=render_size,
            hand=hand,
        )


class PourVectorEnv(RelocateVectorEnv):
    """``gym.make_vec("ViViDex-Pour-v0", num_envs=N)``: N pour envs batched in Rust."""

    TASK = "pour"
