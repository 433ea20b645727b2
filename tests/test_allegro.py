"""The Allegro hand on the UR5 arm (hand="allegro"): model, IK access, scripted grasps, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import PROTOCOL1
from vividex_envs import _vividex
from vividex_envs.grasp_check import scripted_grasp_allegro

GRASP_OBJECTS = ["006_mustard_bottle", "005_tomato_soup_can", "004_sugar_box"]


def allegro_traj(data_dir, name):
    return str(data_dir / "trajectories" / "allegro" / f"{name}.npz")


def test_simulator_builds_the_arm_with_sapien_settings(data_dir):
    sim = _vividex.Simulator(object="006_mustard_bottle", data_dir=str(data_dir), hand="allegro")
    assert sim.hand == "allegro" and sim.dof == 22
    assert sim.joint_names[:6][0] == "right_shoulder_pan_joint"
    assert sim.actuator_kp[0] == 2e5 and sim.actuator_kp[6] == 200.0
    # SAPIEN object material: density 1000 (the Adroit scene's 1250 gives 0.897 kg).
    assert abs(sim.object_mass - 0.897 * 1000 / 1250) < 0.01


def test_reference_palm_pose_is_reachable_and_fk_matches_jpos(data_dir):
    d = np.load(allegro_traj(data_dir, PROTOCOL1["006_mustard_bottle"]))
    poses = _vividex.allegro_reference_poses(str(data_dir), d["robot_qpos"])
    assert poses.shape == (len(d["robot_qpos"]), 5, 7)
    np.testing.assert_allclose(poses[:10, :, :3], d["robot_jpos"][:10], atol=1e-9)
    sim = _vividex.Simulator(data_dir=str(data_dir), hand="allegro")
    p = int(d["pregrasp_step"])
    q0 = np.concatenate([np.deg2rad([89, -116, 147, -31, 89, 90]), d["robot_qpos"][p, 6:]])
    target = poses[p, 0].copy()
    target[:2] += 0.35
    q, ep, ew = sim.arm_ik(sim.palm_body, target[:3], target[3:], q0)
    assert ep < 1e-4 and ew < 1e-3
    sim.set_qpos(q)
    pos, _ = sim.body_pose(sim.palm_body)
    np.testing.assert_allclose(pos, target[:3], atol=1e-4)


@pytest.mark.parametrize("obj", GRASP_OBJECTS)
def test_allegro_scripted_grasp_lifts_holds_and_carries(data_dir, obj):
    r = scripted_grasp_allegro(allegro_traj(data_dir, PROTOCOL1[obj]), str(data_dir))
    assert r.finite
    assert r.lift >= 0.099, f"lifted only {r.lift:.3f} m"
    assert r.held_lift >= 0.095, f"dropped to {r.held_lift:.3f} m after hold and carry"
    assert r.slip < 0.01, f"slip relative to the palm {r.slip * 1000:.1f} mm"
    assert r.penetration < 0.003, f"penetration {r.penetration * 1000:.1f} mm"
    assert r.contacts >= 3


def test_unknown_hand_and_missing_data_are_clear_errors(data_dir):
    with pytest.raises(_vividex.UnknownNameError, match="hand"):
        _vividex.Simulator(data_dir=str(data_dir), hand="shadow")
    with pytest.raises(FileNotFoundError, match="data directory"):
        _vividex.Simulator(hand="allegro")


def _swing_the_arm_down(data_dir, arm_collisions, object_xy=None):
    """Swings the UR5 shoulder lift 2 rad in 2 s (the elbow sweeps down behind the base through
    z = 0); returns the elbow's lowest z and how far the sugar box (placed at ``object_xy``) moved."""
    sim = _vividex.Simulator(object="004_sugar_box", data_dir=str(data_dir), hand="allegro",
                             sim={"arm_collisions": arm_collisions})
    ranges = np.array(sim.joint_ranges)
    q0 = np.clip(np.concatenate([np.deg2rad([89, -116, 147, -31, 89, 90]), np.zeros(16)]), ranges[:, 0], ranges[:, 1])
    sim.set_qpos(q0)
    if object_xy is not None:
        sim.set_object_pose(np.array([*object_xy, sim.object_origin_height]), np.array([1.0, 0, 0, 0]))
    start = sim.object_pose()[0].copy()
    lowest = np.inf
    for k in range(1, 41):
        target = q0.copy()
        target[1] -= 0.05 * k
        sim.set_ctrl(sim.ctrl_for_qpos(target))
        sim.step(1)
        lowest = min(lowest, sim.body_position("right_forearm_link")[2])
    return lowest, float(np.linalg.norm(sim.object_pose()[0] - start))


def test_arm_collisions_push_objects_and_optionally_rest_on_the_table(data_dir):
    """The UR5 links collide through convex hulls of the URDF's collision meshes. With the
    default ``sim={"arm_collisions": "objects"}`` the forearm knocks a box out of its way and
    passes through the table; ``"all"`` rests it on the table; ``"off"`` is the hand-only robot."""
    box_moved = {m: _swing_the_arm_down(data_dir, m, object_xy=(0.76, -0.46))[1] for m in ("off", "objects")}
    assert box_moved["objects"] > 0.5, box_moved
    assert box_moved["off"] < 0.05, box_moved
    elbow_z = {m: _swing_the_arm_down(data_dir, m)[0] for m in ("objects", "all")}
    assert elbow_z["all"] > 0.03, elbow_z
    assert elbow_z["objects"] < -0.1, elbow_z
    with pytest.raises(_vividex.UnknownNameError, match="arm_collisions"):
        _vividex.Simulator(data_dir=str(data_dir), hand="allegro", sim={"arm_collisions": "table"})


def test_force_limits_cap_the_squeeze(data_dir):
    """``sim={"servo_force_limits": True}`` (spec section 3: fingers 10 Nm) caps how hard a
    squeezed grasp presses: the fingers sink less deep into the bottle, and the grasp still lifts."""
    traj = allegro_traj(data_dir, PROTOCOL1["006_mustard_bottle"])
    free = scripted_grasp_allegro(traj, str(data_dir), sim_options={"solver_iterations": 20}, squeeze=1.0)
    capped = scripted_grasp_allegro(traj, str(data_dir), squeeze=1.0,
                                    sim_options={"solver_iterations": 20, "servo_force_limits": True})
    assert free.finite and capped.finite
    assert capped.penetration < 0.6 * free.penetration, (capped.penetration, free.penetration)
    assert capped.lift >= 0.095, f"force-limited grasp lifted only {capped.lift:.3f} m"


def test_force_limited_drives_keep_the_trained_grasp(data_dir):
    """The R1 mustard policy (trained without limits) still relocates the bottle with the spec's
    force limits when the solver converges (20 iterations; docs/allegro.md "Force limits")."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from vividex_envs.rl.evaluate import load_policy_metadata, run_episodes

    policy = Path(__file__).parent.parent / "policies/allegro/relocate" / f"{PROTOCOL1['006_mustard_bottle']}.zip"
    kw = {k: v for k, v in load_policy_metadata(policy)["env_kwargs"].items() if k != "sim"}
    env = gym.make("ViViDex-Relocate-v0", **kw, data_dir=str(data_dir), mode="test", stage=2,
                   sim={"timestep": 0.005, "substeps": 10, "servo_force_limits": True, "solver_iterations": 20})
    rows = run_episodes(env, PPO.load(policy, device="cpu"), range(3))
    assert sum(r["SR10"] for r in rows) >= 2, rows
