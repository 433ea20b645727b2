"""ViViDex-Pour-v0: pour particles from a mug into a container with the Adroit hand (or the Allegro
hand on a UR5 arm, ``hand="allegro"``)."""

from __future__ import annotations

import os
from typing import Any

from vividex_envs.envs.relocate import ALLEGRO_OBSERVATION_LAYOUT, OBSERVATION_LAYOUT, RelocateEnv
from vividex_envs.vector import RelocateVectorEnv

#: The 358-D state observation: relocate's 346 dims, then the container's state (12).
CONTAINER_LAYOUT: tuple[tuple[str, int], ...] = (
    ("container_qpos", 6),
    ("container_qvel", 6),
)
POUR_OBSERVATION_LAYOUT: tuple[tuple[str, int], ...] = OBSERVATION_LAYOUT + CONTAINER_LAYOUT
#: The 404-D state observation with ``hand="allegro"``: the Allegro relocate vector (392), then
#: the container's state (12). Pour and place inside alike.
ALLEGRO_CONTAINER_OBSERVATION_LAYOUT: tuple[tuple[str, int], ...] = ALLEGRO_OBSERVATION_LAYOUT + CONTAINER_LAYOUT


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
    """Pour particles from the 025_mug into a container with the 30-DoF Adroit hand (default) or
    the Allegro hand on a UR5 arm (`hand="allegro"`, see "Allegro hand" below), imitating a human
    video (ViViDex, Chen et al., ICRA 2025, Table III "pour").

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

    `hand` is `"adroit"` (default, everything above) or `"allegro"` (below; needs `data_dir`).

    ## Allegro hand (`hand="allegro"`)
    The UR5 + Allegro in the SAPIEN scene of `ViViDex-Relocate-v0(hand="allegro")` (22-D arm
    actions, SAPIEN table 1.125 x 1.08 m centred at (0.5625, 0), robot base (0.765, -0.09, 0),
    20 Hz), with the [MJ] pour layout moved onto that table (`TaskParams::pour_sapien` in
    `rust/core/src/tasks/params.rs`; the spec has no [SP] pour scene):

    | | `hand="adroit"` | `hand="allegro"` |
    |---|---|---|
    | Reference | `trajectories/ycb/ycb-025_mug-...-150949` | `trajectories/allegro/pour.npz` (the same human video retargeted to the Allegro; it only lifts the mug, the tilt is the tail's, as for the Adroit) |
    | Mug start (stage 0) | (0.22, 0) | (0.40, 0.35) |
    | Tank centre (fixed) | (-0.08, -0.1) | (0.10, 0.25): mug - (0.30, 0.10), as [MJ] |
    | Goal (fixed, keyframe height) | (-0.025, -0.1) | (0.155, 0.25): mug - (0.245, 0.10), as [MJ] |
    | Randomisation from stage 1 | mug x + U(-0.06, 0.04), y + U(0, 0.1) | same offsets |
    | Tail | cut at 12 cm lift, tilt about world y to -120 deg | same |
    | Pre-grasp window | from the first frame with ARTz > 0 | 15 steps ([SP]) |
    | Observation | 358 | 404 (`ALLEGRO_CONTAINER_OBSERVATION_LAYOUT`): the 392-D Allegro vector, then the tank's 12 |
    | Actions | 30-D | 22-D `twist` (default) / `joint` / `relative` |
    | Object material | density 1250, friction 1 | density 1000, friction 1.5 ([SP]) |

    Success is the same particle fraction in the tank's frame. A scripted controller along the
    reference (`grasp_check.follow_reference_allegro`, the reference at half speed) lifts the mug
    13 cm, tilts it 111-120 deg and pours 11-12 of the 12 particles into the tank in 5 of 5 tested
    episodes; at the reference's own rate the arm loses the mug (docs/allegro.md).

    ## Version History
    * v0: initial release; `hand="allegro"` added.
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
        tail_ease_steps: int = 0,
        approach_open: float = 0.0,
        pregrasp_window: int = 0,
        arm_ik_max_step: float = 0.0,
        approach_slowdown: float = 1.0,
        fit_root_in_range: bool = False,
    ) -> None:
        opts = {k: v for k, v in (("particle_count", particle_count), ("particle_radius", particle_radius))
                if v is not None}
        self._init_common(
            opts or None, object=object, trajectory=trajectory, data_dir=data_dir, mode=mode, stage=stage,
            action_mode=action_mode, residual_scale=residual_scale, residual_finger_scale=residual_finger_scale,
            grasp_squeeze=grasp_squeeze, reward=reward, sim=sim, render_mode=render_mode, hand_init=hand_init,
            obs_mode=obs_mode, point_cloud=point_cloud, render_camera=render_camera, render_size=render_size,
            hand=hand, tail_ease_steps=tail_ease_steps, approach_open=approach_open,
            pregrasp_window=pregrasp_window, arm_ik_max_step=arm_ik_max_step,
            approach_slowdown=approach_slowdown, fit_root_in_range=fit_root_in_range,
        )


class PourVectorEnv(RelocateVectorEnv):
    """``gym.make_vec("ViViDex-Pour-v0", num_envs=N)``: N pour envs batched in Rust."""

    TASK = "pour"
