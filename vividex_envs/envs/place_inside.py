"""ViViDex-PlaceInside-v0: put a banana into a large mug with the Adroit hand (or the Allegro hand on
a UR5 arm, ``hand="allegro"``)."""

from __future__ import annotations

import os
from typing import Any

from vividex_envs.envs.pour import POUR_OBSERVATION_LAYOUT, _ContainerTaskEnv
from vividex_envs.vector import RelocateVectorEnv

#: The 358-D state observation: relocate's 346 dims, then the mug container's state (12).
PLACE_INSIDE_OBSERVATION_LAYOUT = POUR_OBSERVATION_LAYOUT


class PlaceInsideEnv(_ContainerTaskEnv):
    """Place the 011_banana inside a large mug with the 30-DoF Adroit hand (default) or the
    Allegro hand on a UR5 arm (`hand="allegro"`, see "Allegro hand" below), imitating a human
    video (ViViDex, Chen et al., ICRA 2025, Table III "place inside").

    ## Description
    The banana lies on the table; the container is the upstream `big_mug`: a ring of 12 wall
    boxes (inner cylinder radius 8.1 cm, height 14.4 cm) on a base plate, free, 6.5 kg, centred
    near (0, 0). The reference (upstream: `ycb-011_banana-20200820-subject-03-20200820_141935`;
    without data a built-in scripted reach-grasp-lift of the stand-in banana) is cut where the
    banana rose 24 cm; its tail goes to the goal (0, -0.02) at that height in 2 cm steps while
    turning the banana about world x linearly to -90 deg, then descends 8 x 2 cm into the mug.
    The trajectory-guided reward, stages and termination are relocate's (`RelocateEnv`).

    ## Action Space
    `Box(-1, 1, (30,), float32)`: as `ViViDex-Relocate-v0`.

    ## Observation Space
    `Box(-inf, inf, (358,), float32)` (upstream size 358):

    | Slice | Size | Observation |
    |-------|------|-------------|
    | 0:346 | 346 | as `ViViDex-Relocate-v0` (the banana is the object) |
    | 346:352 | 6 | mug position and rotation vector relative to its start |
    | 352:358 | 6 | mug linear and angular velocity |

    ## Rewards
    As `ViViDex-Relocate-v0` (info keys `reward_*`), against the placing reference.

    ## Starting State
    Hand at qpos = 0; banana at x = 0.22, y = 0 (stage 0); mug upright on the table.

    ## Randomizations (per reset, seeded)
    From stage 1: banana x = 0.22 + U(-0.05, 0.05), y = U(0, 0.1), no rotation (upstream).

    ## Success Conditions
    `info["success"]`, every step: the fraction of the banana's volume inside the mug's inner
    cylinder (radius 8.1 cm, height 14.4 cm, in the mug's frame), computed in Rust from points on
    a 4 mm grid (3861 for the YCB banana) inside the banana's collision pieces. The value at the last step is
    `info["episode_metrics"]["success"]`.

    ## Episode End
    As relocate (train mode: early termination); truncated after 80 steps.

    ## Arguments
    Those of `ViViDex-Relocate-v0` (`object` defaults to `011_banana`; `trajectory` to the
    upstream place sequence when `data_dir` is set).

    `hand` is `"adroit"` (default, everything above) or `"allegro"` (below; needs `data_dir`).

    ## Allegro hand (`hand="allegro"`)
    The UR5 + Allegro in the SAPIEN scene of `ViViDex-Relocate-v0(hand="allegro")`, with the [MJ]
    place layout moved onto the SAPIEN table (`TaskParams::place_inside_sapien` in
    `rust/core/src/tasks/params.rs`; the spec has no [SP] place scene). The reference
    `trajectories/allegro/place.npz` is the [MJ] banana sequence's human motion retargeted to the
    Allegro (same object poses); besides the usual keys it holds `base_pos` / `base_quat`, the
    palm's position and orientation (wxyz), equal to the floating hand's FK of `robot_qpos` (to
    1e-15), and it has no tail: its banana rises 35 cm and holds still, long axis along world y.

    | | `hand="adroit"` | `hand="allegro"` |
    |---|---|---|
    | Reference | `trajectories/ycb/ycb-011_banana-...-141935` | `trajectories/allegro/place.npz` |
    | Banana start (stage 0) | (0.22, 0) | (0.55, 0.20): where the per-reset IK reaches every frame |
    | Big mug (fixed) | (-0.0008, 0) | (0.3292, 0.20): banana - (0.2208, 0), as [MJ] |
    | Goal (fixed, keyframe height) | (0, -0.02) | (0.33, 0.18): banana - (0.22, 0.02), as [MJ] |
    | Randomisation from stage 1 | banana x + U(-0.05, 0.05), y + U(0, 0.1) | same offsets |
    | Tail | cut at 24 cm lift, turn about world x to -90 deg, 8 x 2 cm down | same |
    | Pre-grasp window | from the first frame with ARTz > 0 | 15 steps ([SP]; the file has 12 pre-grasp frames) |
    | Observation | 358 | 404 (`pour.ALLEGRO_CONTAINER_OBSERVATION_LAYOUT`): the 392-D Allegro vector, then the mug's 12 |
    | Actions | 30-D | 22-D `twist` (default) / `joint` / `relative` |

    Success is the same volume fraction in the mug's cylinder. The retargeted banana grasp is
    weak in simulation (its thumb stays 4.5 cm off the banana): a scripted controller along the
    reference with the thumb closed further carries the banana over the mug in 1 of 6 tested
    episodes (docs/allegro.md).

    ## Version History
    * v0: initial release; `hand="allegro"` added.
    """

    TASK = "place_inside"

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
        tail_ease_steps: int = 0,
        approach_open: float = 0.0,
        pregrasp_window: int = 0,
        arm_ik_max_step: float = 0.0,
        approach_slowdown: float = 1.0,
        fit_root_in_range: bool = False,
    ) -> None:
        self._init_common(
            None, object=object, trajectory=trajectory, data_dir=data_dir, mode=mode, stage=stage,
            action_mode=action_mode, residual_scale=residual_scale, residual_finger_scale=residual_finger_scale,
            grasp_squeeze=grasp_squeeze, reward=reward, sim=sim, render_mode=render_mode, hand_init=hand_init,
            obs_mode=obs_mode, point_cloud=point_cloud, render_camera=render_camera, render_size=render_size,
            hand=hand, tail_ease_steps=tail_ease_steps, approach_open=approach_open,
            pregrasp_window=pregrasp_window, arm_ik_max_step=arm_ik_max_step,
            approach_slowdown=approach_slowdown, fit_root_in_range=fit_root_in_range,
        )


class PlaceInsideVectorEnv(RelocateVectorEnv):
    """``gym.make_vec("ViViDex-PlaceInside-v0", num_envs=N)``: N place-inside envs batched in Rust."""

    TASK = "place_inside"
