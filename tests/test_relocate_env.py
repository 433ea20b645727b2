"""ViViDex-Relocate-v0: API checks, determinism, vector env, rewards, bad input, long random runs."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vividex_envs  # noqa: F401  (registers the ids)
from conftest import PROTOCOL1, traj_path
from vividex_envs import UnknownNameError, VividexDataError
from vividex_envs.envs.relocate import OBSERVATION_LAYOUT, observation_slices
from vividex_envs.vector import make_batch

ENV_ID = "ViViDex-Relocate-v0"


def real_env(data_dir, obj="006_mustard_bottle", **kw):
    return gym.make(ENV_ID, data_dir=str(data_dir), trajectory=PROTOCOL1[obj], **kw)


def rollout(env, seed, steps=30, action_seed=0):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for _ in range(steps):
        obs, r, te, tr, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append(obs)
        rewards.append(r)
        if te or tr:
            obs, _ = env.reset()
            out.append(obs)
    return np.stack(out), np.array(rewards)


def test_make_without_prior_import_in_a_fresh_interpreter():
    import subprocess
    import sys

    code = ("import gymnasium as gym; env = gym.make('vividex_envs:ViViDex-Relocate-v0'); "
            "obs, _ = env.reset(seed=0); print(obs.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(346,)"


def test_make_without_data():
    env = gym.make("vividex_envs:ViViDex-Relocate-v0")
    obs, info = env.reset(seed=0)
    assert obs.shape == (346,) and obs.dtype == np.float32
    assert env.unwrapped.object_id == "006_mustard_bottle"
    assert "built-in" in env.unwrapped.reference_source


def test_observation_layout_documents_346_dims():
    assert sum(n for _, n in OBSERVATION_LAYOUT) == 346
    assert observation_slices()["phase_cos"] == slice(342, 346)


def test_gymnasium_check_env_default():
    check_env(gym.make(ENV_ID).unwrapped, skip_render_check=True)


def test_gymnasium_check_env_real(data_dir):
    check_env(real_env(data_dir).unwrapped, skip_render_check=True)


def test_sb3_check_env(data_dir):
    from stable_baselines3.common.env_checker import check_env as sb3_check
    sb3_check(real_env(data_dir, "005_tomato_soup_can").unwrapped, warn=True)
    sb3_check(gym.make(ENV_ID, action_mode="residual").unwrapped, warn=True)


def test_same_seed_same_episode(data_dir):
    a_obs, a_rew = rollout(real_env(data_dir, stage=2), seed=3)
    b_obs, b_rew = rollout(real_env(data_dir, stage=2), seed=3)
    np.testing.assert_array_equal(a_obs, b_obs)
    np.testing.assert_array_equal(a_rew, b_rew)
    c_obs, _ = rollout(real_env(data_dir, stage=2), seed=4)
    assert not np.array_equal(a_obs[0], c_obs[0]), "different seeds must give different episodes"


def test_vector_env_matches_single_envs(data_dir):
    n, steps = 3, 25
    batch = make_batch(n, seed=10, num_threads=2, data_dir=str(data_dir), trajectory=PROTOCOL1["025_mug"], stage=2)
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (steps, n, 30)).astype(np.float32).astype(np.float64)
    obs_b = [batch.reset([10 + i for i in range(n)])]
    rew_b = []
    for t in range(steps):
        o, r, te, tr, fin, _ = batch.step(acts[t])
        obs_b.append(np.where((te | tr)[:, None], fin, o))
        rew_b.append(r)
    for i in range(n):
        env = real_env(data_dir, "025_mug", stage=2)
        obs, _ = env.reset(seed=10 + i)
        np.testing.assert_array_equal(obs, obs_b[0][i])
        for t in range(steps):
            obs, r, te, tr, _ = env.step(acts[t, i].astype(np.float32))
            np.testing.assert_array_equal(obs, obs_b[t + 1][i])
            assert r == rew_b[t][i]
            if te or tr:
                break


def test_gym_make_vec_uses_rust_batch():
    venv = gym.make_vec(ENV_ID, num_envs=2)
    assert type(venv).__name__ == "RelocateVectorEnv"
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 346)
    obs, rew, te, tr, info = venv.step(np.zeros((2, 30), np.float32))
    assert rew.shape == (2,) and np.all(np.isfinite(obs))


def test_reward_terms_sum_to_reward(data_dir):
    env = real_env(data_dir, "005_tomato_soup_can", mode="test")
    env.reset(seed=0)
    seen_manipulation = False
    for a in env.unwrapped.reference_actions():
        _, r, te, tr, info = env.step(a.astype(np.float32))
        terms = sum(info[k] for k in ("reward_pregrasp", "reward_contact", "reward_object", "reward_lift", "reward_hand"))
        assert r == pytest.approx(terms, abs=1e-9)
        if info["stage"] == 0:
            assert info["reward_object"] == 0 and info["reward_pregrasp"] > 0
        else:
            seen_manipulation = True
            assert info["reward_pregrasp"] == 0
            if not info["robot_object_contact"]:
                assert r == 0  # upstream gating
        if te or tr:
            break
    assert seen_manipulation
    m = info["episode_metrics"]
    for k in ("SR10", "SR5", "SR3", "E_o", "E_h", "SR_o", "SR_h"):
        assert k in m


def test_qvel_penalty_is_the_clipped_joint_speed_sum_and_the_hold_weight_waits_for_the_hold(data_dir):
    """``reward={"qvel_penalty": w}`` adds -w sum clip(qvel, -1, 1)^2 over the 30 joints every step;
    ``hold_qvel_penalty`` adds its weight only after imitation success (stage 2). The other terms
    are unchanged and sum, with the penalty, to the reward. The can's trained policy drives both
    envs (same seed, same actions) so that the episode reaches the hold phase."""
    from pathlib import Path

    from stable_baselines3 import PPO

    from vividex_envs.rl.evaluate import load_policy_metadata

    policy = Path(__file__).parent.parent / "policies/relocate" / f"{PROTOCOL1['005_tomato_soup_can']}.zip"
    kw = {k: v for k, v in load_policy_metadata(policy)["env_kwargs"].items() if k != "reward"}
    base = gym.make(ENV_ID, data_dir=str(data_dir), mode="test", stage=2, **kw, reward={"gate_hand_term": False})
    pen = gym.make(ENV_ID, data_dir=str(data_dir), mode="test", stage=2, **kw,
                   reward={"gate_hand_term": False, "qvel_penalty": 0.05, "hold_qvel_penalty": 0.5})
    model = PPO.load(policy, device="cpu")
    obs, _ = pen.reset(seed=0)
    base.reset(seed=0)
    stages = set()
    while True:
        a = np.clip(model.predict(obs, deterministic=True)[0], -1, 1)
        obs, r, te, tr, info = pen.step(a)
        _, rb, _, _, ib = base.step(a)
        assert ib["reward_penalty"] == 0.0
        qv = np.asarray(pen.unwrapped._task.proprioception(), np.float64)[30:]
        w = 0.05 + (0.5 if info["stage"] == 2 else 0.0)
        assert info["reward_penalty"] == pytest.approx(-w * np.sum(np.clip(qv, -1, 1) ** 2), rel=1e-4, abs=1e-6)
        assert info["reward_penalty"] < 0
        assert info["reward_object"] == pytest.approx(ib["reward_object"], abs=1e-12)
        assert r == pytest.approx(rb + info["reward_penalty"], abs=1e-9)
        stages.add(int(info["stage"]))
        if te or tr:
            break
    assert stages == {0, 1, 2}, "the episode reaches the hold phase"
    for key, bad in (("qvel_penalty", -0.1), ("hold_qvel_penalty", float("nan"))):
        with pytest.raises(ValueError, match=key):
            real_env(data_dir, reward={key: bad})


def _can_policy_and_envs(data_dir, rewards):
    """The can's committed policy, and one stage 2 test env per reward dict, each with the
    policy's own kwargs but that reward."""
    from pathlib import Path

    from stable_baselines3 import PPO

    from vividex_envs.rl.evaluate import load_policy_metadata

    policy = Path(__file__).parent.parent / "policies/relocate" / f"{PROTOCOL1['005_tomato_soup_can']}.zip"
    kw = {k: v for k, v in load_policy_metadata(policy)["env_kwargs"].items() if k != "reward"}
    envs = [gym.make(ENV_ID, data_dir=str(data_dir), mode="test", stage=2, **kw, reward=r) for r in rewards]
    return PPO.load(policy, device="cpu"), envs


def test_hold_object_speed_penalty_is_the_object_speed_squared_in_the_hold_phase_only(data_dir):
    """``reward={"hold_object_speed_penalty": w}`` adds -w |v_object|^2 (m/s) to ``reward_penalty``
    in the hold phase (stage 2) and nothing before it; the penalty is linear in w and leaves the
    physics alone (the same actions give the same states with w = 50 and w = 100). Its speed agrees
    with the finite difference of the object's COM over the hold steps."""
    model, envs = _can_policy_and_envs(data_dir, [{"gate_hand_term": False, "hold_object_speed_penalty": w}
                                                  for w in (0.0, 50.0, 100.0)])
    obs = [e.reset(seed=0)[0] for e in envs][1]
    dt = envs[0].unwrapped._task.control_dt
    com_prev, hold_speeds, fd_speeds = None, [], []
    while True:
        a = np.clip(model.predict(obs, deterministic=True)[0], -1, 1)
        out = [e.step(a) for e in envs]
        (_, r0, _, _, i0), (obs, r50, te, tr, i50), (_, r100, _, _, i100) = out
        assert i0["reward_penalty"] == 0.0
        np.testing.assert_array_equal(i50["object_com"], i100["object_com"])
        assert r50 == pytest.approx(r0 + i50["reward_penalty"], abs=1e-9)
        assert i100["reward_penalty"] == pytest.approx(2.0 * i50["reward_penalty"], rel=1e-9, abs=1e-12)
        com = np.asarray(i50["object_com"], np.float64)
        if int(i50["stage"]) == 2:
            assert i50["reward_penalty"] <= 0.0
            hold_speeds.append(np.sqrt(-i50["reward_penalty"] / 50.0))
            fd_speeds.append(np.linalg.norm(com - com_prev) / dt)
        else:
            assert i50["reward_penalty"] == 0.0, f"stage {int(i50['stage'])}: no penalty before the hold"
        com_prev = com
        if te or tr:
            break
    assert len(hold_speeds) >= 3, "the episode reaches the hold phase"
    assert np.mean(hold_speeds) > 0.0
    assert np.mean(hold_speeds) == pytest.approx(np.mean(fd_speeds), rel=0.5, abs=0.01)
    with pytest.raises(ValueError, match="hold_object_speed_penalty"):
        real_env(data_dir, reward={"hold_object_speed_penalty": -1.0})


def test_hold_approach_penalty_asks_for_a_goal_speed_proportional_to_the_distance(data_dir):
    """``reward={"hold_approach_penalty": w}`` adds -w |v_object - (goal - x_object) / tau|^2 to
    ``reward_penalty`` in the hold phase only, without touching the physics (tau 0.1 s, or
    ``hold_approach_time``); checked against the finite-difference speed of the object over the
    hold steps of the can's committed policy."""
    taus = (0.1, 0.05)
    model, envs = _can_policy_and_envs(data_dir, [{"gate_hand_term": False, "hold_approach_penalty": 0.0},
                                                  {"gate_hand_term": False, "hold_approach_penalty": 20.0},
                                                  {"gate_hand_term": False, "hold_approach_penalty": 20.0,
                                                   "hold_approach_time": taus[1]}])
    obs = [e.reset(seed=0)[0] for e in envs][1]
    goal = np.asarray(envs[1].unwrapped._task.goal(), np.float64)
    dt = envs[0].unwrapped._task.control_dt
    pos_prev, measured, expected = None, ([], []), ([], [])
    while True:
        a = np.clip(model.predict(obs, deterministic=True)[0], -1, 1)
        (_, r0, _, _, i0), (obs, r20, te, tr, i20), (_, r_tau, _, _, i_tau) = [e.step(a) for e in envs]
        np.testing.assert_array_equal(i0["object_pos"], i20["object_pos"])
        np.testing.assert_array_equal(i0["object_pos"], i_tau["object_pos"])
        assert i0["reward_penalty"] == 0.0
        assert r20 == pytest.approx(r0 + i20["reward_penalty"], abs=1e-9)
        assert r_tau == pytest.approx(r0 + i_tau["reward_penalty"], abs=1e-9)
        pos = np.asarray(i20["object_pos"], np.float64)
        if int(i20["stage"]) == 2:
            for k, (info, tau) in enumerate(zip((i20, i_tau), taus)):
                measured[k].append(-info["reward_penalty"] / 20.0)
                expected[k].append(np.sum(((pos - pos_prev) / dt - (goal - pos) / tau) ** 2))
        else:
            assert i20["reward_penalty"] == i_tau["reward_penalty"] == 0.0, \
                f"stage {int(i20['stage'])}: no penalty before the hold"
        pos_prev = pos
        if te or tr:
            break
    assert len(measured[0]) >= 3, "the episode reaches the hold phase"
    for k in range(2):
        assert min(measured[k]) > 0.0
        assert np.mean(measured[k]) == pytest.approx(np.mean(expected[k]), rel=0.3)
    assert np.mean(measured[1]) > np.mean(measured[0]), "a shorter tau asks for a faster approach"
    with pytest.raises(ValueError, match="hold_approach_penalty"):
        real_env(data_dir, reward={"hold_approach_penalty": -1.0})
    for bad in (0.0, -0.1, float("inf")):
        with pytest.raises(ValueError, match="hold_approach_time"):
            real_env(data_dir, reward={"hold_approach_time": bad})

def test_info_keys(data_dir):
    env = real_env(data_dir)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(30, np.float32))
    for k in ("object_pos", "object_quat", "fingertip_contact", "lifted", "stage", "pregrasp_success",
              "object_error", "hand_error", "goal_distance"):
        assert k in info
    assert info["object_quat"].shape == (4,)
    assert info["fingertip_contact"].shape == (5,)
    goal = env.unwrapped.episode_reference()["goal"]
    assert -0.3 <= goal[0] <= 0.1 and -0.15 <= goal[1] <= 0.15 and 0.15 <= goal[2] <= 0.25


def test_train_mode_terminates_on_pregrasp_failure(data_dir):
    env = real_env(data_dir, mode="train")
    env.reset(seed=0)
    # Holding the hand still at qpos = 0 cannot reach the pre-grasp pose: terminated at step P.
    steps = 0
    a = env.unwrapped.reference_actions()[0] * 0 - 0  # zero action = mid range
    for _ in range(60):
        _, _, te, tr, info = env.step(a.astype(np.float32))
        steps += 1
        if te or tr:
            break
    assert te and not tr
    assert steps == env.unwrapped.episode_reference()["pregrasp_steps"] or info["robot_object_contact"]


def test_slowed_open_approach_replay_lifts_the_can_once_pregrasp_contact_does_not_terminate(data_dir):
    """The fast preset's zero-residual replay with the approach slowed 3x and the fingers 35 % open
    relocates the can in test mode, but its last approach steps touch the can, so upstream's
    train-mode rule ends every such episode in the pre-grasp; with `pregrasp_contact_terminates`
    off the same replay gets past the pre-grasp and lifts (docs/results.md, "Session 25")."""
    kw = dict(action_mode="residual", residual_scale=0.3, grasp_squeeze=1.0, hand_init="reference",
              sim={"timestep": 0.005, "substeps": 5}, tail_ease_steps=8, fit_root_in_range=True,
              approach_slowdown=3.0, approach_open=0.35)

    def replay(mode, reward):
        env = real_env(data_dir, "005_tomato_soup_can", mode=mode, stage=0, **kw, reward=reward)
        env.reset(seed=0)
        p = env.unwrapped.episode_reference()["pregrasp_steps"]
        steps, contact_in_pregrasp = 0, False
        while True:
            _, _, te, tr, info = env.step(np.zeros(30, np.float32))
            steps += 1
            contact_in_pregrasp |= steps <= p and bool(info["robot_object_contact"])
            if te or tr:
                return steps, p, te, contact_in_pregrasp, env.unwrapped.metrics()

    steps, p, te, contact, m = replay("train", {"gate_hand_term": False})
    assert te and steps < p and contact and m["max_lift"] < 0.005
    steps, p, _, contact, m = replay("train", {"gate_hand_term": False, "pregrasp_contact_terminates": False})
    assert contact and steps > p + 20 and m["pregrasp_success"] == 1.0 and m["max_lift"] > 0.02
    _, _, _, _, m = replay("test", {"gate_hand_term": False})
    assert m["SR10"] == 1.0 and m["max_lift"] > 0.05
    with pytest.raises(TypeError):
        real_env(data_dir, "005_tomato_soup_can", reward={"pregrasp_contact_terminates": 1.5})


def test_object_servo_brings_the_replayed_can_to_the_goal_and_rejects_bad_values(data_dir):
    """The slowed, open-handed zero-residual replay lifts the can but ends it 6-10 cm from the goal:
    the slide servos sag and swing with the can once the reference stops. The object servo
    (`object_servo`, gain 4, damping 0.36 s) ends the same replay within 3 cm of the goal; before
    the lift it leaves the servo targets as they were (docs/results.md, "Session 26")."""
    kw = dict(mode="test", stage=2, action_mode="residual", residual_scale=0.3, grasp_squeeze=1.0,
              hand_init="reference", sim={"timestep": 0.005, "substeps": 5}, tail_ease_steps=8,
              fit_root_in_range=True, approach_slowdown=3.0, approach_open=0.35, reward={"gate_hand_term": False})

    def replay(servo, seed):
        env = real_env(data_dir, "005_tomato_soup_can", **kw, object_servo=servo)
        env.reset(seed=seed)
        slides = []
        while True:
            _, _, te, tr, info = env.step(np.zeros(30, np.float32))
            slides.append(np.asarray(env.unwrapped._task.qpos())[:3])
            if te or tr:
                goal = np.asarray(env.unwrapped.episode_reference()["goal"])
                return np.linalg.norm(np.asarray(info["object_pos"]) - goal), np.array(slides)

    for seed in (0, 1):
        plain, slides_plain = replay(None, seed)
        served, slides_served = replay((4.0, 0.36), seed)
        assert plain > 0.05 and served < 0.03, (seed, plain, served)
        # The root slides follow the plain replay's through the pre-grasp (the can still on the
        # table), then the servo moves them.
        np.testing.assert_array_equal(slides_served[:30], slides_plain[:30])
        assert np.abs(slides_served[-1] - slides_plain[-1]).max() > 0.01
    for bad in ((1.0,), (-1.0, 0.1), (1.0, float("nan")), "strong"):
        with pytest.raises(ValueError, match="object_servo"):
            real_env(data_dir, "005_tomato_soup_can", action_mode="residual", object_servo=bad)
    with pytest.raises(ValueError, match="object_servo needs hand 'adroit' with action_mode 'residual'"):
        real_env(data_dir, "005_tomato_soup_can", object_servo=(4.0, 0.36))


def test_applied_action_replays_the_served_episode_without_the_servo(data_dir):
    """`applied_action()` folds the object servo's share into the root slides' residuals: replayed
    open loop in the same env without `object_servo`, the served zero-residual replay of the can
    is reproduced, and it ends at the goal as the served one does (`vividex collect --fold-servo`:
    a student that needs no object state, docs/lerobot.md)."""
    kw = dict(mode="test", stage=2, action_mode="residual", residual_scale=0.3, grasp_squeeze=1.0,
              hand_init="reference", sim={"timestep": 0.005, "substeps": 5}, tail_ease_steps=8,
              fit_root_in_range=True, approach_slowdown=3.0, approach_open=0.35, reward={"gate_hand_term": False})

    def run(servo, actions=None):
        env = real_env(data_dir, "005_tomato_soup_can", **kw, object_servo=servo)
        env.reset(seed=0)
        assert env.unwrapped.applied_action().shape == (0,)
        applied, qpos, t = [], [], 0
        while True:
            a = np.zeros(30, np.float32) if actions is None else actions[t]
            _, _, te, tr, info = env.step(a)
            applied.append(env.unwrapped.applied_action())
            qpos.append(np.asarray(env.unwrapped._task.qpos()))
            t += 1
            if te or tr:
                goal = np.asarray(env.unwrapped.episode_reference()["goal"])
                return np.array(applied), np.array(qpos), np.linalg.norm(np.asarray(info["object_pos"]) - goal)

    applied, q_served, d_served = run((4.0, 0.36))
    # The servo acted on the three root slides only, each share within the residual bound.
    assert np.abs(applied[:, :3]).max() > 0.1 and np.abs(applied[:, :3]).max() <= 1.0 + 1e-9
    np.testing.assert_array_equal(applied[:, 3:], 0.0)
    _, q_replayed, d_replayed = run(None, applied.astype(np.float64))
    np.testing.assert_allclose(q_replayed, q_served, atol=1e-6)
    assert d_served < 0.03 and abs(d_replayed - d_served) < 1e-4
    # Without the servo the action is passed through as given.
    plain, _, _ = run(None, np.full((len(applied), 30), 0.5))
    np.testing.assert_array_equal(plain, 0.5)


def test_object_servo_integral_removes_the_held_sugar_box_sag_and_rejects_bad_values(data_dir):
    """With the proportional servo the replayed sugar box (palm pressed in as `vividex grasp-search`
    found) is carried but ends 1.4-1.8 cm below the goal: the slides give way under its weight.
    The servo's integral term (`object_servo` third value, 4 / s) brings those lifted episodes to
    within 0.5 cm of the goal's height; with it 0 the servo is the proportional one, bit for bit
    (docs/results.md, "Session 30")."""
    kw = dict(mode="test", stage=2, action_mode="residual", residual_scale=0.3, grasp_squeeze=1.5,
              hand_init="reference", sim={"timestep": 0.005, "substeps": 5}, tail_ease_steps=8,
              fit_root_in_range=True, approach_slowdown=3.0, approach_open=0.35, grasp_palm_offset=(0.0, 0.12, 0.06),
              reward={"gate_hand_term": False, "pregrasp_contact_terminates": False, "imitation_success_err": 0.2})

    def replay(servo, seed):
        env = real_env(data_dir, "004_sugar_box", **kw, object_servo=servo)
        env.reset(seed=seed)
        while True:
            _, _, te, tr, info = env.step(np.zeros(30, np.float32))
            if te or tr:
                goal = np.asarray(env.unwrapped.episode_reference()["goal"])
                return np.asarray(info["object_pos"]) - goal, env.unwrapped.metrics()

    for seed in (500004, 500009):
        (dz_p, m_p), (dz_0, _), (dz_i, m_i) = [replay(s, seed) for s in ((4.0, 0.36), (4.0, 0.36, 0.0), (4.0, 0.36, 4.0))]
        np.testing.assert_array_equal(dz_0, dz_p)
        assert m_p["max_lift"] > 0.08 and m_i["max_lift"] > 0.08, (seed, m_p, m_i)
        assert dz_p[2] < -0.012 and abs(dz_i[2]) < 0.005, (seed, dz_p, dz_i)
    for bad in ((4.0, 0.36, -1.0), (4.0, 0.36, float("inf")), (4.0, 0.36, 1.0, 1.0)):
        with pytest.raises(ValueError, match="object_servo"):
            real_env(data_dir, "004_sugar_box", action_mode="residual", object_servo=bad)


def test_grasp_palm_offset_makes_the_replayed_mug_lift_and_rejects_bad_values(data_dir):
    """The served, slowed replay of the mug lifts it 2-3 cm: the fingers slide down its side as the
    hand rises. With the palm pressed 12 cm further along +y, 6 cm higher and 3.75 cm along -x
    over the manipulation phase (`grasp_palm_offset`, what `vividex grasp-search` finds), the
    same zero-residual replay lifts it over 10 cm and ends it within 3 cm of the goal; through the
    pre-grasp the root slides move as without it (docs/results.md, "Session 28")."""
    kw = dict(mode="test", stage=2, action_mode="residual", residual_scale=0.3, grasp_squeeze=1.0,
              hand_init="reference", sim={"timestep": 0.005, "substeps": 5}, tail_ease_steps=8,
              fit_root_in_range=True, approach_slowdown=3.0, approach_open=0.35, object_servo=(4.0, 0.36),
              reward={"gate_hand_term": False, "pregrasp_contact_terminates": False, "imitation_success_err": 0.2})

    def replay(offset, seed):
        env = real_env(data_dir, "025_mug", **kw, grasp_palm_offset=offset)
        env.reset(seed=seed)
        p = env.unwrapped.episode_reference()["pregrasp_steps"]
        slides = []
        while True:
            _, _, te, tr, _ = env.step(np.zeros(30, np.float32))
            slides.append(np.asarray(env.unwrapped._task.qpos())[:3])
            if te or tr:
                return env.unwrapped.metrics(), np.array(slides), p

    for seed in (0, 1):
        plain, slides_plain, p = replay(None, seed)
        pressed, slides_pressed, _ = replay((-0.0375, 0.12, 0.06), seed)
        assert plain["max_lift"] < 0.03 and plain["SR10"] == 0.0, (seed, plain)
        assert pressed["max_lift"] > 0.1 and pressed["SR3"] == 1.0, (seed, pressed)
        np.testing.assert_array_equal(slides_pressed[:p], slides_plain[:p])
        # ARTz (world +y) is pushed towards the mug within the steps after the pre-grasp.
        assert slides_pressed[p + 5, 2] - slides_plain[p + 5, 2] > 0.02
    for bad in ((0.1, 0.0), (0.0, 0.5, 0.0), (0.0, float("inf"), 0.0), "up"):
        with pytest.raises(ValueError, match="grasp_palm_offset"):
            real_env(data_dir, "025_mug", action_mode="residual", grasp_palm_offset=bad)
    with pytest.raises(ValueError, match="grasp_palm_offset with hand 'adroit' needs action_mode 'residual'"):
        real_env(data_dir, "025_mug", grasp_palm_offset=(0.0, 0.1, 0.0))


def test_grasp_squeeze_at_lift_makes_the_replayed_mustard_bottle_and_mug_lift(data_dir):
    """Squeezed past the reference's fingers from the end of the pre-grasp (upstream's timing), the
    served, slowed replay knocks the mustard bottle over and lets the mug slide out (largest lift
    under 5 cm, SR10 0), the bottle even with the palm offset the grasp search picks for it. With the
    squeeze from the reference's lift frame on (`grasp_squeeze_at_lift`) the same zero-residual
    replays lift both; until that frame the finger targets are the unsqueezed reference's
    (docs/results.md, "Session 30")."""
    kw = dict(mode="test", stage=2, action_mode="residual", residual_scale=0.3,
              hand_init="reference", sim={"timestep": 0.005, "substeps": 5}, tail_ease_steps=8,
              fit_root_in_range=True, approach_slowdown=3.0, approach_open=0.35, object_servo=(4.0, 0.36),
              reward={"gate_hand_term": False, "pregrasp_contact_terminates": False, "imitation_success_err": 0.2})
    cases = {"006_mustard_bottle": (dict(grasp_squeeze=1.0, grasp_palm_offset=(0.0, 0.06, 0.03)), 0.05),
             "025_mug": (dict(grasp_squeeze=1.5), 0.1)}

    def replay(obj, at_lift, seed, **over):
        env = real_env(data_dir, obj, **kw, **{**cases[obj][0], **over}, grasp_squeeze_at_lift=at_lift)
        env.reset(seed=seed)
        ref = env.unwrapped.episode_reference()
        z = np.asarray(ref["object_pos"])[:, 2]
        lift_step = ref["pregrasp_steps"] - 1 + int(np.argmax(z >= z[0] + 0.01))
        qpos = []
        while True:
            _, _, te, tr, _ = env.step(np.zeros(30, np.float32))
            qpos.append(np.asarray(env.unwrapped._task.qpos()))
            if te or tr:
                return env.unwrapped.metrics(), np.array(qpos), ref["pregrasp_steps"], lift_step

    for obj, (_, lift) in cases.items():
        for seed in (0, 1):
            early, _, p, _ = replay(obj, False, seed)
            late, q_late, _, k = replay(obj, True, seed)
            _, q_none, _, _ = replay(obj, False, seed, grasp_squeeze=0.0)
            assert k > p + 5, (obj, k, p)
            assert early["max_lift"] < 0.05 and early["SR10"] == 0.0, (obj, seed, early)
            assert late["max_lift"] > lift, (obj, seed, late)
            # Step i's state follows the targets of step i: the same as unsqueezed before step k.
            np.testing.assert_array_equal(q_late[:k], q_none[:k])
            assert np.abs(q_late[k + 2] - q_none[k + 2]).max() > 0.01
    with pytest.raises(ValueError, match="grasp_squeeze_at_lift must be a bool"):
        real_env(data_dir, "025_mug", grasp_squeeze_at_lift=1)


def test_imitation_success_err_lets_a_lagging_train_episode_reach_the_hold_phase(data_dir):
    """In train mode the served replay of the can ends the episode at the end of the reference:
    the can trails the reference's 2 cm steps to the goal by over 10 cm there, past upstream's 5 cm
    imitation check. With `imitation_success_err` 0.2 m the episode runs to the horizon and
    spends its last steps in the hold phase near the goal (docs/results.md, "Session 26")."""
    kw = dict(mode="train", stage=0, action_mode="residual", residual_scale=0.3, grasp_squeeze=1.0,
              hand_init="reference", sim={"timestep": 0.005, "substeps": 5}, tail_ease_steps=8,
              fit_root_in_range=True, approach_slowdown=3.0, approach_open=0.35, object_servo=(4.0, 0.36))

    def replay(reward):
        env = real_env(data_dir, "005_tomato_soup_can", **kw,
                       reward={"gate_hand_term": False, "pregrasp_contact_terminates": False, **reward})
        env.reset(seed=0)
        stages = []
        while True:
            _, _, te, tr, info = env.step(np.zeros(30, np.float32))
            stages.append(int(info["stage"]))
            if te or tr:
                return te, len(stages), stages, info

    te, steps, stages, info = replay({})
    assert te and steps < 70 and 2 not in stages and info["object_error"] > 0.1
    te, steps, stages, info = replay({"imitation_success_err": 0.2})
    assert not te and steps == 80 and stages[-1] == 2 and info["goal_distance"] < 0.03
    with pytest.raises(ValueError, match="imitation_success_err must be positive"):
        real_env(data_dir, "005_tomato_soup_can", reward={"imitation_success_err": 0.0})


def test_object_err_scale_sets_the_object_terms_exponent_and_leaves_the_physics(data_dir):
    """reward_object = 10 exp(-s x) with x the pose error: the same replay under s = 20 and the
    default 50 gives (r20 / 10) = (r50 / 10) ** (20 / 50) at every step with contact."""
    kw = dict(mode="test", stage=0, action_mode="residual", residual_scale=0.3, grasp_squeeze=1.0,
              hand_init="reference", approach_slowdown=3.0, approach_open=0.35)
    envs = [real_env(data_dir, "005_tomato_soup_can", **kw, reward={"object_err_scale": s}) for s in (50.0, 20.0)]
    for env in envs:
        env.reset(seed=0)
    checked = 0
    for _ in range(envs[0].unwrapped.horizon):
        (o50, _, _, tr, i50), (o20, _, _, _, i20) = (env.step(np.zeros(30, np.float32)) for env in envs)
        np.testing.assert_array_equal(o50, o20)
        if i50["reward_object"] > 1e-3:
            np.testing.assert_allclose(i20["reward_object"] / 10, (i50["reward_object"] / 10) ** 0.4, rtol=1e-9)
            checked += 1
        if tr:
            break
    assert checked > 20
    with pytest.raises(ValueError, match="object_err_scale"):
        real_env(data_dir, "005_tomato_soup_can", reward={"object_err_scale": 0.0})


def test_test_mode_runs_fixed_length(data_dir):
    env = real_env(data_dir, mode="test")
    env.reset(seed=0)
    for t in range(60):
        _, _, te, tr, _ = env.step(np.zeros(30, np.float32))
        assert not te
    assert tr


def test_stage_augmentation(data_dir):
    pos = {}
    for stage in (0, 1, 2):
        env = real_env(data_dir, stage=stage)
        xs = []
        for seed in range(6):
            env.reset(seed=seed)
            ref = env.unwrapped.episode_reference()
            xs.append((ref["object_pos"][0], ref["object_quat"][0]))
        pos[stage] = xs
    assert all(abs(p[0] + 0.0625) < 1e-9 and abs(p[1]) < 1e-9 for p, _ in pos[0])
    assert all(abs(p[1]) < 1e-9 for p, _ in pos[1])
    assert len({round(float(q[3]), 6) for _, q in pos[1]}) > 1  # yaw varies
    assert len({round(float(p[1]), 6) for p, _ in pos[2]}) > 1  # y varies


@pytest.mark.parametrize("stage", [1, 2])
def test_augmented_hand_reference_is_consistent(data_dir, stage):
    """Rotated/translated root joints put the hand where the transformed keypoints are: FK of the
    episode qpos reproduces the episode jpos (pre-grasp window and manipulation, waypoints included)."""
    from vividex_envs import _vividex

    env = real_env(data_dir, stage=stage)
    bodies = ["palm", "thdistal_point", "ffdistal_point", "mfdistal_point", "rfdistal_point", "lfdistal_point"]
    for seed in range(3):
        env.reset(seed=seed)
        ref = env.unwrapped.episode_reference()
        for q, j in [(ref["pre_qpos"], ref["pre_jpos"]), (ref["qpos"], ref["jpos"])]:
            fk = _vividex.forward_kinematics(np.asarray(q), bodies, data_dir=str(data_dir))
            assert np.abs(fk - j).max() < 1e-4


def test_reference_tail_ends_at_goal(data_dir):
    env = real_env(data_dir, stage=2)
    env.reset(seed=5)
    ref = env.unwrapped.episode_reference()
    np.testing.assert_allclose(ref["object_pos"][-1], ref["goal"], atol=1e-12)
    steps = np.linalg.norm(np.diff(ref["object_pos"], axis=0), axis=1)
    assert steps[-5:].max() <= 0.02 + 1e-9


def test_eased_tail_arrives_at_rest_on_the_same_goal(data_dir):
    """tail_ease_steps: the reference decelerates over its last frames onto the upstream goal."""
    plain = real_env(data_dir, stage=2)
    eased = real_env(data_dir, stage=2, tail_ease_steps=8)
    for seed in (1, 5, 9):
        plain.reset(seed=seed)
        eased.reset(seed=seed)
        a, b = plain.unwrapped.episode_reference(), eased.unwrapped.episode_reference()
        np.testing.assert_allclose(b["goal"], a["goal"], atol=1e-12)
        np.testing.assert_allclose(b["object_pos"][-1], b["goal"], atol=1e-12)
        steps = np.linalg.norm(np.diff(b["object_pos"], axis=0), axis=1)
        assert np.all(np.diff(steps[-8:]) <= 1e-9), steps[-8:]  # slows down monotonically
        assert steps[-1] <= 0.02 / 4 + 1e-9  # arrives at a crawl, not at 2 cm per step
        assert steps.max() <= 0.02 * 10 / 9 + 1e-9  # never faster than upstream's tail
        # The pre-grasp and the start of the human part are untouched; slowing down adds frames.
        np.testing.assert_allclose(b["pre_qpos"], a["pre_qpos"], atol=1e-12)
        np.testing.assert_allclose(b["object_pos"][:5], a["object_pos"][:5], atol=1e-12)
        assert len(b["object_pos"]) > len(a["object_pos"])
    import pickle

    again = pickle.loads(pickle.dumps(eased.unwrapped))
    again.reset(seed=9)
    np.testing.assert_array_equal(again.episode_reference()["object_pos"], b["object_pos"])
    with pytest.raises(ValueError, match="tail_ease_steps"):
        real_env(data_dir, tail_ease_steps=-1)
    with pytest.raises(ValueError, match="tail_ease_steps"):
        real_env(data_dir, tail_ease_steps=31)


def test_fit_root_in_range_keeps_the_slides_in_range_and_the_hand_on_the_reference(data_dir):
    """fit_root_in_range: far goals take the moved reference past the root slides' range; the
    re-solved root keeps the slides in range and, by turning the hinges, the palm and fingertips
    within a few cm of the unclipped reference (clipping the slides leaves them up to 20 cm off).
    Frames inside the range, the fingers and the reference hand points are the upstream ones."""
    from vividex_envs import _vividex

    info = _vividex.robot_info("adroit", data_dir=str(data_dir))
    lo, hi = np.asarray(info["joint_limits"])[:6].T
    bodies = list(info["jpos_bodies"])
    plain = real_env(data_dir, obj="025_mug", stage=2, mode="test")
    fit = real_env(data_dir, obj="025_mug", stage=2, mode="test", fit_root_in_range=True)

    def hand(q):
        return _vividex.forward_kinematics(np.asarray(q), bodies, data_dir=str(data_dir))

    refit_total, worst_clip = 0, 0.0
    for seed in range(1000, 1012):  # seed 1006 goes 23 cm past the ARTx range, 1011 18 cm
        plain.reset(seed=seed)
        fit.reset(seed=seed)
        a, b = plain.unwrapped.episode_reference(), fit.unwrapped.episode_reference()
        np.testing.assert_array_equal(b["jpos"], a["jpos"])
        np.testing.assert_array_equal(b["goal"], a["goal"])
        q_a = np.concatenate([a["pre_qpos"], a["qpos"]])
        q_b = np.concatenate([b["pre_qpos"], b["qpos"]])
        np.testing.assert_array_equal(q_b[:, 6:], q_a[:, 6:])
        assert np.all((q_b[:, :6] >= lo - 1e-12) & (q_b[:, :6] <= hi + 1e-12))
        outside = np.any((q_a[:, :3] < lo[:3]) | (q_a[:, :3] > hi[:3]), axis=1)
        np.testing.assert_array_equal(q_b[~outside], q_a[~outside])
        assert b["root_fit_frames"] == outside.sum()
        refit_total += int(outside.sum())
        if outside.any():
            err = np.linalg.norm(hand(q_b[outside]) - hand(q_a[outside]), axis=-1).mean(-1)
            clipped = q_a[outside].copy()
            clipped[:, :3] = np.clip(clipped[:, :3], lo[:3], hi[:3])
            clip = np.linalg.norm(hand(clipped) - hand(q_a[outside]), axis=-1).mean(-1)
            worst_clip = max(worst_clip, clip.max())
            assert err.max() == pytest.approx(b["root_fit_error"], abs=1e-6)
            assert err.max() < 0.03, (seed, err.max())
            assert np.all(err <= 0.5 * clip + 1e-4), (seed, err, clip)
        else:
            assert b["root_fit_error"] == 0.0
        if seed == 1006:
            far = b["qpos"]
    assert refit_total > 40, refit_total
    assert worst_clip > 0.15, worst_clip
    again = pickle.loads(pickle.dumps(fit.unwrapped))
    again.reset(seed=1006)
    np.testing.assert_array_equal(again.episode_reference()["qpos"], far)
    with pytest.raises(ValueError, match="fit_root_in_range"):
        real_env(data_dir, fit_root_in_range="yes")
    with pytest.raises(ValueError, match="fit_root_in_range"):
        gym.make(ENV_ID, data_dir=str(data_dir), hand="allegro", fit_root_in_range=True)


def test_residual_reference_actions_are_zero(data_dir):
    env = real_env(data_dir, action_mode="residual")
    env.reset(seed=0)
    acts = env.unwrapped.reference_actions()
    assert np.abs(acts).max() < 1e-9


def test_grasp_squeeze_flexes_reference_fingers_in_manipulation(data_dir):
    from vividex_envs import _vividex

    names = _vividex.Simulator(data_dir=str(data_dir)).joint_names
    plain = real_env(data_dir, mode="test")
    squeezed = real_env(data_dir, mode="test", grasp_squeeze=0.5)
    plain.reset(seed=0)
    squeezed.reset(seed=0)
    a, b = plain.unwrapped.reference_actions(), squeezed.unwrapped.reference_actions()
    p = plain.unwrapped.episode_reference()["pregrasp_steps"]
    np.testing.assert_array_equal(a[: p - 1], b[: p - 1])  # pre-grasp untouched
    ffj2, thj0 = names.index("FFJ2"), names.index("THJ0")
    assert np.all(b[p:, ffj2] >= a[p:, ffj2]) and np.any(b[p:, ffj2] > a[p:, ffj2])
    assert np.all(b[p:, thj0] <= a[p:, thj0])
    res = real_env(data_dir, action_mode="residual", grasp_squeeze=1.0)
    res.reset(seed=0)
    assert np.abs(res.unwrapped.reference_actions()).max() < 1e-9  # residual 0 = squeezed reference
    with pytest.raises(ValueError, match="grasp_squeeze"):
        real_env(data_dir, grasp_squeeze=float("nan"))


def test_hand_init_reference_starts_at_the_pregrasp_window(data_dir):
    zero = real_env(data_dir, mode="test").unwrapped
    ref = real_env(data_dir, mode="test", hand_init="reference").unwrapped
    zero.reset(seed=3)
    ref.reset(seed=3)
    np.testing.assert_array_equal(zero._task.qpos(), np.zeros(30))
    start = ref.episode_reference()["pre_qpos"][0]
    assert np.abs(start[:6]).max() > 0.05  # the window does not start at qpos = 0
    np.testing.assert_allclose(ref._task.qpos(), start, atol=1e-6)
    # Same augmentation draws whatever the start.
    np.testing.assert_array_equal(zero.episode_reference()["goal"], ref.episode_reference()["goal"])
    clone = pickle.loads(pickle.dumps(ref))
    clone.reset(seed=3)
    np.testing.assert_allclose(clone._task.qpos(), start, atol=1e-6)
    with pytest.raises(UnknownNameError, match="hand_init"):
        real_env(data_dir, hand_init="table")


def test_pickle_round_trip(data_dir):
    env = real_env(data_dir).unwrapped
    clone = pickle.loads(pickle.dumps(env))
    a, _ = env.reset(seed=2)
    b, _ = clone.reset(seed=2)
    np.testing.assert_array_equal(a, b)


def test_bad_actions_raise(data_dir):
    env = real_env(data_dir)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(30,\)"):
        env.step(np.zeros(29, np.float32))
    a = np.zeros(30, np.float32)
    a[3] = np.nan
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(a)
    a[3] = np.inf
    with pytest.raises(ValueError):
        env.unwrapped._task.step(a.astype(np.float64))


def test_bad_trajectory_inputs(data_dir, tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.npz"):
        gym.make(ENV_ID, trajectory=str(tmp_path / "missing.npz"))
    # A trajectory without 'robot_jpos'.
    t = np.load(traj_path(data_dir, PROTOCOL1["006_mustard_bottle"]))
    arrays = {k: t[k] for k in t.files if k != "robot_jpos"}
    bad = tmp_path / "no_jpos.npz"
    np.savez(bad, **arrays)
    with pytest.raises(VividexDataError, match=r"no_jpos.npz.*robot_jpos"):
        gym.make(ENV_ID, trajectory=str(bad), data_dir=str(data_dir))
    # Non-unit quaternions.
    arrays = {k: t[k] for k in t.files}
    arrays["object_orientation"] = arrays["object_orientation"] * 2
    bad = tmp_path / "bad_quat.npz"
    np.savez(bad, **arrays)
    with pytest.raises(VividexDataError, match="object_orientation.*norm"):
        gym.make(ENV_ID, trajectory=str(bad), data_dir=str(data_dir))
    # Wrong shape.
    arrays = {k: t[k] for k in t.files}
    arrays["object_translation"] = arrays["object_translation"][:, :2]
    bad = tmp_path / "bad_shape.npz"
    np.savez(bad, **arrays)
    with pytest.raises(VividexDataError, match="object_translation.*shape"):
        gym.make(ENV_ID, trajectory=str(bad), data_dir=str(data_dir))
    with pytest.raises(UnknownNameError, match="trajectory 'ycb-nothing'"):
        gym.make(ENV_ID, trajectory="ycb-nothing", data_dir=str(data_dir))


def test_bad_arguments():
    with pytest.raises(UnknownNameError, match="known: .*mustard_bottle"):
        gym.make(ENV_ID, object="rubber_duck")
    with pytest.raises(ValueError, match="mode"):
        gym.make(ENV_ID, mode="eval")
    with pytest.raises(ValueError, match="stage"):
        gym.make(ENV_ID, stage=3)
    with pytest.raises(UnknownNameError, match="action_mode"):
        gym.make(ENV_ID, action_mode="delta")
    with pytest.raises(FileNotFoundError, match="VIVIDEX_DATA|data_dir"):
        gym.make(ENV_ID, data_dir="/nonexistent/vividex")


def test_1e5_random_steps_stay_finite(data_dir):
    """10^5 random steps across the five objects (and the built-in default): no NaN, no crash."""
    total = 0
    rng = np.random.default_rng(0)
    configs = [dict(data_dir=str(data_dir), trajectory=s) for s in PROTOCOL1.values()] + [dict()]
    per = 100_000 // len(configs) // 8 + 1
    for kw in configs:
        batch = make_batch(8, seed=0, num_threads=2, stage=2, **kw)
        obs = batch.reset(None)
        assert np.all(np.isfinite(obs))
        for _ in range(per):
            obs, rew, te, tr, fin, _ = batch.step(rng.uniform(-1, 1, (8, 30)))
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew)) and np.all(np.isfinite(fin))
            total += 8
    assert total >= 100_000


@pytest.mark.parametrize("obj, seeds", [("005_tomato_soup_can", (0, 1, 2)), ("052_extra_large_clamp", (1, 2, 3)),
                                        ("025_mug", (0, 1, 2)), ("006_mustard_bottle", (0, 1, 2))])
def test_committed_policies_trained_from_scratch_lift_and_end_within_3cm(data_dir, obj, seeds):
    """The committed tomato soup can, large clamp, mug and mustard bottle policies are from-scratch
    runs of ``examples/servo_from_scratch.sh`` (no ``init_from``; 0.5, 0.5, 0.2 and 0.6 M steps:
    19, 30, 22 and 29 min on one core, the mug's and the bottle's with the grasp search,
    ``GRASP=1``, the bottle's also with ``AT_LIFT=1``; docs/results.md, "Session 27", "Session 28"
    and "Session 30"): in their own env kwargs (object servo on) each lifts its object over 8 cm
    and ends it within 3 cm of the goal on three stage 2 test seeds (the clamp's seed 0 is one of
    the 10 % of seeds 0-99 that end more than 3 cm away)."""
    from pathlib import Path

    from stable_baselines3 import PPO

    from vividex_envs.rl.evaluate import load_policy_metadata

    policy = Path(__file__).parent.parent / "policies/relocate" / f"{PROTOCOL1[obj]}.zip"
    meta = load_policy_metadata(policy)
    assert "init_from" not in meta and meta["num_timesteps"] <= 600_064
    assert meta["env_kwargs"]["object_servo"] == [4.0, 0.36]
    # The mug's and the bottle's replayed grasps do not hold: their runs added the grasp search's
    # palm offset, the bottle's also the squeeze from the reference's lift frame.
    assert ("grasp_palm_offset" in meta["env_kwargs"]) == (obj in ("025_mug", "006_mustard_bottle"))
    assert meta["env_kwargs"].get("grasp_squeeze_at_lift", False) == (obj == "006_mustard_bottle")
    env = gym.make(ENV_ID, data_dir=str(data_dir), mode="test", stage=2, **meta["env_kwargs"])
    model = PPO.load(policy, device="cpu")
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        while True:
            obs, _, te, tr, info = env.step(np.clip(model.predict(obs, deterministic=True)[0], -1, 1))
            if te or tr:
                break
        m = env.unwrapped.metrics()
        assert m["max_lift"] > 0.08 and m["final_goal_distance"] < 0.03, (seed, m)
