"""Point-cloud observations and RGB rendering (docs/pointcloud.md): geometry, frames, seeding, crop,
spaces, the vector env and bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vividex_envs  # noqa: F401  (registers the env)
from vividex_envs import UnknownNameError
from vividex_envs.envs.relocate import RelocateEnv

from conftest import PROTOCOL1, traj_path

#: Upstream table crop (spec section 5).
CROP_Z = 0.0012


def make(obs_mode="pointcloud", point_cloud=None, **kw) -> RelocateEnv:
    return RelocateEnv(obs_mode=obs_mode, point_cloud=point_cloud, **kw)


def quat_to_matrix(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def read_obj(path):
    v, f = [], []
    for line in open(path):
        if line.startswith("v "):
            v.append([float(t) for t in line.split()[1:4]])
        elif line.startswith("f "):
            idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
            f.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    return np.asarray(v), np.asarray(f)


def point_triangle_distance(p, a, b, c):
    """Distance from points p (P, 3) to triangles (T, 3) x 3: (P, T) (Ericson, Real-Time Collision Detection 5.1.5)."""
    p = p[:, None, :]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = p - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = p - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        closest = a + ab * v[..., None] + ac * w[..., None]  # interior
        # edges
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    cases = [
        ((d1 <= 0) & (d2 <= 0), np.broadcast_to(a, closest.shape)),
        ((d3 >= 0) & (d4 <= d3), np.broadcast_to(b, closest.shape)),
        ((d6 >= 0) & (d5 <= d6), np.broadcast_to(c, closest.shape)),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[..., None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[..., None]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + (c - b) * t_bc[..., None]),
    ]
    out = closest.copy()
    done = np.zeros(out.shape[:2], bool)
    for mask, val in cases:
        m = mask & ~done
        out[m] = val[m]
        done |= m
    return np.linalg.norm(out - p, axis=-1)


def test_spaces_shapes_and_dtypes_per_mode_and_frame():
    env = make("pointcloud", {"num_points": 512})
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"agent_pos", "point_cloud"}
    assert obs["agent_pos"].shape == (60,) and obs["agent_pos"].dtype == np.float32
    assert obs["point_cloud"].shape == (512, 3) and obs["point_cloud"].dtype == np.float32
    assert env.observation_space.contains(obs)
    # agent_pos is proprioception only: joint positions then velocities, no object state
    np.testing.assert_allclose(obs["agent_pos"][:30], env._task.qpos(), atol=1e-6)
    for frame, channels in [("world", 3), ("target", 6), ("hand", 21), ("all", 24)]:
        env = make("state+pointcloud", {"num_points": 2048, "frame": frame})
        obs, _ = env.reset(seed=1)
        assert obs["state"].shape == (346,)
        assert obs["point_cloud"].shape == (2048, channels)
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
    env = make("state")
    obs, _ = env.reset(seed=0)
    assert isinstance(obs, np.ndarray) and obs.shape == (346,)


def test_check_env_passes_with_the_dict_observation():
    check_env(make("pointcloud", {"num_points": 512, "frame": "all"}, render_mode="rgb_array"), skip_render_check=False)


def test_target_and_hand_channels_are_the_frames_of_the_spec():
    env = make("pointcloud", {"num_points": 512, "frame": "all"})
    obs, _ = env.reset(seed=2)
    pc = obs["point_cloud"].astype(np.float64)
    goal = env._task.goal()
    np.testing.assert_allclose(pc[:, 3:6], pc[:, :3] - goal, atol=1e-5)
    # palm frame: R^T (p - t) keeps distances between points
    d_world = np.linalg.norm(pc[0, :3] - pc[1:, :3], axis=1)
    for k in range(6):
        q = pc[:, 6 + 3 * k: 9 + 3 * k]
        np.testing.assert_allclose(np.linalg.norm(q[0] - q[1:], axis=1), d_world, atol=1e-4)


@pytest.mark.parametrize("mesh_error, bound", [(None, 0.001), (0.0, 0.0001)])
def test_object_points_lie_on_its_visual_mesh(data_dir, mesh_error, bound):
    """Points lie on the exact scan: the default decimation (mesh_error 0.5 mm) keeps them within
    1 mm of it (0.65 mm measured), and without decimation they lie on its triangles (float32 round-off)."""
    seq = PROTOCOL1["006_mustard_bottle"]
    opts = {"num_points": 2048} if mesh_error is None else {"num_points": 2048, "mesh_error": mesh_error}
    env = make("pointcloud", opts, data_dir=data_dir, trajectory=traj_path(data_dir, seq), stage=2)
    _, info = env.reset(seed=4)
    pts, src = env.fused_point_cloud()
    obj = pts[src == 0].astype(np.float64)
    assert len(obj) > 1000, len(obj)
    verts, faces = read_obj(data_dir / "ycb" / "006_mustard_bottle" / "textured.obj")
    world = verts @ quat_to_matrix(info["object_quat"]).T + info["object_pos"]
    a, b, c = (world[faces[:, k]] for k in range(3))
    keep = np.linalg.norm(np.cross(b - a, c - a), axis=1) > 1e-12  # the scan has a few degenerate faces
    a, b, c = a[keep], b[keep], c[keep]
    sample = obj[np.random.default_rng(0).choice(len(obj), 150, replace=False)]
    dist = np.concatenate([point_triangle_distance(s, a, b, c).min(1) for s in np.array_split(sample, 15)])
    print(f"mesh_error {mesh_error}: max distance to the exact mesh {dist.max() * 1e3:.3f} mm")
    assert dist.max() < bound, f"max distance to the mesh {dist.max() * 1e3:.3f} mm"
    assert (env.point_cloud_sources() == 0).sum() > 100


def test_points_in_the_palm_frame_move_with_the_hand():
    """A pure root translation moves the hand's world points but not their palm-frame coordinates."""
    env = make("pointcloud", {"num_points": 100_000, "frame": "hand"}, mode="test")
    from vividex_envs import _vividex

    sim = _vividex.Simulator(gym_adroit_xml=env._kwargs["gym_adroit_xml"], data_dir=env._kwargs["data_dir"])
    lo, hi = np.array(sim.ctrl_ranges).T
    hold = 2 * (0.0 - lo) / (hi - lo) - 1  # absolute action that holds qpos = 0
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(hold)
    before = obs["point_cloud"][env.point_cloud_sources() == 1]
    moved = hold.copy()
    moved[0] = 2 * (-0.08 - lo[0]) / (hi[0] - lo[0]) - 1  # ARTx = -8 cm: world +x
    for _ in range(25):
        obs, *_ = env.step(moved)
    after = obs["point_cloud"][env.point_cloud_sources() == 1]
    assert len(before) > 1000 and len(after) > 1000
    from scipy.spatial import cKDTree

    world_nn = cKDTree(before[:, :3]).query(after[:, :3])[0]
    palm_nn = cKDTree(before[:, 3:6]).query(after[:, 3:6])[0]
    assert np.median(world_nn) > 0.02, np.median(world_nn)
    assert np.median(palm_nn) < 0.003, np.median(palm_nn)


def test_sampling_is_seeded():
    for sampling in ("uniform", "fps"):
        env = make("pointcloud", {"num_points": 512, "sampling": sampling, "depth_noise": 0.001})
        a = env.reset(seed=11)[0]["point_cloud"]
        b = env.reset(seed=11)[0]["point_cloud"]
        c = env.reset(seed=12)[0]["point_cloud"]
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)
        other = make("pointcloud", {"num_points": 512, "sampling": sampling, "depth_noise": 0.001})
        np.testing.assert_array_equal(other.reset(seed=11)[0]["point_cloud"], a)


def test_farthest_point_sampling_spreads_the_points():
    uni = make("pointcloud", {"num_points": 256}).reset(seed=3)[0]["point_cloud"]
    fps = make("pointcloud", {"num_points": 256, "sampling": "fps"}).reset(seed=3)[0]["point_cloud"]

    def min_spacing(p):
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        return d.min(1).mean()

    assert min_spacing(fps) > 1.5 * min_spacing(uni)


def test_no_table_or_marker_points_and_padding():
    env = make("pointcloud", {"num_points": 100_000})
    obs, _ = env.reset(seed=5)
    pc = obs["point_cloud"]
    valid = env._task.point_cloud_valid_points
    assert 1000 < valid < 100_000
    real, pad = pc[:valid], pc[valid:]
    assert (real[:, 2] > CROP_Z).all()
    assert (np.linalg.norm(real - env._task.goal(), axis=1) > 0.02).all(), "goal marker seen"
    np.testing.assert_array_equal(pad, 1.0)
    assert (env.point_cloud_sources()[valid:] == 255).all()
    # the marker is in view of the cameras: the RGB image shows it
    with_marker = env.render_rgb(128, 128, "front")
    without = env.render_rgb(128, 128, "front", show_marker=False)
    assert (with_marker != without).any()
    # with the crop off, the table still yields no points: it is never drawn into the depth views
    env = make("pointcloud", {"num_points": 100_000, "crop_z_min": -1.0, "cameras": ["front"]})
    env.reset(seed=5)
    pts, src = env.fused_point_cloud()
    flat = (np.abs(pts[:, 2]) < 5e-4) & (np.linalg.norm(pts[:, :2] - env._task.episode_reference()["object_pos"][0][:2], axis=1) > 0.15)
    assert not flat.any(), "points on the table top"


def test_custom_cameras_resolution_and_collision_hand():
    cams = [{"name": "top", "pos": [0.0, 0.0, 1.0], "target": [0.0, 0.0, 0.0], "fovy": 60}]
    env = make("pointcloud", {"num_points": 512, "cameras": cams, "resolution": 64, "hand_geometry": "collision"})
    obs, _ = env.reset(seed=0)
    assert obs["point_cloud"].shape == (512, 3)
    big = make("pointcloud", {"num_points": 100_000, "resolution": [128, 96]})
    big.reset(seed=0)
    small = make("pointcloud", {"num_points": 100_000, "resolution": 64})
    small.reset(seed=0)
    assert big._task.point_cloud_valid_points > 2 * small._task.point_cloud_valid_points


def test_rgb_render_mode():
    env = make("state", render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50
    # the mustard stand-in is yellow: some pixels are clearly yellow
    r, g, b = img[..., 0].astype(int), img[..., 1].astype(int), img[..., 2].astype(int)
    assert ((r > 150) & (g > 120) & (b < 90)).sum() > 30
    assert make("state").render() is None


def test_vector_env_returns_batched_dicts():
    envs = gym.make_vec("ViViDex-Relocate-v0", num_envs=2, obs_mode="pointcloud", point_cloud={"num_points": 512})
    obs, _ = envs.reset(seed=7)
    assert obs["point_cloud"].shape == (2, 512, 3) and obs["agent_pos"].shape == (2, 60)
    assert envs.observation_space.contains(obs)
    single = make("pointcloud", {"num_points": 512})
    np.testing.assert_array_equal(single.reset(seed=8)[0]["point_cloud"], obs["point_cloud"][1])
    for _ in range(3):
        obs, rew, term, trunc, infos = envs.step(envs.action_space.sample())
    assert obs["point_cloud"].dtype == np.float32
    done = False
    for _ in range(70):
        obs, rew, term, trunc, infos = envs.step(envs.action_space.sample())
        if (term | trunc).any():
            done = True
            fo = infos["final_obs"]
            assert fo["point_cloud"].shape == (2, 512, 3)
            assert np.isnan(fo["point_cloud"][~(term | trunc)]).all()
            break
    assert done


def test_bad_point_cloud_options_name_the_key():
    with pytest.raises(UnknownNameError, match="num_pointz"):
        make("pointcloud", {"num_pointz": 5})
    with pytest.raises(UnknownNameError, match="hand_frame"):
        make("pointcloud", {"frame": "hand_frame"})
    with pytest.raises(ValueError, match="num_points"):
        make("pointcloud", {"num_points": 0})
    with pytest.raises(ValueError, match="obs_mode"):
        make("pixels")
    with pytest.raises(ValueError, match="quat"):
        make("pointcloud", {"cameras": [{"pos": [0, 0, 1]}]})
    with pytest.raises(UnknownNameError, match="top"):
        make("pointcloud", {"cameras": ["top"]})
    with pytest.raises(ValueError, match="render_mode"):
        make("state", render_mode="human")


def test_pickle_keeps_the_observation_mode():
    import pickle

    env = make("pointcloud", {"num_points": 512, "frame": "target"})
    clone = pickle.loads(pickle.dumps(env))
    assert clone.observation_space == env.observation_space
    np.testing.assert_array_equal(clone.reset(seed=1)[0]["point_cloud"], env.reset(seed=1)[0]["point_cloud"])


def test_vividex_render_writes_a_video(tmp_path):
    from vividex_envs.cli import main

    out = tmp_path / "episode.gif"
    assert main(["render", "reference", "--out", str(out), "--size", "64", "48", "--camera", "front"]) == 0
    import imageio.v2 as imageio

    frames = imageio.mimread(out)
    assert len(frames) == 61 and frames[0].shape[:2] == (48, 64)
    assert main(["render", "reference", "--out", str(tmp_path / "x.avi")]) == 2
