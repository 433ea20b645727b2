"""ViViDex-Pour-v0 and ViViDex-PlaceInside-v0: API, defaults, success in info, tail retargeting,
options and errors. The physics checks (particles rest in the mug, a scripted tilt pours them into
the tank, the banana's volume fraction in the mug, 10^5 random steps) are Rust tests in
``rust/core/tests/pour_place.rs`` (cheaper there)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vividex_envs  # noqa: F401  (registers the ids)
from vividex_envs import UnknownNameError, _vividex
from vividex_envs.envs.pour import POUR_OBSERVATION_LAYOUT

POUR, PLACE = "ViViDex-Pour-v0", "ViViDex-PlaceInside-v0"
SEQ = {POUR: "ycb-025_mug-20200709-subject-01-20200709_150949",
       PLACE: "ycb-011_banana-20200820-subject-03-20200820_141935"}
OBJECT = {POUR: "025_mug", PLACE: "011_banana"}
HORIZON = {POUR: 100, PLACE: 80}


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def axis_quat(axis, angle):
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * np.asarray(axis, float)])


def same_rotation(a, b, tol=1e-6):
    return abs(abs(float(np.dot(a, b))) - 1.0) < tol


@pytest.mark.parametrize("env_id", [POUR, PLACE])
def test_make_without_data(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    assert obs.shape == (358,) and obs.dtype == np.float32
    assert env.unwrapped.object_id == OBJECT[env_id]
    assert "built-in" in env.unwrapped.reference_source
    assert env.unwrapped.horizon == HORIZON[env_id]
    assert info["success"] == 0.0
    # The container starts at rest where it was put: its 12 observation dims are zero.
    np.testing.assert_allclose(obs[346:], 0.0, atol=1e-6)


def test_observation_layout_documents_358_dims():
    assert sum(n for _, n in POUR_OBSERVATION_LAYOUT) == 358


@pytest.mark.parametrize("env_id", [POUR, PLACE])
def test_gymnasium_check_env_default(env_id):
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", [POUR, PLACE])
def test_real_sequence_by_default_and_check_env(env_id, data_dir):
    env = gym.make(env_id, data_dir=str(data_dir))
    assert SEQ[env_id] in env.unwrapped.reference_source
    assert env.unwrapped.object_id == OBJECT[env_id]
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", [POUR, PLACE])
def test_success_every_step_and_at_the_end(env_id):
    env = gym.make(env_id, mode="test", action_mode="residual")
    env.reset(seed=2)
    steps = 0
    for a in env.unwrapped.reference_actions():
        obs, r, te, tr, info = env.step(a)
        steps += 1
        assert 0.0 <= info["success"] <= 1.0 and np.isfinite(r) and np.all(np.isfinite(obs))
        if te or tr:
            break
    assert tr and steps == HORIZON[env_id]
    assert info["episode_metrics"]["success"] == info["success"]


def test_pour_tail_tilts_the_mug_over_the_tank(data_dir):
    env = gym.make(POUR, data_dir=str(data_dir), stage=2)
    env.reset(seed=5)
    ref = env.unwrapped.episode_reference()
    pos, quat = ref["object_pos"], ref["object_quat"]
    lift = pos[:, 2] - pos[0, 2]
    key = int(np.flatnonzero(lift > 0.12)[0])  # truncation frame (kept)
    np.testing.assert_allclose(ref["goal"], [-0.025, -0.1, pos[key, 2]], atol=1e-9)
    np.testing.assert_allclose(pos[-1], ref["goal"], atol=1e-9)
    assert same_rotation(quat[-1], quat_mul(axis_quat([0, 1, 0], -2 * np.pi / 3), quat[key]))
    steps = np.linalg.norm(np.diff(pos[key:-1], axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.02, atol=1e-9)


def test_place_tail_turns_and_descends_into_the_mug(data_dir):
    env = gym.make(PLACE, data_dir=str(data_dir), stage=2)
    env.reset(seed=5)
    ref = env.unwrapped.episode_reference()
    pos, quat = ref["object_pos"], ref["object_quat"]
    key = int(np.flatnonzero(pos[:, 2] - pos[0, 2] > 0.24)[0])
    descent = np.diff(pos[-9:], axis=0)
    np.testing.assert_allclose(descent, np.tile([0, 0, -0.02], (8, 1)), atol=1e-9)
    np.testing.assert_allclose(pos[-1], ref["goal"], atol=1e-9)
    turned = quat_mul(axis_quat([1, 0, 0], -np.pi / 2), quat[key])
    assert all(same_rotation(q, turned) for q in quat[-9:])
    # The waypoints head for (0, -0.02) at the keyframe height; the descent starts within 2 cm of it.
    assert np.linalg.norm(pos[-9] - [0.0, -0.02, pos[key, 2]]) < 0.02


def test_pour_particle_options_and_errors():
    env = gym.make(POUR, particle_count=300, particle_radius=0.004)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (358,)
    with pytest.raises(ValueError, match="do not fit"):
        gym.make(POUR, particle_count=400)
    with pytest.raises(ValueError, match="particle_radius"):
        gym.make(POUR, particle_radius=0.5)
    with pytest.raises(ValueError, match="025_mug"):
        gym.make(POUR, object="banana")
    kw = vividex_envs.envs.relocate.env_kwargs(None, None, None, "train", None, "absolute", None, None, None)
    with pytest.raises(ValueError, match="options of 'pour'"):
        _vividex.TaskEnv(**dict(kw, task_options={"particle_count": 3}))
    with pytest.raises(UnknownNameError, match="place_inside"):
        _vividex.TaskEnv(**dict(kw, task="stack"))
    with pytest.raises(UnknownNameError, match="particle_count"):
        _vividex.TaskEnv(**dict(kw, task="pour", task_options={"particles": 3}))


def test_same_seed_same_pour_episode():
    def run():
        env = gym.make(POUR, stage=2)
        rng = np.random.default_rng(0)
        out = [env.reset(seed=3)[0]]
        for _ in range(20):
            out.append(env.step(rng.uniform(-1, 1, 30).astype(np.float32))[0])
        return np.stack(out)
    np.testing.assert_array_equal(run(), run())


@pytest.mark.parametrize("env_id", [POUR, PLACE])
def test_vector_env_and_pickle(env_id):
    venv = gym.make_vec(env_id, num_envs=2)
    assert type(venv).__name__.endswith("VectorEnv") and type(venv).__name__ != "RelocateVectorEnv"
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 358)
    obs, rew, te, tr, info = venv.step(np.zeros((2, 30), np.float32))
    assert info["success"].shape == (2,) and np.all(np.isfinite(obs))
    env = gym.make(env_id).unwrapped
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(clone.reset(seed=1)[0], env.reset(seed=1)[0])


@pytest.mark.parametrize("env_id", ["ViViDex-Pour-v0", "ViViDex-PlaceInside-v0"])
def test_point_cloud_and_render_modes_on_container_tasks(env_id):
    import pickle

    env = gym.make(env_id, obs_mode="state+pointcloud", render_mode="rgb_array")
    obs, _ = env.reset(seed=1)
    assert obs["state"].shape == (358,) and obs["agent_pos"].shape == (60,)
    assert obs["point_cloud"].shape == (2048, 3) and obs["point_cloud"].dtype == np.float32
    assert env.observation_space.contains(obs)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8 and frame.std() > 1.0
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    again, _ = clone.reset(seed=1)
    np.testing.assert_array_equal(again["point_cloud"], obs["point_cloud"])


def test_place_reference_is_within_the_root_slide_ranges(data_dir):
    """The banana reference asks for ARTy up to 0.6 m and ARTz up to 0.81 m (the model allows
    0.2 and 0.5): the place task widens the root slides so that the hand can follow it. Started
    on the reference, the hand is on the pre-grasp path: the first pre-grasp reward is close to
    its maximum of 10 (it was 0.01 with the model's ranges: the clipped servos threw the hand)."""
    env = gym.make(PLACE, data_dir=data_dir, mode="train", hand_init="reference", action_mode="residual").unwrapped
    sim = _vividex.Simulator(data_dir=str(data_dir))
    model_ranges = np.asarray(sim.joint_ranges)[:3]
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for stage in (0, 1, 2):
        env._task.set_stage(stage)
        for seed in range(10):
            env.reset(seed=seed)
            ref = env._task.episode_reference()
            q = np.concatenate([np.asarray(ref["pre_qpos"]), np.asarray(ref["qpos"])])[:, :3]
            lo, hi = np.minimum(lo, q.min(0)), np.maximum(hi, q.max(0))
    assert hi[1] > model_ranges[1, 1] + 0.2 and hi[2] > model_ranges[2, 1] + 0.2  # the reason for the widening
    env._task.set_stage(0)
    env.reset(seed=0)
    q0 = env._task.qpos()[:3]
    ref0 = np.asarray(env._task.episode_reference()["pre_qpos"])[0, :3]
    np.testing.assert_allclose(q0, ref0, atol=1e-9)
    _, r, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert r > 9.0, r
