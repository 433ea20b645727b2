"""Robot model: both Adroit copies load, forward kinematics reproduces the real trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import PROTOCOL1, traj_path
from vividex_envs import VividexDataError, _vividex
from vividex_envs.paths import gymnasium_robotics_adroit_xml

JPOS = ["palm", "thdistal_point", "ffdistal_point", "mfdistal_point", "rfdistal_point", "lfdistal_point"]


def gym_xml() -> str:
    path = gymnasium_robotics_adroit_xml()
    assert path is not None, "gymnasium-robotics is a dependency and ships adroit_relocate.xml"
    return str(path)


@pytest.mark.parametrize("seq", sorted(PROTOCOL1.values()))
def test_fk_reproduces_robot_jpos_within_1mm(data_dir, seq):
    t = _vividex.load_trajectory(traj_path(data_dir, seq))
    ours = _vividex.forward_kinematics(t["robot_qpos"], JPOS, data_dir=str(data_dir))
    err = np.linalg.norm(ours - t["robot_jpos"], axis=-1)
    assert err.shape == (t["length"], 6)
    assert err.max() <= 1e-3, f"max FK error {err.max():.2e} m"
    assert err.max() < 1e-6  # in fact float32 storage precision


@pytest.mark.parametrize("seq", sorted(PROTOCOL1.values()))
def test_gymnasium_robotics_copy_agrees_after_patch(data_dir, seq):
    """gymnasium-robotics' Adroit + the upstream differences (spec section 9) = the upstream hand."""
    t = _vividex.load_trajectory(traj_path(data_dir, seq))
    ours = _vividex.forward_kinematics(t["robot_qpos"], JPOS, gym_adroit_xml=gym_xml())
    assert np.abs(ours - t["robot_jpos"]).max() < 1e-6


def test_both_copies_have_upstream_joints_and_servos(data_dir):
    up = _vividex.Simulator(data_dir=str(data_dir))
    gy = _vividex.Simulator(gym_adroit_xml=gym_xml())
    assert up.dof == gy.dof == 30
    assert up.joint_names == gy.joint_names
    assert up.joint_names[:6] == ["ARTx", "ARTy", "ARTz", "ARRx", "ARRy", "ARRz"]
    np.testing.assert_allclose(up.actuator_kp, gy.actuator_kp)
    assert up.actuator_kp[:8] == [175, 175, 175, 150, 150, 150, 5, 5]
    assert all(k == 1.0 for k in up.actuator_kp[8:])
    np.testing.assert_allclose(np.array(up.joint_ranges), np.array(gy.joint_ranges), atol=1e-9)
    assert up.joint_ranges[1] == (-0.2, 0.2) and up.joint_ranges[5] == (-2.5, 2.5)
    np.testing.assert_allclose(np.array(up.ctrl_ranges), np.array(gy.ctrl_ranges), atol=1e-9)


def test_missing_mjcf_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.xml"):
        _vividex.Simulator(gym_adroit_xml=str(tmp_path / "nowhere.xml"))


def test_malformed_mjcf_names_the_path(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='forearm'></worldbody>")
    with pytest.raises(VividexDataError, match="bad.xml"):
        _vividex.Simulator(gym_adroit_xml=str(bad))


def test_missing_data_dir_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="robots"):
        _vividex.Simulator(data_dir=str(tmp_path))


def test_unknown_object_lists_known_ones(data_dir):
    with pytest.raises(ValueError, match="known: .*006_mustard_bottle"):
        _vividex.Simulator(object="rubber_duck", data_dir=str(data_dir))
    with pytest.raises(ValueError, match="mustard_bottle"):
        _vividex.Simulator(object="rubber_duck", gym_adroit_xml=gym_xml())


def test_builtin_stand_ins_have_real_masses():
    # YCB masses (Calli et al. 2015): mustard 603 g, tomato can 349 g, sugar box 514 g,
    # extra large clamp 202 g, mug 118 g, banana 66 g.
    for obj, mass in [("mustard_bottle", 0.603), ("tomato_soup_can", 0.349), ("sugar_box", 0.514),
                      ("large_clamp", 0.202), ("mug", 0.118), ("banana", 0.066)]:
        sim = _vividex.Simulator(object=obj, gym_adroit_xml=gym_xml())
        assert sim.object_mass == pytest.approx(mass, rel=0.01), obj


def test_real_object_mass_matches_mujoco(data_dir):
    # MuJoCo 4.0.1 computes 0.897 kg for the mustard bottle from the same convex pieces (spec 9).
    sim = _vividex.Simulator(object="006_mustard_bottle", data_dir=str(data_dir))
    assert sim.object_mass == pytest.approx(0.897, abs=0.005)


def test_internal_panic_becomes_runtime_error():
    with pytest.raises(RuntimeError, match="internal error"):
        _vividex._panic_for_tests()
