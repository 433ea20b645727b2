"""``ViViDex-Relocate-v0(hand="allegro")``: the UR5 + Allegro in the SAPIEN scene ([SP]), on the real data.

Spaces and gymnasium's checker, determinism, the reference replay (what the zero-residual replay
does, and the 4-step look-ahead replay that lifts), the two rewards, the vector env, a tiny PPO
run through ``train()``, and the errors.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import vividex_envs  # noqa: F401  (registers the envs)
from vividex_envs import _vividex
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


def test_same_seed_same_episode(data_dir):
    def run(seed):
        env = allegro(data_dir, stage=2, reward={"variant": "sapien"}, mode="test")
        obs = [env.reset(seed=seed)[0]]
        rng = np.random.default_rng(0)
        for _ in range(20):
            obs.append(env.step(rng.uniform(-0.5, 0.5, 22).astype(np.float32))[0])
        return np.stack(obs)

    a, b = run(5), run(5)
    assert np.array_equal(a.view(np.uint32), b.view(np.uint32))
    # Stage 2 moves and turns the object with the seed.
    assert not np.array_equal(a[0], run(6)[0])


def replay(data_dir, obj, lookahead=None):
    """Relative actions around the reference (bounds 1 rad / the full finger half range).

    ``lookahead=None``: zero actions, i.e. the reference itself. ``lookahead=k``: the arm targets
    the reference k steps ahead (the arm drives, 2e5 Nm/rad against 4e4 Nms/rad damping towards
    zero velocity, lag by damping / stiffness = 0.2 s = 4 control steps), the fingers stay open
    until 3 steps after the pre-grasp, then follow the reference grasp (as
    grasp_check.scripted_grasp_allegro: the retargeted fingers interpenetrate the object).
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
def test_lookahead_replay_lifts_to_the_goal(data_dir, obj):
    m, infos, p = replay(data_dir, obj, lookahead=4)
    # Measured: lift 10.7 / 11.1 cm, final goal distance 1.4 / 2.7 cm, E_o 0.9 / 1.9 cm.
    assert m["max_lift"] > 0.08, m
    assert m["SR10"] == 1.0 and m["E_o"] < 0.03, m
    assert infos[-1]["fingertip_contact"][:4].all()  # thumb, index, middle, ring
    assert not any(i["robot_object_contact"] for i in infos[:p])  # no touch in the pre-grasp


@pytest.mark.parametrize("obj", ["mustard_bottle", "tomato_soup_can"])
def test_zero_residual_replay_follows_the_reference_but_pushes_the_object(data_dir, obj):
    """The reference replayed as it is does not lift: the lagging palm comes in behind the
    reference and the retargeted (interpenetrating) fingers push the object away (measured: the
    mustard 12 cm, the can 61 cm, off the table)."""
    m, infos, _ = replay(data_dir, obj, lookahead=None)
    assert m["E_h"] < 0.03, m  # the fingertips follow the reference: 2.1 / 1.6 cm on average
    assert m["max_lift"] < 0.02 and m["SR10"] == 0.0, m
    moved = np.linalg.norm(infos[-1]["object_pos"][:2] - infos[0]["object_pos"][:2])
    assert moved > 0.05 and not infos[-1]["fingertip_contact"].any()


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
    with pytest.raises(ValueError, match="state observation only"):
        allegro(data_dir, obs_mode="pointcloud")
    for env_id in ("ViViDex-Pour-v0", "ViViDex-PlaceInside-v0"):
        with pytest.raises(ValueError, match="relocate task only"):
            gym.make(env_id, hand="allegro", data_dir=data_dir)
    with pytest.raises(ValueError, match="allegro"):
        gym.make(ENV_ID, data_dir=data_dir, reward={"variant": "sapien"})
    with pytest.raises(ValueError, match="variant"):
        allegro(data_dir, reward={"variant": "physx"})
    with pytest.raises(FileNotFoundError, match="trajectory"):
        allegro(data_dir, trajectory="/nonexistent/file.npz")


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
