"""Simulator credibility: resting objects, servo tracking, snapshots, grasps, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import PROTOCOL1, traj_path
from vividex_envs import _vividex
from vividex_envs.grasp_check import scripted_grasp


@pytest.mark.parametrize("obj", ["006_mustard_bottle", "005_tomato_soup_can", "004_sugar_box", "025_mug"])
def test_object_at_rest_moves_less_than_1mm_in_2s(data_dir, obj):
    sim = _vividex.Simulator(object=obj, data_dir=str(data_dir))
    # Let it settle onto the table first (the MJCF origin height is the resting height).
    sim.step(8)
    p0 = sim.object_com().copy()
    sim.step(80)  # 2 s
    assert np.linalg.norm(sim.object_com() - p0) < 1e-3
    assert sim.object_touches_table()


def test_servo_tracking_tolerance(data_dir):
    """In free space the servos settle within 2 s: root slides to 2 mm, hinges and fingers to 0.005 rad."""
    sim = _vividex.Simulator(data_dir=str(data_dir))
    t = _vividex.load_trajectory(traj_path(data_dir, PROTOCOL1["006_mustard_bottle"]))
    q = np.asarray(t["robot_qpos"][0], dtype=np.float64).copy()
    q[1] += 0.15  # 15 cm above the frame-0 pose, whose fingertips touch the table edge (spec 9)
    # Respect the finger coupling (J1 = 0.876 J0) so the targets are reachable.
    for j1, j0 in [(10, 11), (14, 15), (18, 19), (23, 24)]:
        q[j1] = 0.00705 / 0.00805 * q[j0]
    ctrl = sim.ctrl_for_qpos(q)  # targets clipped to the control ranges
    sim.set_ctrl(ctrl)
    sim.step(80)
    err = np.abs(sim.qpos() - ctrl)
    assert err[:3].max() < 2e-3, err[:3]
    assert err[3:].max() < 5e-3, err[3:]


def test_snapshot_restores_exactly(data_dir):
    sim = _vividex.Simulator(object="005_tomato_soup_can", data_dir=str(data_dir))
    sim.set_ctrl(np.full(30, 0.1))
    sim.step(5)
    sim.save()
    sim.step(20)
    a = (sim.qpos().copy(), sim.object_pose()[0].copy())
    sim.restore()
    sim.step(20)
    b = (sim.qpos(), sim.object_pose()[0])
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_goal_marker_never_collides(data_dir):
    sim = _vividex.Simulator(object="005_tomato_soup_can", data_dir=str(data_dir))
    sim.step(4)
    pos, quat = sim.object_pose()
    sim.set_marker(sim.object_com())  # right inside the resting can
    sim.step(40)
    assert not sim.marker_touched()
    np.testing.assert_allclose(sim.object_pose()[0], pos, atol=1e-4)  # the can does not notice it


def test_non_finite_targets_raise(data_dir):
    sim = _vividex.Simulator(data_dir=str(data_dir))
    bad = np.zeros(30)
    bad[4] = np.nan
    with pytest.raises(ValueError, match=r"ctrl\[4\] is not finite"):
        sim.set_ctrl(bad)
    with pytest.raises(ValueError, match=r"shape \(30,\)"):
        sim.set_ctrl(np.zeros(29))
    with pytest.raises(ValueError, match="qpos"):
        sim.set_qpos(np.full(30, np.inf))


#: One real sequence per object. For the sugar box, the paper's third sequence (subject 01): the
#: Protocol #1 one (subject 06) pinches the box low and it tips out (strict xfail below).
GRASP_SEQUENCES = {
    "006_mustard_bottle": PROTOCOL1["006_mustard_bottle"],
    "005_tomato_soup_can": PROTOCOL1["005_tomato_soup_can"],
    "004_sugar_box": "ycb-004_sugar_box-20200709-subject-01-20200709_142553",
    "025_mug": PROTOCOL1["025_mug"],
    "052_extra_large_clamp": PROTOCOL1["052_extra_large_clamp"],
}
GRASP_OBJECTS = sorted(GRASP_SEQUENCES)
#: Lift reached by the scripted command at 5 ms x 5 (the servo sag under the load; measured: the
#: clamp 9.67 cm, the others >= 10.0 cm).
MIN_LIFT_5MS = {"052_extra_large_clamp": 0.095}


@pytest.mark.parametrize("obj", GRASP_OBJECTS)
def test_scripted_grasp_lifts_holds_and_carries(data_dir, obj):
    r = scripted_grasp(traj_path(data_dir, GRASP_SEQUENCES[obj]), str(data_dir))
    assert r.finite
    assert r.lift >= 0.099, f"lifted only {r.lift:.3f} m"
    assert r.held_lift >= 0.095, f"dropped to {r.held_lift:.3f} m after hold and carry"
    assert r.slip < 0.01, f"slip relative to the palm {r.slip * 1000:.1f} mm"
    assert r.penetration < 0.003, f"penetration {r.penetration * 1000:.1f} mm"
    assert r.contacts >= 3


@pytest.mark.xfail(strict=True, reason="known: the sugar box (0.90 kg, 17.5 cm tall) tips out of the "
                   "scripted pinch of sequence 20200918_113441; see docs/physics.md")
def test_scripted_grasp_sugar_box_protocol1_sequence(data_dir):
    r = scripted_grasp(traj_path(data_dir, PROTOCOL1["004_sugar_box"]), str(data_dir))
    assert r.lift >= 0.099 and r.held_lift >= 0.095 and r.slip < 0.01


def test_learned_grasp_lifts_and_carries_the_protocol1_sugar_box(data_dir):
    """The scripted pinch of this sequence drops the box (the xfail above); the committed
    policy's grasp, learnt in a one-hour chain from nothing (``examples/chain_from_scratch.sh``,
    docs/results.md "Session 31": 0.6 M steps of the mustard bottle from scratch, then 0.6 M on
    this sequence with the integral object servo), lifts the 0.90 kg box off the table by over
    7 cm, keeps it in the hand and brings it within 3 cm of the goal (test mode, stage 2: a novel
    placement and goal per seed)."""
    from pathlib import Path

    import gymnasium as gym
    from stable_baselines3 import PPO

    from vividex_envs.rl.evaluate import load_policy_metadata

    policy = Path(__file__).parent.parent / "policies/relocate" / f"{PROTOCOL1['004_sugar_box']}.zip"
    meta = load_policy_metadata(policy)
    kw = meta["env_kwargs"]
    # The chain's two phases: 0.6 M steps each.
    assert meta["num_timesteps"] <= 600_064 and meta["init_from"]["num_timesteps"] <= 600_064
    assert kw["object_servo"] == [4.0, 0.36, 4.0] and kw["grasp_palm_offset"] == [0.0, 0.12, 0.06]
    env = gym.make("ViViDex-Relocate-v0", data_dir=str(data_dir), mode="test", stage=2, **kw)
    model = PPO.load(policy, device="cpu")
    for seed in (0, 1, 2):
        obs, info = env.reset(seed=seed)
        z0 = float(info["object_com"][2])
        top, contact_steps, steps = z0, 0, 0
        while True:
            obs, _, te, tr, info = env.step(np.clip(model.predict(obs, deterministic=True)[0], -1, 1))
            top = max(top, float(info["object_com"][2]))
            steps += 1
            contact_steps += bool(info["robot_object_contact"]) and not bool(info["object_table_contact"])
            if te or tr:
                break
        assert tr and not te, f"seed {seed}: the episode ran to its end"
        assert top - z0 > 0.07, f"seed {seed}: the box rose {100 * (top - z0):.1f} cm"
        assert info["robot_object_contact"] and not info["object_table_contact"], f"seed {seed}: held at the end"
        assert contact_steps > steps // 3, f"seed {seed}: in the hand, off the table, {contact_steps} of {steps} steps"
        assert info["goal_distance"] < 0.03, f"seed {seed}: {100 * info['goal_distance']:.1f} cm from the goal"


def test_squeezing_before_the_grasp_frame_knocks_the_mustard_bottle_over(data_dir):
    """The scripted grasp squeezes at the frame where the reference bottle starts to rise. Squeezed
    from the pre-grasp frame instead (the env's default timing), the fingers close while the palm
    is still on its way and the bottle is knocked over; from halfway on it still holds
    (docs/results.md, "Session 30"; the env's ``grasp_squeeze_at_lift``)."""
    path, sim = traj_path(data_dir, GRASP_SEQUENCES["006_mustard_bottle"]), {"timestep": 0.005, "substeps": 5}
    early = scripted_grasp(path, str(data_dir), sim, squeeze_start=0.0)
    half = scripted_grasp(path, str(data_dir), sim, squeeze_start=0.5)
    assert early.held_lift < 0.0 and early.contacts == 0, early
    assert half.lift > 0.095 and half.held_lift > 0.095 and half.slip < 0.01, half
    with pytest.raises(ValueError, match="squeeze_start"):
        scripted_grasp(path, str(data_dir), sim, squeeze_start=1.5)


@pytest.mark.parametrize("obj", GRASP_OBJECTS)
def test_grasp_also_holds_at_5ms_x5_substeps(data_dir, obj):
    """The faster setting used by the 'fast' training preset keeps the grasp."""
    r = scripted_grasp(traj_path(data_dir, GRASP_SEQUENCES[obj]), str(data_dir), {"timestep": 0.005, "substeps": 5})
    assert r.lift >= MIN_LIFT_5MS.get(obj, 0.099) and r.held_lift >= 0.095 and r.slip < 0.01 and r.penetration < 0.003
