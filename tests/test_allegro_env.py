"""``ViViDex-Relocate-v0(hand="allegro")``: the UR5 + Allegro in the SAPIEN scene ([SP]), on the real data.

Spaces and gymnasium's checker, determinism, the reference replay (what the zero-residual replay
does, and the open-hand replay that lifts), the two rewards, the vector env, a tiny PPO
run through ``train()``, and the errors. Then ``ViViDex-Pour-v0`` / ``ViViDex-PlaceInside-v0``
with ``hand="allegro"`` (issue 9): spaces, checker, determinism, the scripted controller that
follows the reference (``grasp_check.follow_reference_allegro``: the mug poured into the tank,
the banana carried over the big mug), and their errors.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import vividex_envs  # noqa: F401  (registers the envs)
from vividex_envs import UnknownNameError, _vividex
from vividex_envs.envs.relocate import ALLEGRO_OBSERVATION_LAYOUT, observation_slices

ENV_ID = "ViViDex-Relocate-v0"


def allegro(data_dir, **kw):
    return gym.make(ENV_ID, hand="allegro", data_dir=data_dir, **kw)


def test_spaces_layout_and_check_env(data_dir):
    from gymnasium.utils.env_checker import check_env

    env = allegro(data_dir)
    assert env.observation_space.shape == (392,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (22,)
    assert env.unwrapped.hand == "allegro" and env.unwrapped._kwargs["action_mode"] == "twist"
    assert env.metadata["render_fps"] == 20  # [SP] 5 ms x 10
    assert sum(n for _, n in ALLEGRO_OBSERVATION_LAYOUT) == 392
    s = observation_slices("allegro")
    assert s["phase_cos"] == slice(388, 392)
    obs, _ = env.reset(seed=0)
    # Starts at the upstream UR5 pose (spec section 3), fingers at 0 clipped into their limits.
    np.testing.assert_allclose(obs[s["robot_qpos"]][:6], np.deg2rad([89, -116, 147, -31, 89, 90]), atol=1e-6)
    np.testing.assert_allclose(obs[s["object_qpos"]], 0.0, atol=1e-6)
    check_env(env.unwrapped, skip_render_check=True)


def seeded_rollout(env_id, data_dir, seed, steps):
    """Observations of a stage 2 test episode (SAPIEN reward) under fixed random actions."""
    env = gym.make(env_id, hand="allegro", data_dir=data_dir, stage=2, mode="test", reward={"variant": "sapien"})
    obs = [env.reset(seed=seed)[0]]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs.append(env.step(rng.uniform(-0.5, 0.5, 22).astype(np.float32))[0])
    return np.stack(obs)


def test_same_seed_same_episode(data_dir):
    def run(seed):
        return seeded_rollout(ENV_ID, data_dir, seed, 20)

    a, b = run(5), run(5)
    assert np.array_equal(a.view(np.uint32), b.view(np.uint32))
    # Stage 2 moves and turns the object with the seed.
    assert not np.array_equal(a[0], run(6)[0])


def replay(data_dir, obj, lookahead=None):
    """Relative actions around the reference (bounds 1 rad / the full finger half range).

    ``lookahead=None``: zero actions, i.e. the reference itself. ``lookahead=k``: the arm targets
    the reference k steps ahead (0: the reference itself; the arm drives get the reference's
    joint velocities as velocity targets, so they follow without the damping / stiffness = 0.2 s
    lag they had without), the fingers stay open until 3 steps after the pre-grasp, then follow
    the reference grasp (as grasp_check.scripted_grasp_allegro: the retargeted fingers
    interpenetrate the object).
    """
    env = allegro(data_dir, object=obj, mode="test", stage=0, action_mode="relative", residual_scale=1.0,
                  residual_finger_scale=1.0, hand_init="reference").unwrapped
    env.reset(seed=0)
    ref = env.episode_reference()
    pre, man = ref["pre_qpos"], ref["qpos"]
    p, n = len(pre), len(man)
    lo, hi = np.asarray(_vividex.Simulator(data_dir=str(data_dir), hand="allegro").joint_ranges).T
    at = lambda t: pre[t] if t < p else man[min(t - p + 1, n - 1)]  # noqa: E731  (the task's reference_qpos)
    infos = []
    for t in range(env.horizon):
        a = np.zeros(22)
        if lookahead is not None:
            r, target = at(t), at(t + lookahead).copy()
            target[6:] = np.clip(0.0, lo[6:], hi[6:]) if t < p + 3 else r[6:]
            a[:6] = target[:6] - r[:6]
            a[6:] = (target[6:] - r[6:]) / (0.5 * (hi[6:] - lo[6:]))
        infos.append(env.step(np.clip(a, -1, 1))[4])
    return env.metrics(), infos, p


@pytest.mark.parametrize("obj", ["mustard_bottle", "tomato_soup_can"])
def test_open_hand_replay_lifts_to_the_goal(data_dir, obj):
    m, infos, p = replay(data_dir, obj, lookahead=0)
    # Measured: lift 10.8 / 12.3 cm, E_o 0.7 / 1.4 cm (with the 0.2 s drive lag of the drives
    # without velocity targets, this needed a 4-step look-ahead and gave 0.9 / 1.9 cm).
    assert m["max_lift"] > 0.08, m
    assert m["SR10"] == 1.0 and m["E_o"] < 0.03, m
    assert infos[-1]["fingertip_contact"][:4].all()  # thumb, index, middle, ring
    assert not any(i["robot_object_contact"] for i in infos[:p])  # no touch in the pre-grasp


@pytest.mark.parametrize("obj", ["mustard_bottle", "tomato_soup_can"])
def test_zero_residual_replay_follows_the_reference_but_pushes_the_object(data_dir, obj):
    """The reference replayed as it is does not lift: the retargeted fingers interpenetrate the
    object, so closing them with the palm pushes it away (measured: the mustard 4.8 cm, the can
    11.5 cm, both out of the hand at the end)."""
    m, infos, _ = replay(data_dir, obj, lookahead=None)
    assert m["E_h"] < 0.015, m  # the fingertips follow the reference: 0.9 / 0.4 cm on average
    assert m["max_lift"] < 0.03 and m["SR10"] == 0.0, m  # lift 2.4 / 0.0 cm
    moved = np.linalg.norm(infos[-1]["object_pos"][:2] - infos[0]["object_pos"][:2])
    assert moved > 0.03 and not infos[-1]["fingertip_contact"].any()


@pytest.mark.parametrize("obj", ["tomato_soup_can", "mustard_bottle"])
def test_approach_open_zero_residual_replay_lifts_in_train_mode(data_dir, obj):
    """``approach_open=0.35`` opens the relative actions' finger base during the approach, so the
    zero action stays within the 5 cm pre-grasp check (train mode goes on) and then grasps.
    Measured (stage 0, seed 0): the can / mustard run all 60 steps, lift 13.0 / 10.9 cm, E_o 2.0 /
    2.0 cm; without it the episodes end at step 17 / 20 with no lift."""
    kw = dict(object=obj, mode="train", stage=0, action_mode="relative", residual_scale=0.3, residual_finger_scale=0.75,
              hand_init="reference", tail_ease_steps=8, sim={"timestep": 0.005, "substeps": 10},
              reward={"variant": "sapien", "use_pregrasp_hand_reward": False})
    for b, steps_min in ((0.35, 60), (0.0, 0)):
        env = allegro(data_dir, approach_open=b, **kw)
        env.reset(seed=0)
        for t in range(60):
            _, _, terminated, truncated, info = env.step(np.zeros(22))
            if terminated or truncated:
                break
        m = env.unwrapped.metrics()
        if b:
            assert t + 1 == 60 and info["pregrasp_success"], (t, info)
            assert m["max_lift"] > 0.08 and m["SR10"] == 1.0 and m["E_o"] < 0.03, m
        else:
            assert t + 1 < 30 and m["max_lift"] < 0.03, (t, m)


@pytest.mark.parametrize("hand", ["allegro", "adroit"])
def test_approach_open_shifts_only_the_approach_fingers(data_dir, hand):
    """``approach_open`` moves the reference servo targets (what the relative actions add to and
    what ``reference_actions()`` replays) on the finger joints only, and only until 3 steps after
    the pre-grasp: the absolute replay actions with and without it differ nowhere else."""
    kw = dict(mode="test", stage=0, hand=hand, data_dir=data_dir, object="mustard_bottle",
              action_mode="joint" if hand == "allegro" else "absolute")
    env = gym.make(ENV_ID, approach_open=0.5, **kw).unwrapped
    env.reset(seed=0)
    p = len(env.episode_reference()["pre_qpos"])
    base = gym.make(ENV_ID, **kw).unwrapped
    base.reset(seed=0)
    d = env.reference_actions() - base.reference_actions()
    first = 6 if hand == "allegro" else 8  # after the arm / the wrist
    np.testing.assert_allclose(d[:, :first], 0.0, atol=1e-9)
    np.testing.assert_allclose(d[p + 3:], 0.0, atol=1e-9)
    assert np.abs(d[: p + 3, first:]).max() > 0.05
    # Relative actions are zero on their own (opened) base.
    rel = gym.make(ENV_ID, approach_open=0.5, **{**kw, "action_mode": "relative" if hand == "allegro" else "residual"})
    rel.reset(seed=0)
    np.testing.assert_allclose(rel.unwrapped.reference_actions(), 0.0, atol=1e-9)


FAST_APPROACH_MUG = "ycb-025_mug-20200820-subject-03-20200820_143304"


def test_pregrasp_window_starts_the_episode_after_an_approach_the_arm_cannot_follow(data_dir):
    """``pregrasp_window=7`` makes the pre-grasp window the last 7 frames up to ``pregrasp_step``:
    the episode starts there and the manipulation part is unchanged. On the mug sequence whose
    human palm turns 32-42 deg per 50 ms step early in the approach (the arm's joint speed bound
    is pi rad/s, 9 deg per step), the zero-residual replay's palm then reaches the pre-grasp pose.
    Measured (stage 2, seed 0): the full 13-frame window ends far away (pre-grasp check
    failed, 28 cm); 7 frames end 1.5 cm away."""
    kw = dict(trajectory=FAST_APPROACH_MUG, mode="test", stage=2, action_mode="relative", residual_scale=0.3,
              residual_finger_scale=0.75, hand_init="reference", sim={"timestep": 0.005, "substeps": 10},
              reward={"variant": "sapien", "use_pregrasp_hand_reward": False})
    runs = {}
    for w in (0, 7):
        env = allegro(data_dir, pregrasp_window=w, **kw).unwrapped
        env.reset(seed=0)
        ref = env.episode_reference()
        for _ in range(ref["pregrasp_steps"]):
            env.step(np.zeros(22))
        runs[w] = (ref, env.metrics())
    (full, m_full), (cut, m_cut) = runs[0], runs[7]
    assert full["pregrasp_steps"] == 13 and cut["pregrasp_steps"] == 7
    np.testing.assert_allclose(cut["pre_qpos"][:, 6:], full["pre_qpos"][-7:, 6:])  # the same frames' fingers
    np.testing.assert_allclose(cut["pre_jpos"], full["pre_jpos"][-7:])
    np.testing.assert_allclose(cut["qpos"][:, 6:], full["qpos"][:, 6:])
    np.testing.assert_allclose(cut["object_pos"], full["object_pos"])
    assert m_full["pregrasp_error"] > 0.15 and not m_full["pregrasp_success"], m_full
    assert m_cut["pregrasp_error"] < 0.05 and m_cut["pregrasp_success"], m_cut
    # Bad values: Python's check, then Rust's past it.
    with pytest.raises(ValueError, match="pregrasp_window"):
        allegro(data_dir, pregrasp_window=-1)
    with pytest.raises(ValueError, match="pregrasp_window"):
        allegro(data_dir, pregrasp_window=2.5)
    with pytest.raises(ValueError, match="pregrasp_window"):
        _vividex.TaskEnv(data_dir=str(data_dir), hand="allegro", action_mode="twist", task_options={"pregrasp_window": 0})


def test_approach_slowdown_lets_the_arm_follow_the_fast_approach(data_dir):
    """On the mug ``-143304`` the human's approach moves the palm 5-6 cm per step, the speed-bounded
    arm reference (``arm_ik_max_step=0.157``) lags it and the hand arrives 5 cm off the reference
    (stage 2, seed 0, window 10, zero residual).
    ``approach_slowdown=4`` resamples the 10-frame window to 37 steps (the horizon grows by the 27
    added), keeps its first and grasp frames and the manipulation part, and the same replay
    arrives within 2 cm: the pre-grasp check passes."""
    kw = dict(trajectory=FAST_APPROACH_MUG, mode="test", stage=2, action_mode="relative", pregrasp_window=10,
              arm_ik_max_step=0.157, residual_scale=0.3, residual_finger_scale=0.75, hand_init="reference",
              sim={"timestep": 0.005, "substeps": 10}, reward={"variant": "sapien", "use_pregrasp_hand_reward": False})
    runs = {}
    for k in (1.0, 4.0):
        env = allegro(data_dir, approach_slowdown=k, **kw).unwrapped
        env.reset(seed=0)
        ref = env.episode_reference()
        for _ in range(ref["pregrasp_steps"]):
            env.step(np.zeros(22))
        runs[k] = (ref, env.horizon, env.metrics())
    (ref1, h1, m1), (ref4, h4, m4) = runs[1.0], runs[4.0]
    assert ref1["pregrasp_steps"] == 10 and ref4["pregrasp_steps"] == 37
    assert h4 == h1 + 27
    np.testing.assert_allclose(ref4["pre_jpos"][[0, -1]], ref1["pre_jpos"][[0, -1]], atol=1e-9)
    np.testing.assert_allclose(ref4["pre_qpos"][0], ref1["pre_qpos"][0], atol=1e-5)  # arm joints: per-reset IK
    np.testing.assert_allclose(ref4["pre_qpos"][-1, 6:], ref1["pre_qpos"][-1, 6:])  # the bounded IK is path-dependent
    np.testing.assert_allclose(ref4["pre_jpos"][::4], ref1["pre_jpos"], atol=1e-9)  # every 4th step a human frame
    np.testing.assert_allclose(ref4["jpos"], ref1["jpos"])
    np.testing.assert_allclose(ref4["object_pos"], ref1["object_pos"])
    speed = {k: np.linalg.norm(np.diff(r["pre_jpos"][:, 0], axis=0), axis=1).max() for k, (r, _, _) in runs.items()}
    assert speed[4.0] == pytest.approx(speed[1.0] / 4)
    assert m1["pregrasp_error"] > 0.04 and not m1["pregrasp_success"], m1
    assert m4["pregrasp_error"] < 0.02 and m4["pregrasp_success"], m4
    # Every task and hand takes it: the Adroit relocate's window doubles too.
    adroit = {k: gym.make(ENV_ID, data_dir=data_dir, mode="test", approach_slowdown=k).unwrapped for k in (1.0, 2.0)}
    for env in adroit.values():
        env.reset(seed=0)
    n = adroit[1.0].episode_reference()["pregrasp_steps"]
    assert adroit[2.0].episode_reference()["pregrasp_steps"] == 2 * (n - 1) + 1
    assert adroit[2.0].horizon == adroit[1.0].horizon + n - 1
    # Bad values: Python's check, then Rust's past it.
    for bad in (0.5, 9.0, float("nan"), True, "2"):
        with pytest.raises(ValueError, match="approach_slowdown"):
            allegro(data_dir, approach_slowdown=bad)
    with pytest.raises(ValueError, match="approach_slowdown"):
        _vividex.TaskEnv(data_dir=str(data_dir), hand="allegro", action_mode="twist", task_options={"approach_slowdown": 0.9})


def _palm_positions(data_dir, frames):
    """World palm position (m) of the UR5 + Allegro at each joint vector of ``frames``."""
    sim = _vividex.Simulator(data_dir=str(data_dir), hand="allegro")
    out = []
    for q in frames:
        sim.set_qpos(np.asarray(q, dtype=float))
        out.append(np.asarray(sim.body_pose(sim.palm_body)[0]))
    return np.array(out)


def test_grasp_palm_offset_moves_the_arm_ik_palm_targets(data_dir):
    """With the UR5 + Allegro, ``grasp_palm_offset`` moves the palm pose the per-reset arm IK
    solves: not at all at the first pre-grasp frame, linearly more over the approach, by the
    whole offset at the grasp frame and over every manipulation frame. It is in the episode's
    frame: at stage 0 (no yaw) the palm moves by the offset itself, at stage 2 by the offset
    turned with the object's random yaw. The hand points the rewards compare with do not move."""
    offset = np.array([-0.03, 0.02, 0.01])
    kw = dict(object="mug", mode="test", action_mode="relative", hand_init="reference")
    for stage, seed in ((0, 0), (2, 3)):
        refs = {}
        for name, extra in (("none", {}), ("offset", {"grasp_palm_offset": tuple(offset)})):
            env = allegro(data_dir, stage=stage, **kw, **extra).unwrapped
            env.reset(seed=seed)
            refs[name] = env.episode_reference()
        pre = {k: _palm_positions(data_dir, r["pre_qpos"]) for k, r in refs.items()}
        man = {k: _palm_positions(data_dir, r["qpos"]) for k, r in refs.items()}
        np.testing.assert_allclose(refs["offset"]["pre_jpos"], refs["none"]["pre_jpos"])
        np.testing.assert_allclose(refs["offset"]["jpos"], refs["none"]["jpos"])
        shift = man["offset"] - man["none"]
        if stage == 0:
            expected = offset
        else:
            # The episode's yaw: the object's start orientation at stage 2 against stage 0.
            env0 = allegro(data_dir, stage=0, **kw).unwrapped
            env0.reset(seed=seed)
            w0, x0, y0, z0 = env0.episode_reference()["object_quat"][0]
            w2, x2, y2, z2 = refs["none"]["object_quat"][0]
            yaw = 2 * np.arctan2(z2, w2) - 2 * np.arctan2(z0, w0)  # both turn about world z only
            c, s = np.cos(yaw), np.sin(yaw)
            expected = np.array([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1], offset[2]])
            assert abs(yaw) > np.radians(1.0), yaw  # the stage 2 case does turn the offset
        np.testing.assert_allclose(shift, np.broadcast_to(expected, shift.shape), atol=3e-3)
        n = len(pre["none"])
        ramp = np.arange(n) / (n - 1)
        np.testing.assert_allclose(pre["offset"] - pre["none"], ramp[:, None] * expected, atol=3e-3)
        np.testing.assert_allclose(pre["offset"][0], pre["none"][0], atol=1e-6)
    for bad in ((0.5, 0.0, 0.0), (0.0, float("nan"), 0.0), (0.1, 0.1)):
        with pytest.raises(ValueError, match="grasp_palm_offset"):
            allegro(data_dir, grasp_palm_offset=bad)
    with pytest.raises(ValueError, match="grasp_palm_offset"):
        _vividex.TaskEnv(data_dir=str(data_dir), hand="allegro", action_mode="twist",
                         task_options={"grasp_palm_offset": [0.0, 0.0, 0.41]})


def test_grasp_carry_offset_moves_the_carry_from_the_lift_frame_on(data_dir):
    """``grasp_carry_offset`` changes the arm IK's palm offset over the carry only: the approach
    and the manipulation frames up to the reference's lift frame (its object 1 cm above the first
    manipulation frame's) keep ``grasp_palm_offset``; from there the offset goes linearly to the
    carry offset over half of the frames left, and the last frames carry it whole. Without a
    ``grasp_palm_offset`` the ramp starts from zero. Bad values, and the Adroit hand, fail naming
    the option."""
    grasp, carry = np.array([-0.03, 0.02, 0.0]), np.array([0.0, 0.04, 0.02])
    kw = dict(object="mug", mode="test", action_mode="relative", hand_init="reference", stage=0)
    refs = {}
    for name, extra in (("grasp", {"grasp_palm_offset": tuple(grasp)}),
                        ("carry", {"grasp_palm_offset": tuple(grasp), "grasp_carry_offset": tuple(carry)}),
                        ("carry only", {"grasp_carry_offset": tuple(carry)}), ("none", {})):
        env = allegro(data_dir, **kw, **extra).unwrapped
        env.reset(seed=0)
        refs[name] = env.episode_reference()
    z = refs["none"]["object_pos"][:, 2]
    lift = int(np.argmax(z >= z[0] + 0.01))
    assert 0 < lift < len(z) - 4, (lift, len(z))
    man = {k: _palm_positions(data_dir, r["qpos"]) for k, r in refs.items()}
    np.testing.assert_allclose(_palm_positions(data_dir, refs["carry"]["pre_qpos"]),
                               _palm_positions(data_dir, refs["grasp"]["pre_qpos"]), atol=1e-6)
    n = len(z)
    span = max(0.5 * (n - 1 - lift), 1.0)
    share = np.clip((np.arange(n) - lift) / span, 0.0, 1.0)
    for name, start in (("carry", grasp), ("carry only", np.zeros(3))):
        expected = start + share[:, None] * (carry - start)
        np.testing.assert_allclose(man[name] - man["none"], expected, atol=3e-3)
    assert share[lift] == 0.0 and share[-1] == 1.0
    np.testing.assert_allclose(refs["carry"]["jpos"], refs["none"]["jpos"])  # the rewards' hand points
    for bad in ((0.5, 0.0, 0.0), (0.0, float("inf"), 0.0), (0.1,)):
        with pytest.raises(ValueError, match="grasp_carry_offset"):
            allegro(data_dir, grasp_carry_offset=bad)
    with pytest.raises(ValueError, match="grasp_carry_offset needs hand 'allegro'"):
        gym.make("ViViDex-Relocate-v0", data_dir=str(data_dir), object="mug", action_mode="residual",
                 grasp_carry_offset=(0.0, 0.0, 0.01))


NEAR_SINGULAR_CLAMP = "ycb-052_extra_large_clamp-20200820-subject-03-20200820_144829"


def test_arm_ik_max_step_keeps_the_arm_reference_continuous_near_the_wrist_singularity(data_dir):
    """On this clamp sequence the per-reset IK passes near the UR5 wrist singularity (wrist 2 near
    pi) and the exact solution swings an arm joint by more than 0.5 rad between two reference
    frames (stage 2, seed 0). ``arm_ik_max_step=0.157`` bounds every frame-to-frame arm change
    after the first frame; the fingers, the hand points and the object reference are unchanged."""
    kw = dict(trajectory=NEAR_SINGULAR_CLAMP, mode="test", stage=2, action_mode="relative", pregrasp_window=7)
    refs = {}
    for b in (0.0, 0.157):
        env = allegro(data_dir, arm_ik_max_step=b, **kw).unwrapped
        env.reset(seed=0)
        refs[b] = env.episode_reference()
    steps = {b: np.abs(np.diff(np.concatenate([r["pre_qpos"], r["qpos"]])[:, :6], axis=0)).max(axis=1)
             for b, r in refs.items()}
    assert steps[0.0].max() > 0.5, steps[0.0]
    assert steps[0.157].max() <= 0.157 + 1e-9, steps[0.157]
    np.testing.assert_allclose(refs[0.157]["pre_qpos"][0], refs[0.0]["pre_qpos"][0])  # the first frame is free
    for key in ("jpos", "pre_jpos", "object_pos", "goal"):
        np.testing.assert_allclose(refs[0.157][key], refs[0.0][key])
    np.testing.assert_allclose(refs[0.157]["qpos"][:, 6:], refs[0.0]["qpos"][:, 6:])
    # Bad values: Python's check, Rust's past it, and the Adroit hand (no arm IK).
    for bad in (-0.1, float("nan"), "0.1"):
        with pytest.raises(ValueError, match="arm_ik_max_step"):
            allegro(data_dir, arm_ik_max_step=bad)
    with pytest.raises(ValueError, match="arm_ik_max_step"):
        _vividex.TaskEnv(data_dir=str(data_dir), hand="allegro", action_mode="twist", task_options={"arm_ik_max_step": 0.0})
    with pytest.raises(ValueError, match="arm_ik_max_step.*allegro"):
        gym.make(ENV_ID, data_dir=data_dir, arm_ik_max_step=0.157)


def test_pregrasp_success_err_sets_the_pre_grasp_check(data_dir):
    """The reward option ``pregrasp_success_err`` is the pre-grasp check's radius (upstream 5 cm):
    the same deterministic replay passes it just above its measured error and fails just below."""
    kw = dict(trajectory=NEAR_SINGULAR_CLAMP, mode="test", stage=2, action_mode="relative", pregrasp_window=7)

    def replay(**reward):
        env = allegro(data_dir, reward={"variant": "sapien", **reward}, **kw).unwrapped
        env.reset(seed=0)
        for _ in range(env.episode_reference()["pregrasp_steps"]):
            env.step(np.zeros(22))
        return env.metrics()

    error = replay()["pregrasp_error"]
    assert error > 0.005
    for radius, success in ((error + 0.005, True), (error - 0.005, False)):
        m = replay(pregrasp_success_err=radius)
        assert m["pregrasp_error"] == pytest.approx(error)
        assert m["pregrasp_success"] == success, (radius, m)
    for bad in (0.0, -0.01, float("inf")):
        with pytest.raises(ValueError, match="pregrasp_success_err"):
            allegro(data_dir, reward={"pregrasp_success_err": bad})


def test_rewards_finite_and_sapien_penalties_negative(data_dir):
    rng = np.random.default_rng(1)
    for variant in ("mujoco", "sapien"):
        env = allegro(data_dir, mode="test", action_mode="joint", reward={"variant": variant})
        env.reset(seed=0)
        penalties = []
        for _ in range(30):
            _, r, _, _, info = env.step(rng.uniform(-1, 1, 22))
            assert np.isfinite(r)
            terms = sum(info[k] for k in ("reward_pregrasp", "reward_contact", "reward_object", "reward_lift",
                                          "reward_hand", "reward_penalty"))
            assert r == pytest.approx(terms, abs=1e-9)
            penalties.append(info["reward_penalty"])
        if variant == "mujoco":
            assert all(x == 0.0 for x in penalties)
        else:
            assert max(penalties) <= 0.0 and min(penalties) < -1e-3
            assert info["reward_pregrasp"] <= 1.0  # 10 exp(-10 e) / 10


def test_vector_env_matches_single_envs(data_dir):
    venv = gym.make_vec(ENV_ID, num_envs=2, hand="allegro", data_dir=data_dir, stage=1, num_threads=1)
    assert venv.single_observation_space.shape == (392,) and venv.single_action_space.shape == (22,)
    obs, _ = venv.reset(seed=3)
    single = allegro(data_dir, stage=1)
    for i in range(2):
        np.testing.assert_array_equal(obs[i], single.reset(seed=3 + i)[0])
    for _ in range(5):
        obs, rew, term, trunc, _ = venv.step(np.zeros((2, 22)))
    assert obs.shape == (2, 392) and np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))


def test_tiny_training_run(data_dir, tmp_path):
    from stable_baselines3 import PPO

    from vividex_envs.rl.normalize import ObservationNormalizer
    from vividex_envs.rl.presets import get_preset
    from vividex_envs.rl.train_state import train

    tiny = dict(n_envs=2, num_threads=1, n_steps=64, batch_size=64, n_epochs=1, eval_every=128, eval_episodes=1,
                checkpoint_every=128, curriculum_every=128, curriculum_episodes=1, normalization_steps=16)
    out = tmp_path / "run"
    s = train(get_preset("fast", **tiny), total_steps=256, out_dir=out, seed=0, data_dir=data_dir, progress=False,
              verbose=False, extra_env_kwargs={"hand": "allegro"})
    assert s["num_timesteps"] >= 256
    side = json.loads((out / "last.json").read_text())
    # The fast preset's residual actions become the arm robot's relative mode.
    assert side["env_kwargs"]["hand"] == "allegro" and side["env_kwargs"]["action_mode"] == "relative"
    model = PPO.load(out / "last.zip", device="cpu")
    norm = [m for m in model.policy.modules() if isinstance(m, ObservationNormalizer)][0]
    assert norm.mean.numpy().shape == (392,)
    assert model.action_space.shape == (22,)


def test_errors(data_dir):
    with pytest.raises(ValueError, match="hand"):
        gym.make(ENV_ID, hand="shadow", data_dir=data_dir)
    with pytest.raises(FileNotFoundError, match="data directory"):
        gym.make(ENV_ID, hand="allegro")  # no data_dir, VIVIDEX_DATA unset (conftest)
    with pytest.raises(ValueError, match="action_mode"):
        allegro(data_dir, action_mode="absolute")
    with pytest.raises(UnknownNameError, match="sapien_back"):
        allegro(data_dir, obs_mode="pointcloud", point_cloud={"cameras": ["sapien_back"]})
    with pytest.raises(ValueError, match="allegro"):
        gym.make(ENV_ID, data_dir=data_dir, reward={"variant": "sapien"})
    with pytest.raises(ValueError, match="variant"):
        allegro(data_dir, reward={"variant": "physx"})
    with pytest.raises(FileNotFoundError, match="trajectory"):
        allegro(data_dir, trajectory="/nonexistent/file.npz")
    with pytest.raises(ValueError, match="approach_open"):
        allegro(data_dir, approach_open=1.5)
    with pytest.raises(ValueError, match="approach_open"):  # the Rust check, past the Python one
        _vividex.TaskEnv(data_dir=str(data_dir), hand="allegro", action_mode="twist", task_options={"approach_open": -0.1})


def test_render_draws_the_sapien_table(data_dir):
    env = allegro(data_dir, render_mode="rgb_array", render_size=(64, 64))
    env.reset(seed=0)
    look_down = lambda x: {"pos": [x, -0.3, 1.0], "target": [x, -0.29, 0.0], "fovy": 20}  # noqa: E731
    on = env.unwrapped.render_rgb(64, 64, look_down(0.9), show_marker=False)  # SAPIEN table only (x < 1.125)
    off = env.unwrapped.render_rgb(64, 64, look_down(1.4), show_marker=False)  # beyond it
    assert on.shape == (64, 64, 3)
    assert np.abs(on[32, 32].astype(int) - off[32, 32].astype(int)).sum() > 30


def test_upstream_warm_start_of_the_arm_robot(data_dir):
    from vividex_envs.rl.train_state import initial_action_mean

    a = initial_action_mean(data_dir, None, hand="allegro")
    assert a.shape == (22,) and np.all(a[:6] == 0.0)  # zero palm twist
    # The open hand (finger joints 0, clipped into the limits) as normalised absolute finger targets.
    lo, hi = np.asarray(_vividex.Simulator(data_dir=str(data_dir), hand="allegro").joint_ranges).T
    np.testing.assert_allclose(lo[6:] + (a[6:] + 1) / 2 * (hi[6:] - lo[6:]), np.clip(0.0, lo[6:], hi[6:]), atol=1e-12)


def test_pickle_keeps_the_hand(data_dir):
    import pickle

    env = allegro(data_dir, action_mode="joint").unwrapped
    again = pickle.loads(pickle.dumps(env))
    assert again.hand == "allegro" and again._kwargs["action_mode"] == "joint"
    np.testing.assert_array_equal(env.reset(seed=4)[0], again.reset(seed=4)[0])


# --- Pour and place inside with the UR5 + Allegro (issue 9) -------------------------------------

POUR, PLACE = "ViViDex-Pour-v0", "ViViDex-PlaceInside-v0"


def allegro_task(env_id, data_dir, **kw):
    return gym.make(env_id, hand="allegro", data_dir=data_dir, **kw)


@pytest.mark.parametrize("env_id,horizon,obj,source", [(POUR, 100, "025_mug", "allegro/pour.npz"),
                                                       (PLACE, 80, "011_banana", "allegro/place.npz")])
def test_container_tasks_spaces_and_check_env(data_dir, env_id, horizon, obj, source):
    from gymnasium.utils.env_checker import check_env

    from vividex_envs.envs.pour import ALLEGRO_CONTAINER_OBSERVATION_LAYOUT

    env = allegro_task(env_id, data_dir)
    assert env.observation_space.shape == (404,)  # 392 + the container's 12
    assert sum(n for _, n in ALLEGRO_CONTAINER_OBSERVATION_LAYOUT) == 404
    assert env.action_space.shape == (22,)
    u = env.unwrapped
    assert u.hand == "allegro" and u.horizon == horizon and u.object_id == obj
    assert u.reference_source.endswith(source)
    obs, info = env.reset(seed=0)
    assert obs.shape == (404,) and info["success"] == 0.0
    np.testing.assert_allclose(obs[392:], 0.0, atol=1e-6)  # the container at rest where it was put
    check_env(u, skip_render_check=True)


@pytest.mark.parametrize("env_id", [POUR, PLACE])
def test_container_tasks_same_seed_same_episode(data_dir, env_id):
    def run(seed):
        return seeded_rollout(env_id, data_dir, seed, 15)

    a, b = run(5), run(5)
    assert np.array_equal(a.view(np.uint32), b.view(np.uint32))
    assert not np.array_equal(a[0], run(6)[0])  # stage 2 moves the object with the seed


@pytest.mark.parametrize("env_id", [POUR, PLACE])
def test_container_tasks_vector_env(data_dir, env_id):
    venv = gym.make_vec(env_id, num_envs=2, hand="allegro", data_dir=data_dir, stage=1, num_threads=1)
    assert venv.single_observation_space.shape == (404,) and venv.single_action_space.shape == (22,)
    obs, _ = venv.reset(seed=3)
    np.testing.assert_array_equal(obs[1], allegro_task(env_id, data_dir, stage=1).reset(seed=4)[0])
    for _ in range(3):
        obs, rew, *_ = venv.step(np.zeros((2, 22)))
    assert obs.shape == (2, 404) and np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))


def follow(env_id, data_dir, seed=0, stage=0, sim=None, **kw):
    from vividex_envs.grasp_check import follow_reference_allegro

    env = allegro_task(env_id, data_dir, mode="test", stage=stage, action_mode="joint",
                       hand_init="reference", **({"sim": sim} if sim else {})).unwrapped
    env.reset(seed=seed)
    return env, follow_reference_allegro(env, **kw)


@pytest.mark.parametrize("stage,seed,slow", [(0, 0, 1.0), (1, 2, 1.0), (0, 0, 2.0)])
def test_scripted_controller_pours_the_particles_into_the_tank(data_dir, stage, seed, slow):
    """Measured (stage 0 seed 0 / stage 1 seed 2 at the reference's rate, stage 0 seed 0 at half
    of it): lift 14.9 / 13.6 / 13.5 cm, tilt of the mug's axis 120 / 123 / 122 deg, all 12
    particles in the tank at the end (docs/allegro.md: 5 episodes at each rate). The arm drives'
    velocity targets let the arm follow the reference's own rate; without them the mug slipped
    out when the tilt started."""
    env, r = follow(POUR, data_dir, seed=seed, stage=stage, slow=slow)
    tilt = r.axis_angle_to_vertical([0, 0, 1])
    assert r.max_lift > 0.10, r.max_lift
    assert tilt.max() > 100.0, tilt.max()
    assert r.success[-1] >= 0.5, r.success[-1]
    assert r.tips[np.argmax(tilt)] >= 3  # still held while tilted


@pytest.mark.parametrize("velocity_targets,lo,hi", [(True, 0.0, 0.035), (False, 0.06, 1.0)])
def test_arm_drive_velocity_targets_remove_the_lag(data_dir, velocity_targets, lo, hi):
    """The reference replayed (zero relative actions) through the pre-grasp: with velocity targets
    on the arm drives (the SAPIEN default) the fingertips end the pre-grasp 2.4 cm from the
    reference; with the drives damping towards zero velocity the palm lags 0.2 s behind and they
    end 7.4 cm from it (measured, mustard bottle, stage 0)."""
    env = allegro(data_dir, mode="train", stage=0, action_mode="relative", hand_init="reference",
                  sim={"drive_velocity_targets": velocity_targets})
    env.reset(seed=0)
    for _ in range(15):
        info = env.step(np.zeros(22))[4]
    assert lo < info["pregrasp_error"] < hi, info["pregrasp_error"]


def test_scripted_controller_carries_the_banana_over_the_mug(data_dir):
    """With the thumb closed 0.4 / 0.4 / 0.6 / 0.6 rad and the fingers squeezed 0.1 rad past the
    reference grasp (the retargeted thumb stays 4.5 cm off the banana) and the reference at half
    speed, stage 2 seed 5: the banana rises 28.7 cm, passes 6.2 cm from the mug's axis above its
    rim and ends with 90.5 % of its volume in the mug. The grasp is marginal: 1 of 6 seeds
    (stages 0-2) gets into the mug, neighbouring settings drop it earlier (docs/allegro.md).
    Measured without the arm's colliders (``arm_collisions="off"``): with them (the default) the
    same 6 episodes lift the banana 4 times instead of 2, but none ends in the mug."""
    env, r = follow(PLACE, data_dir, stage=2, seed=5, slow=2.0, thumb=(0.4, 0.4, 0.6, 0.6), squeeze=0.1,
                    sim={"timestep": 0.005, "substeps": 10, "arm_collisions": "off"})
    # TaskParams::place_inside_sapien: the big mug stands 22.08 cm toward -x of the banana's start.
    mug = np.asarray(env.episode_reference()["object_pos"][0][:2]) + np.array([-0.2208, 0.0])
    assert r.max_lift > 0.20, r.max_lift
    high = r.object_pos[:, 2] > 0.15  # above the mug's rim (0.144 m)
    d = np.linalg.norm(r.object_pos[high, :2] - mug, axis=1)
    assert d.min() < 0.081, d.min()  # inside the mug's radius, above it
    assert r.success[-1] > 0.5, r.success[-1]


def test_container_task_errors_name_the_value(data_dir):
    with pytest.raises(ValueError, match="025_mug.*011_banana|011_banana.*025_mug"):
        allegro_task(POUR, data_dir, object="banana")
    with pytest.raises(ValueError, match="particle_radius.*0.5"):
        allegro_task(POUR, data_dir, particle_radius=0.5)
    with pytest.raises(UnknownNameError, match="no_such_sequence"):
        allegro_task(PLACE, data_dir, trajectory="no_such_sequence")
    with pytest.raises(ValueError, match="action_mode"):
        allegro_task(PLACE, data_dir, action_mode="absolute")


# --- Point clouds with the UR5 + Allegro -----------------------------------------------------


@pytest.mark.parametrize("env_id", [ENV_ID, POUR, PLACE])
def test_point_clouds_of_the_sapien_scene(data_dir, env_id):
    """The SAPIEN camera (`sapien_front`, 640 x 360, fovy 42.5) and crop box by default; the
    object and the hand both seen (measured at reset, relocate / pour / place: 833 / 849 / 454
    object points of 2048, the rest hand)."""
    env = gym.make(env_id, hand="allegro", data_dir=data_dir, obs_mode="state+pointcloud", hand_init="reference")
    u = env.unwrapped
    assert env.observation_space["point_cloud"].shape == (2048, 3)
    assert env.observation_space["agent_pos"].shape == (44,)  # 22 joints, 22 velocities
    cams = u._task.point_cloud_cameras()
    assert [c["name"] for c in cams] == ["sapien_front"] and (cams[0]["width"], cams[0]["height"]) == (640, 360)
    obs, _ = env.reset(seed=0)
    assert obs["state"].shape == ((392,) if env_id == ENV_ID else (404,))
    src = u.point_cloud_sources()
    assert (src == 0).sum() > 200 and (src == 1).sum() > 200 and (src == 255).sum() == 0
    pts, _ = u.fused_point_cloud()
    lo, hi = np.array([0.0, -0.5, 0.005]), np.array([1.125, 0.5, 1.0])  # [SP] crop box
    assert np.all(pts > lo) and np.all(pts < hi)
    # The object's points lie around the object.
    obj = pts[u.fused_point_cloud()[1] == 0]
    assert np.linalg.norm(obj.mean(0)[:2] - u.episode_reference()["object_pos"][0][:2]) < 0.05


def test_allegro_hand_frame_features_and_seeding(data_dir):
    def run(seed, frame):
        env = allegro(data_dir, obs_mode="pointcloud", point_cloud={"frame": frame, "num_points": 256}, stage=2)
        obs = [env.reset(seed=seed)[0]["point_cloud"]]
        for _ in range(3):
            obs.append(env.step(np.zeros(22))[0]["point_cloud"])
        return np.stack(obs)

    a = run(1, "hand")
    assert a.shape == (4, 256, 18)  # p, then p in the palm and the 4 fingertip frames
    assert np.array_equal(a, run(1, "hand")) and not np.array_equal(a, run(2, "hand"))
    assert run(1, "all").shape == (4, 256, 21)
    # Palm-frame coordinates: the hand's own points sit within 25 cm of the palm.
    env = allegro(data_dir, obs_mode="pointcloud", point_cloud={"frame": "hand", "num_points": 512}).unwrapped
    pc = env.reset(seed=0)[0]["point_cloud"]
    hand = env.point_cloud_sources() == 1
    assert np.linalg.norm(pc[hand, 3:6], axis=1).max() < 0.25


def test_allegro_point_clouds_in_the_vector_env(data_dir):
    venv = gym.make_vec(POUR, num_envs=2, hand="allegro", data_dir=data_dir, obs_mode="pointcloud",
                        point_cloud={"num_points": 128}, num_threads=1)
    obs, _ = venv.reset(seed=0)
    assert obs["point_cloud"].shape == (2, 128, 3) and obs["agent_pos"].shape == (2, 44)
    single = gym.make(POUR, hand="allegro", data_dir=data_dir, obs_mode="pointcloud", point_cloud={"num_points": 128})
    np.testing.assert_array_equal(obs["point_cloud"][1], single.reset(seed=1)[0]["point_cloud"])
