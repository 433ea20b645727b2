"""ViViDex-Relocate-v0: move a YCB object to a goal with the Adroit hand (or the Allegro hand on a
UR5 arm, ``hand="allegro"``), guided by a human video."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vividex_envs import _vividex
from vividex_envs.paths import gymnasium_robotics_adroit_xml, resolve_data_dir

#: Slices of the 346-D state observation (spec section 3), in order: (name, size).
OBSERVATION_LAYOUT: tuple[tuple[str, int], ...] = (
    ("hand_qpos", 30),
    ("object_qpos", 6),
    ("point_positions", 48),
    ("object_com", 3),
    ("point_quaternions", 64),
    ("object_quaternion", 4),
    ("hand_qvel", 30),
    ("object_qvel", 6),
    ("point_velocities", 96),
    ("object_velocity", 6),
    ("future_object_poses", 21),
    ("grasp_minus_object", 3),
    ("fingertips_minus_object", 15),
    ("grasp_minus_goal", 3),
    ("object_minus_goal", 3),
    ("phase_sin", 4),
    ("phase_cos", 4),
)


#: Slices of the 392-D state observation with ``hand="allegro"`` (UR5 + Allegro, 22 joints; the
#: 21 observed bodies are the palm, links 00..15 and the 4 tips; 4 fingertip sites), same order.
ALLEGRO_OBSERVATION_LAYOUT: tuple[tuple[str, int], ...] = (
    ("robot_qpos", 22),
    ("object_qpos", 6),
    ("point_positions", 63),
    ("object_com", 3),
    ("point_quaternions", 84),
    ("object_quaternion", 4),
    ("robot_qvel", 22),
    ("object_qvel", 6),
    ("point_velocities", 126),
    ("object_velocity", 6),
    ("future_object_poses", 21),
    ("grasp_minus_object", 3),
    ("fingertips_minus_object", 12),
    ("grasp_minus_goal", 3),
    ("object_minus_goal", 3),
    ("phase_sin", 4),
    ("phase_cos", 4),
)

#: The robots of ``hand`` and the action modes of each (the first is the default).
HANDS = ("adroit", "allegro")
ACTION_MODES = {"adroit": ("absolute", "residual"), "allegro": ("twist", "joint", "relative", "residual")}


#: Observation modes (``obs_mode``): the state vector, or a Dict with point clouds.
OBS_MODES = ("state", "pointcloud", "state+pointcloud")


def observation_space_for(task: Any) -> spaces.Space:
    """The observation space of a Rust ``TaskEnv``/``BatchEnv`` (one env) for its ``obs_mode``."""
    state = spaces.Box(-np.inf, np.inf, (task.observation_size,), np.float32)
    if task.obs_mode == "state":
        return state
    d: dict[str, spaces.Space] = {}
    if task.obs_mode == "state+pointcloud":
        d["state"] = state
    d["agent_pos"] = spaces.Box(-np.inf, np.inf, (task.agent_pos_size,), np.float32)
    d["point_cloud"] = spaces.Box(-np.inf, np.inf, tuple(task.point_cloud_shape), np.float32)
    return spaces.Dict(d)


def observation_slices(hand: str = "adroit") -> dict[str, slice]:
    """Name -> slice of the state observation of ``hand`` ("adroit" or "allegro")."""
    out, start = {}, 0
    for name, size in (ALLEGRO_OBSERVATION_LAYOUT if hand == "allegro" else OBSERVATION_LAYOUT):
        out[name] = slice(start, start + size)
        start += size
    return out


def with_common_task_options(task_options: dict[str, Any] | None, tail_ease_steps: Any = 0,
                             approach_open: Any = 0.0, pregrasp_window: Any = 0,
                             arm_ik_max_step: Any = 0.0, approach_slowdown: Any = 1.0,
                             fit_root_in_range: Any = False, object_servo: Any = None,
                             grasp_palm_offset: Any = None, grasp_squeeze_at_lift: Any = False,
                             grasp_carry_offset: Any = None) -> dict[str, Any] | None:
    """``task_options`` with the options every task takes added: ``tail_ease_steps`` (checked: an
    int in [0, 30]), ``approach_open`` (checked: a number in [0, 1]), ``pregrasp_window``
    (checked: an int in [0, 80]), ``arm_ik_max_step`` (checked: a number >= 0, rad; the Rust
    builder rejects it for the Adroit hand), ``approach_slowdown`` (checked: a number in [1, 8]) and
    ``fit_root_in_range`` (checked: a bool; the Rust task rejects it for the Allegro hand) and
    ``object_servo`` (checked: None or (gain, damping) or (gain, damping, integral) of finite numbers
    >= 0, the integral gain 0 when left out; the Rust task
    takes it only for the Adroit hand with residual actions, and only the relocate env and its
    vector env have it as a keyword) and ``grasp_palm_offset`` (checked: None or three finite
    numbers in [-0.4, 0.4] m; the Rust task takes it for the Adroit hand with residual actions and
    for the UR5 + Allegro), ``grasp_carry_offset`` (checked like ``grasp_palm_offset``; the Rust task
    takes it for the UR5 + Allegro only) and
    ``grasp_squeeze_at_lift`` (checked: a bool; only the relocate env and its vector env have it
    as a keyword); a 0 (a 1 for ``approach_slowdown``, False for ``fit_root_in_range`` and
    ``grasp_squeeze_at_lift``, None for ``object_servo``, ``grasp_palm_offset`` and
    ``grasp_carry_offset``) adds nothing."""
    if isinstance(tail_ease_steps, bool) or not isinstance(tail_ease_steps, (int, np.integer)) \
            or not 0 <= int(tail_ease_steps) <= 30:
        raise ValueError(f"tail_ease_steps must be an int in [0, 30], got {tail_ease_steps!r}")
    if isinstance(approach_open, bool) or not isinstance(approach_open, (int, float, np.integer, np.floating)) \
            or not 0.0 <= float(approach_open) <= 1.0:
        raise ValueError(f"approach_open must be a number in [0, 1], got {approach_open!r}")
    if isinstance(pregrasp_window, bool) or not isinstance(pregrasp_window, (int, np.integer)) \
            or not 0 <= int(pregrasp_window) <= 80:
        raise ValueError(f"pregrasp_window must be an int in [0, 80] (0: the task's window), got {pregrasp_window!r}")
    if isinstance(arm_ik_max_step, bool) or not isinstance(arm_ik_max_step, (int, float, np.integer, np.floating)) \
            or not (np.isfinite(float(arm_ik_max_step)) and float(arm_ik_max_step) >= 0.0):
        raise ValueError(f"arm_ik_max_step must be a finite number >= 0 (rad; 0: unbounded), got {arm_ik_max_step!r}")
    if isinstance(approach_slowdown, bool) or not isinstance(approach_slowdown, (int, float, np.integer, np.floating)) \
            or not 1.0 <= float(approach_slowdown) <= 8.0:
        raise ValueError(f"approach_slowdown must be a number in [1, 8] (1: the human's pace), got {approach_slowdown!r}")
    if not isinstance(fit_root_in_range, (bool, np.bool_)):
        raise ValueError(f"fit_root_in_range must be a bool, got {fit_root_in_range!r}")
    if not isinstance(grasp_squeeze_at_lift, (bool, np.bool_)):
        raise ValueError(f"grasp_squeeze_at_lift must be a bool, got {grasp_squeeze_at_lift!r}")
    if object_servo is not None:
        pair = list(object_servo) if isinstance(object_servo, (list, tuple, np.ndarray)) else None
        if pair is None or len(pair) not in (2, 3) or any(
                isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))
                or not np.isfinite(float(v)) or float(v) < 0.0 for v in pair):
            raise ValueError("object_servo must be None or (gain, damping in s[, integral gain in 1/s]) of finite numbers "
                             f">= 0, got {object_servo!r}")
    for name, value in (("grasp_palm_offset", grasp_palm_offset), ("grasp_carry_offset", grasp_carry_offset)):
        if value is None:
            continue
        xyz = list(value) if isinstance(value, (list, tuple, np.ndarray)) else None
        if xyz is None or len(xyz) != 3 or any(
                isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))
                or not np.isfinite(float(v)) or abs(float(v)) > 0.4 for v in xyz):
            raise ValueError(f"{name} must be None or three finite numbers in [-0.4, 0.4] (m, x, y, z), got {value!r}")
    extra = {}
    if object_servo is not None:
        servo = [float(v) for v in object_servo]
        extra["object_servo"] = (servo[0], servo[1], servo[2] if len(servo) == 3 else 0.0)
    if grasp_palm_offset is not None:
        extra["grasp_palm_offset"] = [float(v) for v in grasp_palm_offset]
    if grasp_carry_offset is not None:
        extra["grasp_carry_offset"] = [float(v) for v in grasp_carry_offset]
    if int(tail_ease_steps) != 0:
        extra["tail_ease_steps"] = int(tail_ease_steps)
    if float(approach_open) != 0.0:
        extra["approach_open"] = float(approach_open)
    if int(pregrasp_window) != 0:
        extra["pregrasp_window"] = int(pregrasp_window)
    if float(arm_ik_max_step) != 0.0:
        extra["arm_ik_max_step"] = float(arm_ik_max_step)
    if float(approach_slowdown) != 1.0:
        extra["approach_slowdown"] = float(approach_slowdown)
    if fit_root_in_range:
        extra["fit_root_in_range"] = True
    if grasp_squeeze_at_lift:
        extra["grasp_squeeze_at_lift"] = True
    return {**(task_options or {}), **extra} if extra else task_options


def env_kwargs(
    object: str | None,
    trajectory: str | os.PathLike | None,
    data_dir: str | os.PathLike | None,
    mode: str,
    stage: int | None,
    action_mode: str | None,
    residual_scale: float | None,
    reward: dict[str, Any] | None,
    sim: dict[str, Any] | None,
    residual_finger_scale: float | None = None,
    grasp_squeeze: float = 0.0,
    hand_init: str = "zero",
    task: str = "relocate",
    task_options: dict[str, Any] | None = None,
    hand: str = "adroit",
) -> dict[str, Any]:
    """Keyword arguments of the Rust task, with paths resolved and defaults applied."""
    if hand not in HANDS:
        raise _vividex.UnknownNameError(f"unknown hand {hand!r}; known: {', '.join(HANDS)}")
    if action_mode is None:
        action_mode = ACTION_MODES[hand][0]
    if mode not in ("train", "test"):
        raise ValueError(f"mode must be 'train' or 'test', got {mode!r}")
    if stage is None:
        stage = 2 if mode == "test" else 0
    if stage not in (0, 1, 2):
        raise ValueError(f"stage must be 0, 1 or 2, got {stage!r}")
    data = resolve_data_dir(data_dir)
    if hand == "allegro" and data is None:
        raise FileNotFoundError(
            "hand='allegro' needs the data directory (robots/ur5_allegro/ur5_allegro.urdf and "
            "trajectories/allegro): pass data_dir or set VIVIDEX_DATA. There is no built-in copy: the UR5 "
            "of that URDF is a calibrated instance (docs/allegro.md)"
        )
    gym_xml = gymnasium_robotics_adroit_xml() if hand == "adroit" else None
    if data is None and gym_xml is None:
        raise FileNotFoundError(
            "no Adroit hand model: install gymnasium-robotics or pass data_dir / set VIVIDEX_DATA"
        )
    return dict(
        task=task,
        object=object,
        trajectory=None if trajectory is None else os.fspath(trajectory),
        data_dir=None if data is None else str(data),
        gym_adroit_xml=None if gym_xml is None else str(gym_xml),
        mode=mode,
        stage=int(stage),
        action_mode=action_mode,
        residual_scale=residual_scale,
        residual_finger_scale=residual_finger_scale,
        grasp_squeeze=float(grasp_squeeze),
        hand_init=hand_init,
        reward=reward,
        sim=sim,
        task_options=task_options,
        hand=hand,
    )


class RelocateEnv(gym.Env):
    """Relocate an object to a goal position with the 30-DoF Adroit hand (default) or the Allegro
    hand on a UR5 arm (``hand="allegro"``, see "Allegro hand" below), imitating a reference.

    ## Description
    The relocate task of ViViDex (Chen et al., "ViViDex: Learning Vision-based Dexterous Manipulation
    from Human Videos", ICRA 2025, https://zerchen.github.io/projects/vividex.html). A reference
    trajectory retargeted from a DexYCB video guides the hand: a pre-grasp stage rewards matching the
    reference hand keypoints, then a manipulation stage rewards following the object reference, whose
    tail is bent toward a random goal. Physics runs in Rust on rapier3d.

    ## Action Space
    `Box(-1, 1, (30,), float32)`. With `action_mode="absolute"` (upstream) action `i` maps linearly
    onto actuator `i`'s control range as an absolute joint position target. With
    `action_mode="residual"` the target is the current reference target plus
    `action * bound * half range` (clipped to the range), with `bound = residual_scale` (default 0.1)
    for the root and wrist and `residual_finger_scale` (default 0.75) for the fingers; zero actions
    then replay the reference.

    | Num | Actuator | Joint | Control range | Unit |
    |-----|----------|-------|---------------|------|
    | 0-2 | A_ARTx, A_ARTy, A_ARTz | forearm slides (ARTx = world -x, ARTy = world +z, ARTz = world +y) | [-0.25, 0.25], [-0.2, 0.2], [-0.3, 0.5] | m |
    | 3-5 | A_ARRx, A_ARRy, A_ARRz | forearm hinges | [-1.75, 1.75], [-1.75, 1.75], [-2.5, 2.5] | rad |
    | 6-7 | A_WRJ1, A_WRJ0 | wrist | [-0.524, 0.175], [-0.79, 0.61] | rad |
    | 8-11 | A_FFJ3..A_FFJ0 | index finger | [-0.44, 0.44], [0, 1.6] x 3 | rad |
    | 12-15 | A_MFJ3..A_MFJ0 | middle finger | same as index | rad |
    | 16-19 | A_RFJ3..A_RFJ0 | ring finger | same as index | rad |
    | 20-24 | A_LFJ4..A_LFJ0 | little finger | [0, 0.7], [-0.44, 0.44], [0, 1.6] x 3 | rad |
    | 25-29 | A_THJ4..A_THJ0 | thumb | [-1, 1], [0, 1.3], [-0.26, 0.26], [-0.52, 0.52], [-1.571, 0] | rad |

    Servos: kp 175 (root slides), 150 (root hinges), 5 (wrist), 1 (fingers); gravity compensated.

    ## Observation Space
    `Box(-inf, inf, (346,), float32)`, the upstream state vector (no normalisation):

    | Slice | Size | Observation |
    |-------|------|-------------|
    | 0:30 | 30 | hand joint positions |
    | 30:36 | 6 | object position and rotation vector relative to the episode start |
    | 36:84 | 48 | world positions of the 16 `*_point` bodies (wrist, knuckles, middles, distals) |
    | 84:87 | 3 | object centre of mass |
    | 87:151 | 64 | quaternions (wxyz) of the 16 point bodies |
    | 151:155 | 4 | object quaternion (wxyz) |
    | 155:185 | 30 | hand joint velocities |
    | 185:191 | 6 | object linear and angular velocity |
    | 191:287 | 96 | linear and angular velocities of the 16 point bodies |
    | 287:293 | 6 | object linear and angular velocity |
    | 293:314 | 21 | reference object pose (quat wxyz, position) 1, 5 and 10 steps ahead |
    | 314:317 | 3 | grasp site - object COM |
    | 317:332 | 15 | 5 fingertip sites (thumb, index, middle, ring, little) - object COM |
    | 332:335 | 3 | grasp site - goal |
    | 335:338 | 3 | object COM - goal |
    | 338:346 | 8 | sin and cos of (1, 4, 6, 8) x reference phase (0 during pre-grasp) |

    `OBSERVATION_LAYOUT` and `observation_slices()` give the same table programmatically.

    ## Rewards
    Pre-grasp steps: `10 exp(-10 e)`, `e` = mean distance of palm and 5 fingertips to the reference.
    Manipulation steps (0 when no hand geom touches the object, `gate_on_contact`):

    | Term (info key) | Value |
    |-----------------|-------|
    | `reward_contact` | 0.5 x number of distal finger links touching the object (lambda3) |
    | `reward_object` | 10 exp(-50 (pos error + 0.1 angle error / pi)) (lambda2, alpha1, alpha2) |
    | `reward_lift` | 2.5 when object and reference are both 2 cm above their start and the object is off the table |
    | `reward_hand` | 4 exp(-10 mean fingertip error), only while the object error is < 1 cm (`gate_hand_term`) |
    | `reward_pregrasp` | the pre-grasp reward above |

    The terms sum to the reward. `reward={...}` overrides: `gate_on_contact`, `gate_hand_term`,
    `use_pregrasp_hand_reward`, `use_manipulation_hand_reward` (the paper's Table I ablations),
    weights `hand_weight`, `object_weight`, `contact_weight`, `lift_bonus`, `pregrasp_scale`, the
    object term's exponent `object_err_scale` (1/m, default 50 = alpha1; ours: a smaller one gives
    the term a gradient at 5-10 cm, docs/results.md "Session 25"), and
    `pregrasp_success_err`, the radius (m) of the pre-grasp check (default 0.05, [MJ]
    hand_finger_err_thresh; ours: with `approach_open` the opened fingertips sit further from the
    reference's, docs/allegro.md "Session 13"). `qvel_penalty` w adds `reward_penalty` =
    -w sum clip(qvel, -1, 1)^2 over the robot joints every step (default 0; the SAPIEN variant's
    0.01), and `hold_qvel_penalty` adds a further weight in the hold phase only (after imitation
    success; ours, default 0; docs/results.md "Session 15"). `hold_object_speed_penalty` w adds
    -w |v_object|^2 (m/s) to `reward_penalty` in the hold phase only (ours, default 0;
    docs/results.md "Session 17"). `hold_approach_penalty` w adds -w |v_object - (goal -
    x_object) / tau|^2 there: a goal approach at a speed proportional to the distance, which
    stops at the goal instead of overshooting it (ours, default 0; docs/results.md "Session 19");
    `hold_approach_time` sets tau (s, default 0.1 = 4 control steps; docs/results.md "Session 21").
    `imitation_success_err` (m, default 0.05, [MJ]) is the object error at the reference's last
    frame within which the imitation succeeds (the hold phase follows; in train mode a failure ends
    the episode); ours: the object servo's replay trails the reference's 2 cm steps to the goal by
    10-16 cm there and reaches the goal in the hold phase, 0.2 lets a train episode get there
    (docs/results.md "Session 26").
    `pregrasp_contact_terminates` (default true, [MJ]; false in the SAPIEN variant) ends a
    train-mode episode on any hand-object contact in the pre-grasp; ours: off with
    `approach_slowdown`, whose slowed approach touches the object in its last steps
    (docs/results.md "Session 25").

    ## Starting State
    Hand at qpos = 0 (forearm at (0, -0.7, 0.2)); object at the reference's first manipulation pose
    after augmentation. Object pose errors compare the body origin with the reference origin
    (upstream compared the COM with the origin, a bias of up to 4 mm).

    ## Randomizations (per reset, seeded)
    Stage 0: object at x = -0.0625, y = 0; stage 1: plus yaw U(-pi/12, pi/12); stage 2: plus
    y U(-0.0375, 0.0375). Goal: x U(-0.3, 0.1), y U(-0.15, 0.15), z U(0.15, 0.25). The reference is
    rotated and translated with the object (hand keypoints and root joints consistently), truncated
    where it lifted 10 cm, then extended by 2 cm waypoints to the goal.

    ## Success Conditions
    Final object-goal distance below 10 / 5 / 3 cm (SR10 / SR5 / SR3), reported in
    `info["episode_metrics"]` at the end of an episode with E_o, E_h, SR_o, SR_h (spec section 7).

    ## Episode End
    `mode="train"`: terminated on hand-object contact (unless `pregrasp_contact_terminates` is
    off) or failure during pre-grasp, object error
    >= 25 cm or imitation failure during manipulation, lost contact after imitation success;
    truncated after 60 steps. `mode="test"`: only truncation after 60 steps.

    ## Arguments
    | Argument | Default | Meaning |
    |----------|---------|---------|
    | `object` | from the trajectory | YCB id (`006_mustard_bottle`) or short name (`mustard_bottle`) |
    | `trajectory` | first Protocol #1 sequence of the object | npz path, or a sequence name in `<data_dir>/trajectories/ycb` |
    | `data_dir` | `$VIVIDEX_DATA`, else built-in | a directory in the object_sim layout |
    | `mode` | `"train"` | `"train"` (early termination) or `"test"` (fixed length) |
    | `stage` | 0 in train, 2 in test | augmentation stage |
    | `action_mode` | `"absolute"` (Allegro: `"twist"`) | `"absolute"` (upstream) or `"residual"`; Allegro: `"twist"`, `"joint"`, `"relative"` (= `"residual"`), see below |
    | `residual_scale` | 0.1 | bound of root and wrist residuals, fraction of each half range |
    | `residual_finger_scale` | 0.75 | bound of finger residuals, fraction of each half range |
    | `hand_init` | `"zero"` | where the hand starts: `"zero"` (all joints 0, upstream) or `"reference"` (the first frame of the episode's pre-grasp window, ours: the root servos then follow the reference instead of jumping to it) |
    | `grasp_squeeze` | 0.0 | rad added to the reference's finger targets (`*J2`, `THJ3`, `-THJ0`) from the end of the pre-grasp on: the retargeted reference barely presses on the object (docs/physics.md) |
    | `approach_open` | 0.0 | blend b in [0, 1] of the reference's finger targets towards the open hand until 3 steps after the pre-grasp, in the reference servo targets: the base of the `relative` / `residual` actions and what `reference_actions()` replays (target = (1 - b) q_ref + b q_open; rewards still use the reference). 0 = upstream. Ours: the retargeted fingers close before the palm arrives and push the object away; 0.35 lets the zero-residual replay lift the tomato soup can (docs/allegro.md) |
    | `pregrasp_window` | 0 | steps of the pre-grasp window: the episode starts at the reference frame `pregrasp_step - pregrasp_window + 1` (0 = the task's window: Adroit [MJ] from the first frame with ARTz > 0, Allegro [SP] the last 15 frames). Ours: two Allegro Protocol #2 references turn the palm 30-50 deg per 50 ms step early in the approach, which the arm (pi rad/s) cannot follow; a window of 7 starts after that (docs/allegro.md) |
    | `arm_ik_max_step` | 0.0 | UR5 + Allegro: the largest change (rad) of an arm joint from one reference frame to the next in the per-reset IK of the palm poses (0 = unbounded: each frame solved exactly). Ours: near the wrist singularity (wrist 2 near pi) the exact IK swings wrist 1 and wrist 3 up to 2.5 rad in one frame for an 11-13 deg palm turn; pi x 0.05 = 0.157 (the arm's speed bound over one step) keeps the joints continuous and leaves a palm error there instead (docs/allegro.md, "Session 13") |
    | `approach_slowdown` | 1.0 | factor k in [1, 8] by which the pre-grasp window is slowed: its n frames (joint targets and hand points) are resampled by linear interpolation to round((n - 1) k) + 1 steps, the grasp frame kept (1 = the human's pace). Ours: the Allegro mug `-143304` reference moves the palm 5-6 cm per 50 ms step in its approach, faster than the arm follows, and the lagging hand knocks the mug (docs/allegro.md, "Session 14") |
    | `fit_root_in_range` | False | Adroit: re-solve the six root joints (slides and hinges, within their limits) of every reference frame whose root slides leave their range, so that the palm and fingertips stay where the unclipped frame puts them; the fingers and the reference hand points are kept. False = upstream (the servos clip the slides). Ours: far goals take the moved reference 10-20 cm past the slides' range, where the committed policies reach SR3 0.02 (docs/results.md, "Session 22"). `episode_reference()` reports `root_fit_frames` and `root_fit_error` |
    | `object_servo` | None | (gain, damping in s[, integral gain in 1/s]): with `action_mode="residual"`, from the end of the pre-grasp on, while the object's centre of mass is 1 cm or more above its start, the root slides' targets move the palm by gain x (reference object position one step ahead - object position) - damping x object velocity (each slide's share within its residual bound), plus integral gain x the error summed over the control steps since it began acting (the integral's share also held within the bound: no wind-up; 0 or left out = off). None = upstream. Ours: the slide servos swing and sag with a held object once the reference stops, which leaves it 5-10 cm from the goal; (4, 0.36) makes the zero-residual replay of the can and the clamp end within 3 cm (docs/results.md, "Session 26"); the proportional servo leaves a held object sagging (the sugar box's replay 1.4-1.8 cm below the goal), which the integral gain 4 brings to 0.1-0.3 cm in three of four lifted episodes; it does not help the mustard bottle ("Session 30"). Not part of `reference_actions()` |
    | `grasp_palm_offset` | None | (dx, dy, dz) in m, world frame: with `action_mode="residual"`, from the end of the pre-grasp on, the root slides' reference targets (the base of the residual actions and of `reference_actions()`) move the palm by this much; the rewards still compare with the reference itself. None = upstream. Ours: the human's grasp, replayed, slides off the mug, and pressing the palm further along +y and higher holds it; `vividex grasp-search` finds one per sequence from zero-residual replays (docs/results.md, "Session 28"). With `hand="allegro"` (any arm action mode) it moves the palm pose the per-reset arm IK solves instead, in the episode's frame (turned with the object's random yaw), ramped in linearly over the pre-grasp window and whole over the manipulation frames: the human holds the mug `-143304` by its handle and the pinch throws it; the palm 8 cm along -x and 10 cm along +y, on the body, lifts it (docs/allegro.md, "Session 34") |
    | `grasp_carry_offset` | None | (dx, dy, dz) in m, UR5 + Allegro only, in the episode's frame like `grasp_palm_offset`: the palm offset the carry ends with. From the reference's lift frame (its object 1 cm above the first manipulation frame's) the arm IK's palm offset goes linearly from `grasp_palm_offset` (0 when unset) to this over half of the frames left, then holds it; the held object moves with the palm. None = `grasp_palm_offset` all through. Ours: the mug `-143304`'s body grasp pushes the mug before it rises, and its lifted replays end 8 cm along -x and 4 cm along +y of the goal (docs/allegro.md, "Session 35") |
    | `grasp_squeeze_at_lift` | False | start `grasp_squeeze` at the reference's lift frame (the first manipulation frame whose reference object is 1 cm above the first one's, the grasp frame of `grasp_check.scripted_grasp`) instead of at the end of the pre-grasp. False = upstream's timing. Ours: squeezed from the end of the pre-grasp, the fingers close while the palm is still on its way and knock the mustard bottle over; the scripted grasp holds it with the squeeze from halfway to the lift frame on (docs/results.md, "Session 30") |
    | `tail_ease_steps` | 0 | frames over which the reference tail slows to rest at the goal (0 = upstream: 2 cm per step up to the goal, then a dead stop, which the kp 175 root servos overshoot by 5-8 cm; docs/results.md) |
    | `reward` | upstream | dict of reward options (see Rewards) |
    | `sim` | upstream | dict: `timestep` (0.0025), `substeps` (10), `solver_iterations`, `contact_frequency`, `contact_damping_ratio`, `allowed_linear_error`, `coulomb_friction`, `pgs_iterations`, `drive_velocity_targets`, `servo_force_limits` (the Allegro drives' force limits, arm 500 / fingers 10 Nm; off by default, needs about 20 `solver_iterations`, docs/allegro.md), `arm_collisions` (UR5 arm hulls: `"objects"` (default: they collide with the object, not the table), `"all"` (the table too), `"off"`; docs/allegro.md "Arm colliders") |
    | `obs_mode` | `"state"` | `"state"` (the table above), `"pointcloud"` or `"state+pointcloud"` (Dict observations, see Point-cloud observations) |
    | `point_cloud` | upstream | dict of point-cloud options (see Point-cloud observations) |
    | `render_mode` | `None` | `None` or `"rgb_array"`: `render()` returns an (H, W, 3) uint8 image |
    | `render_camera` | a view from the far side of the table | `"front"`, `"left"`, `"right"` (the upstream cameras) or a dict `{"pos", "quat" or "target", "fovy"}` |
    | `render_size` | `(480, 480)` | (width, height) of rendered images |
    | `hand` | `"adroit"` | `"adroit"` (the MuJoCo version's hand, everything above) or `"allegro"` (the SAPIEN version's UR5 + Allegro, see below; needs `data_dir`) |

    ## Point-cloud observations
    With `obs_mode="pointcloud"` the observation is `Dict(agent_pos=Box((60,)), point_cloud=Box((N, C)))`
    (float32); `"state+pointcloud"` adds `state` (the 346-D vector). Rendered in Rust from depth cameras
    (docs/pointcloud.md):

    | Key | Shape | Content |
    |-----|-------|---------|
    | `agent_pos` | (60,) | robot proprioception only: 30 joint positions, then 30 joint velocities (no object state) |
    | `point_cloud` | (N, C) | fused depth points of the object and the hand; no table (z > 1.2 mm), never the goal marker |
    | `state` | (346,) | the state vector (`"state+pointcloud"` only) |

    Point channels by `point_cloud["frame"]`: `"world"` C = 3 (p), `"target"` C = 6 (p, p - goal),
    `"hand"` C = 21 (p, then p in the palm and the five fingertip frames), `"all"` C = 24 (p, p - goal,
    the six hand frames). When fewer than N points are visible the real points come first and the rest
    are (1, 1, 1) in the world frame (upstream's padding), transformed like any point.

    | `point_cloud` key | Default | Meaning |
    |-------------------|---------|---------|
    | `num_points` | 2048 | N (upstream BC: 2048; DP3: 512) |
    | `sampling` | `"uniform"` | `"uniform"` (random without replacement, upstream) or `"fps"` (farthest point) |
    | `frame` | `"world"` | `"world"`, `"target"`, `"hand"` or `"all"` |
    | `cameras` | `["front", "left", "right"]` (Allegro: `["sapien_front"]`) | camera names (`front`, `left`, `right`, `sapien_front`) or dicts `{"name", "pos", "quat" (wxyz) or "target", "fovy", "resolution"}` |
    | `resolution` | 256 (Allegro: (640, 360)) | int or (width, height) for every camera |
    | `fovy` | 45 (Allegro: 42.5) | vertical field of view (degrees) for every camera |
    | `depth_noise` | 0.0 | std (m) of Gaussian noise on each depth pixel |
    | `crop_z_min` | 0.0012 (Allegro: 0.005) | points at or below this height (m) are dropped (the table) |
    | `crop_box` | None (Allegro: ((0, -0.5, 0.005), (1.125, 0.5, 1.0))) | ((xmin, ymin, zmin), (xmax, ymax, zmax)) world box points must lie in |
    | `hand_geometry` | `"visual"` | `"visual"` (upstream's visual meshes) or `"collision"` (the physics shapes) |
    | `hand_mesh_cell` | 0.0 | vertex-clustering cell (m) applied to the hand meshes before decimation (0: none) |
    | `mesh_error` | 0.0005 | surface deviation (m) within which the object and hand meshes are decimated for depth (0: exact meshes) |
    | `parallel_cameras` | False | render the cameras on rayon threads (helps a single env on an idle machine) |

    Sampling and depth noise are seeded by `reset(seed=...)`.

    Without data, the built-in stand-in objects (mustard bottle, tomato soup can, sugar box, large
    clamp, mug, banana) and a built-in scripted reference are used, and the hand is
    gymnasium-robotics' Adroit with the upstream differences applied.

    ## Allegro hand (`hand="allegro"`)
    The robot and scene of ViViDex's SAPIEN version ([SP], spec sections 2, 3, 6; docs/allegro.md):
    UR5 (6 joints) + Allegro (16 joints) from `<data_dir>/robots/ur5_allegro/ur5_allegro.urdf`,
    base at (0.765, -0.09, 0), 5 ms x 10 substeps (20 Hz control), table 1.125 x 1.08 m centred at
    (0.5625, 0), object density 1000 and friction 1.5. The reference is
    `<data_dir>/trajectories/allegro/<sequence>.npz` (same sequence names as `trajectories/ycb`;
    npz paths work too); its palm poses are augmented with the object and turned into arm joints
    by IK at every reset. `ViViDex-Pour-v0` / `ViViDex-PlaceInside-v0` take `hand="allegro"` too
    (their docstrings: the [SP] references `pour.npz` / `place.npz`, the containers moved onto the
    SAPIEN table). `render()` draws the SAPIEN table, the object and the hand's primitive shapes,
    not the arm (default view: the point-cloud camera's pose, below).

    Point clouds (`obs_mode="pointcloud"` / `"state+pointcloud"`): the same keys with the SAPIEN
    scene's defaults (docs/pointcloud.md): one camera `"sapien_front"` ([SP] 640 x 360, fovy 42.5
    deg; pose ours: at (-0.35, 0.3, 0.8) looking at (0.4, 0.15, 0.1), over the table from its
    x = 0 edge), [SP]'s crop box x (0, 1.125), y (-0.5, 0.5), z (0.005, 1.0) (`crop_z_min` 0.005);
    camera dicts default to 640 x 360 and 42.5 deg. The hand is drawn from its collision shapes
    (the URDF's visual meshes are not loaded), the arm not at all. `agent_pos` is 44-D (22 joint
    positions, 22 velocities); `"hand"` features use the palm and the 4 fingertip frames (C = 18,
    `"all"` C = 21).

    Actions, `Box(-1, 1, (22,), float32)`, by `action_mode`:

    | `action_mode` | 0-5 (arm) | 6-21 (Allegro joints 00..15) |
    |---------------|-----------|------------------------------|
    | `"twist"` (default, upstream [SP]) | palm twist (vx, vy, vz, wx, wy, wz) in the world x 1 m/s, 1 rad/s -> damped least squares (lambda 0.05) on the palm Jacobian, joint speeds clipped to pi rad/s, integrated over 50 ms from the previous targets | absolute targets, linear over the joint limits |
    | `"joint"` | joint velocity a x pi rad/s integrated over 50 ms from the previous targets | absolute targets, linear over the joint limits |
    | `"relative"` (alias `"residual"`) | reference joints + a x `residual_scale` rad (default 0.1) | reference + a x `residual_finger_scale` (default 0.25) x half range |

    Zero `"relative"` actions replay the reference (its arm joints by IK). PD drives: arm 2e5
    Nm/rad with 4e4 Nms/rad damping, fingers 200 / 60 (spec section 3); the arm lags a moving target
    by damping / stiffness = 0.2 s (4 control steps).

    Observation, `Box(-inf, inf, (392,), float32)` (upstream [SP]: 393; its layout is not in the
    spec), the Adroit vector's layout with the arm robot's bodies (`ALLEGRO_OBSERVATION_LAYOUT`,
    `observation_slices("allegro")`):

    | Slice | Size | Observation |
    |-------|------|-------------|
    | 0:22 | 22 | robot joint positions (6 UR5, 16 Allegro) |
    | 22:28 | 6 | object position and rotation vector relative to the episode start |
    | 28:91 | 63 | world positions of 21 hand bodies: palm, links 00..15, tips of thumb, index, middle, ring |
    | 91:94 | 3 | object centre of mass |
    | 94:178 | 84 | quaternions (wxyz) of the 21 bodies |
    | 178:182 | 4 | object quaternion (wxyz) |
    | 182:204 | 22 | robot joint velocities |
    | 204:210 | 6 | object linear and angular velocity |
    | 210:336 | 126 | linear and angular velocities of the 21 bodies |
    | 336:342 | 6 | object linear and angular velocity |
    | 342:363 | 21 | reference object pose (quat wxyz, position) 1, 5 and 10 steps ahead |
    | 363:366 | 3 | palm origin - object COM |
    | 366:378 | 12 | 4 fingertips (thumb, index, middle, ring) - object COM |
    | 378:381 | 3 | palm origin - goal |
    | 381:384 | 3 | object COM - goal |
    | 384:392 | 8 | sin and cos of (1, 4, 6, 8) x reference phase |

    Start, randomisation, goal ([SP] spec section 6): the arm at the upstream UR5 pose (89, -116,
    147, -31, 89, 90) deg, fingers at 0 (`hand_init="zero"`) or the pre-grasp window's first frame
    (`"reference"`); object at (0.35, 0.35) at stage 0, x and y U(0.3, 0.4) from stage 1, yaw
    U(-15, 15) deg from stage 2; goal at (x0, y0, 0.2), where the references' own tails end.

    Rewards: the shared reward above with palm + 4 fingertips as the tracked points, and the
    contact term over the [SP] contact groups (thumb, index, middle, ring: each finger's links and
    tip; palm), at most 2.5. The pre-grasp window is the last 15 frames up to `pregrasp_step`
    (fewer when the reference has fewer). `reward={"variant": "sapien"}` selects the SAPIEN
    reward (spec section 2): pre-grasp error over the 4 fingertips, hand term not gated, plus
    `reward_penalty` = -1e3 e^2 - 0.01 sum clip(qvel, -1, 1)^2 (e: distance between the palm the
    drive targets ask for and the measured palm), every term / 10; train-mode termination on
    pre-grasp failure (error >= 5 cm at its last step), object error >= 15 cm, or lost contact
    after the pre-grasp. Other `reward` keys override the variant's values. Info adds
    `tracking_error` (e) and `reward_penalty` (0 with the shared reward).

    Without `data_dir` (or `VIVIDEX_DATA`) `hand="allegro"` raises `FileNotFoundError`: the UR5 of
    the URDF is a calibrated instance and there is no built-in copy.

    ## Version History
    * v0: initial release; `hand="allegro"` added.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 40}
    #: The Rust task this env runs (subclasses: ``"pour"``, ``"place_inside"``).
    TASK = "relocate"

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
        object_servo: tuple[float, ...] | None = None,
        grasp_palm_offset: tuple[float, float, float] | None = None,
        grasp_squeeze_at_lift: bool = False,
        grasp_carry_offset: tuple[float, float, float] | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {obs_mode!r}")
        self.render_mode = render_mode
        self._render = {"camera": render_camera, "width": int(render_size[0]), "height": int(render_size[1])}
        self._kwargs = env_kwargs(object, trajectory, data_dir, mode, stage, action_mode, residual_scale, reward, sim,
                                  residual_finger_scale, grasp_squeeze, hand_init, task=self.TASK,
                                  task_options=with_common_task_options(getattr(self, "_task_options", None),
                                                                        tail_ease_steps, approach_open,
                                                                        pregrasp_window, arm_ik_max_step,
                                                                        approach_slowdown, fit_root_in_range,
                                                                        object_servo, grasp_palm_offset,
                                                                        grasp_squeeze_at_lift, grasp_carry_offset),
                                  hand=hand)
        self._vision = {"obs_mode": obs_mode, "point_cloud": point_cloud}
        self._task = _vividex.TaskEnv(**self._kwargs, seed=0, **self._vision)
        n_act = self._task.action_size
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), np.float32)
        self.observation_space = observation_space_for(self._task)
        self.horizon = self._task.horizon
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self._task.control_dt))}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options and "stage" in options:
            self._task.set_stage(int(options["stage"]))
        # The Rust task has its own seeded generator; gymnasium's np_random seeds it on demand.
        task_seed = seed if seed is not None else None
        obs, info = self._task.reset(task_seed)
        return obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf at indices {np.flatnonzero(~np.isfinite(a)).tolist()}")
        obs, reward, terminated, truncated, info = self._task.step(a)
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self):
        """An (H, W, 3) uint8 RGB image of the current state (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        r = self._render
        return self._task.render_rgb(r["width"], r["height"], r["camera"])

    def render_rgb(self, width: int = 480, height: int = 480, camera: str | dict[str, Any] | None = None,
                   show_marker: bool = True) -> np.ndarray:
        """An RGB image from any camera, whatever the render mode."""
        return self._task.render_rgb(width, height, camera, show_marker)

    def point_cloud_sources(self) -> np.ndarray:
        """Source of each row of the last ``point_cloud``: 0 object, 1 hand, 255 padding."""
        return self._task.point_cloud_sources()

    def fused_point_cloud(self) -> tuple[np.ndarray, np.ndarray]:
        """All fused, cropped world points of the current state before sampling, and their sources."""
        return self._task.fused_point_cloud()

    def reference_actions(self) -> np.ndarray:
        """Actions (horizon, 30 Adroit / 22 Allegro) that replay this episode's augmented reference in the current action mode."""
        return self._task.reference_actions()

    def applied_action(self) -> np.ndarray:
        """The last step's action as this env without ``object_servo`` would need it to set the same
        servo targets: the servo's shares folded into the root slides' residuals (unclipped: up to 2
        in size), the rest clipped to [-1, 1]; without the servo, the action as given. Empty before
        the first step. ``vividex collect --fold-servo`` records it."""
        return self._task.applied_action()

    def episode_reference(self) -> dict[str, Any]:
        """The episode's augmented manipulation reference (object poses, qpos) and goal."""
        return self._task.episode_reference()

    def set_stage(self, stage: int) -> None:
        """Augmentation stage for the next resets (curriculum)."""
        self._task.set_stage(stage)

    @property
    def stage(self) -> int:
        return self._task.stage

    @property
    def hand(self) -> str:
        """The robot: ``"adroit"`` or ``"allegro"``."""
        return self._kwargs["hand"]

    @property
    def object_id(self) -> str:
        return self._task.object_id

    @property
    def reference_source(self) -> str:
        return self._task.reference_source

    def metrics(self) -> dict[str, float]:
        """Episode metrics so far (SR10, SR5, SR3, E_o, E_h, SR_o, SR_h, max_lift, ...)."""
        return self._task.metrics()

    def __getstate__(self):
        return {"kwargs": self._kwargs, "vision": self._vision, "render_mode": self.render_mode, "render": self._render}

    def __setstate__(self, state):
        k = dict(state["kwargs"])
        self.__init__(
            object=k["object"], trajectory=k["trajectory"], data_dir=k["data_dir"], mode=k["mode"],
            stage=k["stage"], action_mode=k["action_mode"], residual_scale=k["residual_scale"],
            residual_finger_scale=k["residual_finger_scale"], grasp_squeeze=k["grasp_squeeze"],
            reward=k["reward"], sim=k["sim"], hand_init=k.get("hand_init", "zero"), hand=k.get("hand", "adroit"),
            tail_ease_steps=(k.get("task_options") or {}).get("tail_ease_steps", 0),
            approach_open=(k.get("task_options") or {}).get("approach_open", 0.0),
            pregrasp_window=(k.get("task_options") or {}).get("pregrasp_window", 0),
            arm_ik_max_step=(k.get("task_options") or {}).get("arm_ik_max_step", 0.0),
            approach_slowdown=(k.get("task_options") or {}).get("approach_slowdown", 1.0),
            fit_root_in_range=(k.get("task_options") or {}).get("fit_root_in_range", False),
            object_servo=(k.get("task_options") or {}).get("object_servo"),
            grasp_palm_offset=(k.get("task_options") or {}).get("grasp_palm_offset"),
            grasp_squeeze_at_lift=(k.get("task_options") or {}).get("grasp_squeeze_at_lift", False),
            grasp_carry_offset=(k.get("task_options") or {}).get("grasp_carry_offset"),
            render_mode=state.get("render_mode"),
            render_camera=state.get("render", {}).get("camera"),
            render_size=(state.get("render", {}).get("width", 480), state.get("render", {}).get("height", 480)),
            **state.get("vision", {}),
        )
