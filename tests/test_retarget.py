"""Retargeting (the paper's Eq. 1) and robot kinematics on real references.

Real data: the Adroit references of ``trajectories/ycb`` store ``robot_jpos`` (palm + 5 fingertip
points) from their own ``robot_qpos``; we use those positions as targets.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vividex_envs  # noqa: F401  (registers the env)
from vividex_envs import UnknownNameError, _vividex, kinematics
from vividex_envs.retarget import hand_table, load_dexycb_labels, matrix_to_wxyz, retarget, retarget_dexycb

from conftest import PROTOCOL1, traj_path

SEQS = [PROTOCOL1["006_mustard_bottle"], PROTOCOL1["005_tomato_soup_can"], PROTOCOL1["025_mug"]]

#: Smoothness bound: no joint moves more than this (rad for hinges, m for slides) between two
#: consecutive 25 ms frames (12 rad/s); the source references themselves jump up to 0.38.
MAX_FRAME_JUMP = 0.3

#: A "human" hand built from the Adroit bodies for every MANO joint (world positions by FK):
#: wrist, thumb CMC/MCP/IP/tip, then MCP/PIP/DIP/tip of index, middle, ring, little.
MANO_FROM_ADROIT = [
    "wrist_point",
    "thknuckle_point", "thmiddle_point", "thdistal", "thdistal_point",
    "ffknuckle_point", "ffmiddle_point", "ffdistal", "ffdistal_point",
    "mfknuckle_point", "mfmiddle_point", "mfdistal", "mfdistal_point",
    "rfknuckle_point", "rfmiddle_point", "rfdistal", "rfdistal_point",
    "lfknuckle_point", "lfmiddle_point", "lfdistal", "lfdistal_point",
]


def load(data_dir, seq):
    with np.load(traj_path(data_dir, seq)) as d:
        return {k: d[k] for k in d.files}


def human_demo(data_dir, seq):
    """(joint_3d (T, 21, 3), pose_y (T, 3, 4)) of a hand shaped like Adroit moving like the reference."""
    t = load(data_dir, seq)
    pos = kinematics.forward("adroit", t["robot_qpos"].astype(np.float64), MANO_FROM_ADROIT, data_dir=data_dir)
    joints = np.stack([pos[n] for n in MANO_FROM_ADROIT], axis=1)
    w, x, y, z = t["object_orientation"].T
    rot = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)
    pose = np.concatenate([rot, t["object_translation"][:, :, None]], axis=2)
    return t, joints, pose


def assert_within_limits(q, data_dir, robot="adroit"):
    lim = kinematics.robot_info(robot, data_dir=data_dir)["joint_limits"]
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])


def test_forward_matches_stored_robot_jpos(data_dir):
    t = load(data_dir, SEQS[0])
    bodies = kinematics.robot_info("adroit", data_dir=data_dir)["jpos_bodies"]
    pos = kinematics.forward("adroit", t["robot_qpos"], bodies, data_dir=data_dir)
    assert set(pos) == set(bodies) and pos["palm"].shape == (t["length"], 3)
    got = np.stack([pos[b] for b in bodies], axis=1)
    assert np.abs(got - t["robot_jpos"]).max() < 1e-6
    one = kinematics.forward("adroit", t["robot_qpos"][0], ["palm"], data_dir=data_dir)
    assert one["palm"].shape == (3,)


@pytest.mark.parametrize("seq", SEQS)
def test_retarget_reproduces_real_keypoints(data_dir, seq):
    t = load(data_dir, seq)
    info = kinematics.robot_info("adroit", data_dir=data_dir)
    q, extra = retarget("adroit", info["jpos_bodies"], t["robot_jpos"], data_dir=data_dir, return_info=True)
    assert q.shape == (t["length"], 30) and np.all(np.isfinite(q))
    # Independent check of the reported error through forward kinematics.
    pos = kinematics.forward("adroit", q, info["jpos_bodies"], data_dir=data_dir)
    err = np.linalg.norm(np.stack([pos[b] for b in info["jpos_bodies"]], 1) - t["robot_jpos"], axis=2).mean(1)
    np.testing.assert_allclose(err, extra["keypoint_error"], atol=1e-9)
    assert err.mean() <= 0.005, f"mean keypoint error {err.mean() * 1e3:.2f} mm"
    assert np.median(err) <= 0.003
    jump = np.abs(np.diff(q, axis=0)).max()
    assert jump <= MAX_FRAME_JUMP, f"frame-to-frame jump {jump:.3f}"
    assert jump <= np.abs(np.diff(t["robot_qpos"], axis=0)).max()
    assert_within_limits(q, data_dir)
    for leader, follower, coeff in info["couplings"]:
        i, j = info["joint_names"].index(leader), info["joint_names"].index(follower)
        np.testing.assert_allclose(q[:, j], coeff * q[:, i], atol=1e-12)


def test_first_frame_is_anchored_to_mean_of_limits(data_dir):
    """Eq. 1's q_{-1} is the mean of the limits: a larger alpha keeps frame 0 nearer to it."""
    t = load(data_dir, SEQS[0])
    links = kinematics.robot_info("adroit", data_dir=data_dir)["jpos_bodies"]
    q0 = kinematics.robot_info("adroit", data_dir=data_dir)["initial_qpos"]
    near = retarget("adroit", links, t["robot_jpos"][:1], alpha=1.0, data_dir=data_dir)
    far = retarget("adroit", links, t["robot_jpos"][:1], alpha=0.0, data_dir=data_dir)
    assert np.linalg.norm(near[0] - q0) < np.linalg.norm(far[0] - q0)
    # With a warm start at the true joints and alpha = 0 the fit is essentially exact.
    q, extra = retarget("adroit", links, t["robot_jpos"], alpha=0.0, q_init=t["robot_qpos"][0], data_dir=data_dir,
                        return_info=True)
    assert extra["keypoint_error"][0] < 1e-4


@pytest.mark.parametrize("scale", [0.8, 1.25])
def test_human_sized_keypoints_retarget_without_failure(data_dir, scale):
    """Hand keypoints scaled about the wrist (a smaller / larger human hand) still retarget."""
    t, joints, pose = human_demo(data_dir, SEQS[1])
    scaled = joints[:, :1] + scale * (joints - joints[:, :1])
    table = hand_table("adroit", data_dir=data_dir)
    targets = scaled[:, [m for m, _ in table]]
    q, extra = retarget("adroit", [b for _, b in table], targets, data_dir=data_dir, return_info=True)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(extra["keypoint_error"]))
    assert_within_limits(q, data_dir)
    assert np.abs(np.diff(q, axis=0)).max() <= MAX_FRAME_JUMP
    # The robot cannot match a differently sized hand exactly, but it follows it closely.
    assert extra["keypoint_error"].mean() < 0.02
    # The DexYCB helper's hand_scale undoes the scaling.
    res = retarget_dexycb(scaled, pose, t["object_name"].item(), hand_scale=1.0 / scale, data_dir=data_dir)
    assert res["keypoint_error"].mean() < 0.005


def test_dexycb_helper_writes_a_trajectory_that_runs_in_relocate(data_dir, tmp_path):
    t, joints, pose = human_demo(data_dir, SEQS[0])
    # Labels in a camera frame; camera_to_world brings them back.
    ang = 0.7
    m = np.eye(4)
    m[:3, :3] = [[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]]
    m[:3, 3] = [0.3, -0.2, 0.8]
    inv = np.linalg.inv(m)
    cam_joints = (joints @ inv[:3, :3].T + inv[:3, 3])[:, None]  # (T, 1, 21, 3) as DexYCB stores it
    cam_pose = np.concatenate(
        [np.einsum("ij,tjk->tik", inv[:3, :3], pose[:, :, :3]), (pose[:, :, 3] @ inv[:3, :3].T + inv[:3, 3])[:, :, None]],
        axis=2,
    )
    other = np.tile(np.eye(4)[:3], (len(cam_pose), 1, 1))
    two_objects = np.stack([other, cam_pose], axis=1)  # (T, 2, 3, 4): the grasped one is index 1
    labels = tmp_path / "labels.npz"
    np.savez(labels, joint_3d=cam_joints, pose_y=two_objects, camera_to_world=m)
    lab = load_dexycb_labels(labels, grasp_index=1)
    out = tmp_path / "retargeted.npz"
    res = retarget_dexycb(lab["joint_3d"], lab["pose_y"], "mustard_bottle", out=out,
                          camera_to_world=lab["camera_to_world"], data_dir=data_dir)
    assert res["keypoint_error"].mean() < 0.005
    assert len(res["links"]) == 11
    # The stored npz has the reference format and the replayed pre-grasp matches the original's.
    with np.load(out) as d:
        assert set(d.files) >= {"object_name", "robot_qpos", "robot_jpos", "object_translation",
                                "object_orientation", "length", "pregrasp_step", "SIM_SUBSTEPS", "DATA_SUBSTEPS"}
        assert d["robot_qpos"].shape == (t["length"], 30) and d["robot_qpos"].dtype == np.float32
        assert d["robot_jpos"].shape == (t["length"], 6, 3)
        np.testing.assert_allclose(d["object_translation"], t["object_translation"], atol=1e-9)
        np.testing.assert_allclose(np.abs(np.sum(d["object_orientation"] * t["object_orientation"], 1)), 1, atol=1e-9)
        assert str(d["object_name"]) == "006_mustard_bottle"
        assert abs(int(d["pregrasp_step"]) - int(t["pregrasp_step"])) <= 2
    loaded = _vividex.load_trajectory(str(out))
    assert loaded["length"] == t["length"]
    env = gym.make("ViViDex-Relocate-v0", trajectory=str(out), data_dir=str(data_dir), mode="test")
    obs, _ = env.reset(seed=0)
    steps = 0
    for a in env.unwrapped.reference_actions()[:30]:
        obs, r, te, tr, info = env.step(a.astype(np.float32))
        steps += 1
        assert np.all(np.isfinite(obs)) and np.isfinite(r)
        if te or tr:
            break
    assert steps >= 10
    env.close()


def test_matrix_to_wxyz_round_trip():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    w, x, y, z = q.T
    rot = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)
    np.testing.assert_allclose(matrix_to_wxyz(rot), q, atol=1e-12)


def test_bad_inputs_raise_clear_errors(data_dir):
    links = ["palm", "thdistal_point"]
    good = np.zeros((3, 2, 3))
    good[:, :, 2] = 0.2
    with pytest.raises(UnknownNameError, match="robot 'shadow'"):
        retarget("shadow", links, good, data_dir=data_dir)
    with pytest.raises(UnknownNameError, match="no_such_body"):
        retarget("adroit", ["palm", "no_such_body"], good, data_dir=data_dir)
    with pytest.raises(ValueError, match=r"shape \(T, 2, 3\)"):
        retarget("adroit", links, np.zeros((3, 3, 3)), data_dir=data_dir)
    bad = good.copy()
    bad[1, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"targets\[1, 1\] is not finite"):
        retarget("adroit", links, bad, data_dir=data_dir)
    with pytest.raises(ValueError, match="alpha"):
        retarget("adroit", links, good, alpha=-1.0, data_dir=data_dir)
    with pytest.raises(ValueError, match=r"q_init must have shape \(30,\)"):
        retarget("adroit", links, good, q_init=np.zeros(5), data_dir=data_dir)
    with pytest.raises(TypeError, match="link_names"):
        retarget("adroit", "palm", good[:, :1], data_dir=data_dir)
    with pytest.raises(ValueError, match=r"qpos must have shape \(T, 30\)"):
        kinematics.forward("adroit", np.zeros((2, 7)), data_dir=data_dir)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        retarget("adroit", links, good, data_dir="/no/such/dir")
    joints = np.zeros((4, 21, 3))
    pose = np.tile(np.eye(4)[:3], (4, 1, 1))
    missing = joints - 1.0
    with pytest.raises(ValueError, match=r"no hand .* frames \[0, 1, 2, 3\]"):
        retarget_dexycb(missing, pose, "mustard_bottle", data_dir=data_dir)
    with pytest.raises(ValueError, match=r"pose_y must have shape \(4, 3, 4\)"):
        retarget_dexycb(joints, pose[:3], "mustard_bottle", data_dir=data_dir)
    with pytest.raises(ValueError, match="grasp_index"):
        retarget_dexycb(joints, np.stack([pose, pose], 1), "mustard_bottle", data_dir=data_dir)
    with pytest.raises(ValueError, match="camera_to_world"):
        retarget_dexycb(joints, pose, "mustard_bottle", camera_to_world=np.ones((4, 4)), data_dir=data_dir)
    with pytest.raises(ValueError, match="hand_scale"):
        retarget_dexycb(joints + 0.01 * np.arange(21)[None, :, None], pose, "mustard_bottle", hand_scale=0.0, data_dir=data_dir)
    with pytest.raises(UnknownNameError, match="object"):
        retarget_dexycb(joints, pose, "no_such_object", data_dir=data_dir)


def test_ur5_allegro_when_its_loader_is_registered(data_dir):
    try:
        info = kinematics.robot_info("ur5_allegro", data_dir=data_dir)
    except ValueError as e:
        if "no loader" in str(e):
            pytest.skip("ur5_allegro loader not registered in this build (branch allegro)")
        raise
    seq = sorted((data_dir / "trajectories" / "allegro").glob("ycb-*.npz"))[0]
    with np.load(seq) as d:
        qpos, jpos = d["robot_qpos"].astype(np.float64), d["robot_jpos"]
    assert qpos.shape[1] == info["dof"]
    # Targets from our own FK of the stored joints (the stored jpos bodies are the loader's concern).
    pos = kinematics.forward("ur5_allegro", qpos, info["jpos_bodies"], data_dir=data_dir)
    targets = np.stack([pos[b] for b in info["jpos_bodies"]], axis=1)
    q, extra = retarget("ur5_allegro", info["jpos_bodies"], targets, data_dir=data_dir, return_info=True)
    assert extra["keypoint_error"].mean() <= 0.005
    assert_within_limits(q, data_dir, "ur5_allegro")
    assert jpos.shape[1] == len(info["jpos_bodies"])


def test_cli_retarget_writes_a_loadable_trajectory(data_dir, tmp_path, capsys):
    from vividex_envs.cli import main

    t, joints, pose = human_demo(data_dir, SEQS[2])
    labels_dir = tmp_path / "seq"
    labels_dir.mkdir()
    for i in range(len(joints)):  # DexYCB layout: one labels_XXXXXX.npz per frame
        np.savez(labels_dir / f"labels_{i:06d}.npz", joint_3d=joints[i][None], pose_y=pose[i][None])
    out = tmp_path / "mug.npz"
    code = main(["retarget", str(labels_dir), "--object", "mug", "--out", str(out), "--data-dir", str(data_dir)])
    text = capsys.readouterr().out
    assert code == 0 and out.is_file(), text
    assert "keypoint error mean" in text and "pregrasp_step" in text
    assert _vividex.load_trajectory(str(out))["length"] == t["length"]
    code = main(["retarget", str(tmp_path / "missing"), "--object", "mug", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "no such DexYCB labels" in err


def test_without_data_dir_on_builtin_sources(tmp_path):
    """No data: the hand comes from gymnasium-robotics (patched), the object is the built-in stand-in."""
    from vividex_envs.paths import gymnasium_robotics_adroit_xml

    if gymnasium_robotics_adroit_xml() is None:
        pytest.skip("gymnasium-robotics not installed")
    info = kinematics.robot_info("adroit")
    q0 = info["initial_qpos"]
    lim = info["joint_limits"]
    # A short synthetic motion: from the mean of the limits towards a flexed hand, moved along y.
    flexed = np.clip(q0 + 0.3 * (lim[:, 1] - q0), lim[:, 0], lim[:, 1])
    s = np.linspace(0, 1, 12)[:, None]
    qpos = (1 - s) * q0 + s * flexed
    for leader, follower, c in info["couplings"]:
        qpos[:, info["joint_names"].index(follower)] = c * qpos[:, info["joint_names"].index(leader)]
    pos = kinematics.forward("adroit", qpos, MANO_FROM_ADROIT)
    joints = np.stack([pos[n] for n in MANO_FROM_ADROIT], axis=1)
    pose = np.tile(np.eye(4)[:3], (len(qpos), 1, 1))
    pose[:, 2, 3] = 0.5  # the object floats far above the hand's reach: no contact
    out = tmp_path / "synthetic.npz"
    res = retarget_dexycb(joints, pose, "mustard_bottle", out=out)
    assert res["first_contact"] is None and res["pregrasp_step"] == len(qpos) - 2
    assert res["keypoint_error"].mean() < 0.005
    env = gym.make("ViViDex-Relocate-v0", trajectory=str(out))
    env.reset(seed=0)
    env.step(env.action_space.sample() * 0)
    env.close()
