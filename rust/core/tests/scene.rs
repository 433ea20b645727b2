//! Scene construction, kinematic consistency and servo tracking on the upstream Adroit hand.

use std::sync::Arc;
use vividex_core::model::{adroit, objects};
use vividex_core::sim::{Scene, SimConfig};

mod common;
use common::data_dir;

fn test_q(robot: &vividex_core::model::robot::Robot) -> Vec<f64> {
    let mut q: Vec<f64> = robot
        .joint_limits()
        .iter()
        .enumerate()
        .map(|(i, (lo, hi))| lo + (hi - lo) * (0.3 + 0.4 * ((i * 7 % 10) as f64 / 10.0)))
        .collect();
    // Respect the finger coupling tendons.
    for c in &robot.couplings {
        q[c.follower] = c.coeff * q[c.leader];
    }
    q
}

#[test]
fn rapier_link_poses_match_forward_kinematics() {
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(adroit::load_upstream(&dir).unwrap());
    assert_eq!(robot.dof(), 30);
    assert_eq!(robot.actuators.len(), 30);
    assert_eq!(robot.couplings.len(), 4, "FF/MF/RF/LF J1c couplings");
    let mut scene = Scene::new(robot.clone(), None, SimConfig::default()).unwrap();
    let q = test_q(&robot);
    scene.set_qpos(&q).unwrap();
    let back = scene.qpos();
    for (a, b) in q.iter().zip(&back) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
    let fk = robot.forward_kinematics(&q);
    for (i, b) in robot.bodies.iter().enumerate() {
        let p = scene.body_pose(i);
        let err = (p.translation.vector - fk[i].translation.vector).norm();
        assert!(err < 2e-5, "body {} differs from FK by {err} m", b.name);
    }
}

#[test]
fn servos_track_targets_without_gravity_sag() {
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(adroit::load_upstream(&dir).unwrap());
    let mut scene = Scene::new(robot.clone(), None, SimConfig::default()).unwrap();
    let q = test_q(&robot);
    let ctrl = scene.ctrl_for_qpos(&q);
    scene.set_ctrl(&ctrl).unwrap();
    for _ in 0..80 {
        scene.step();
    }
    let got = scene.qpos();
    for (i, (a, b)) in ctrl.iter().zip(&got).enumerate() {
        let tol = if i < 3 { 0.005 } else { 0.05 };
        assert!((a - b).abs() < tol, "joint {} target {a} reached {b}", robot.joints[i].1.name);
    }
    assert!(scene.is_finite());
}

#[test]
fn builtin_objects_have_real_masses() {
    let robot = match data_dir() {
        Some(d) => Arc::new(adroit::load_upstream(&d).unwrap()),
        None => return,
    };
    for (id, mass) in [("006_mustard_bottle", 0.603), ("005_tomato_soup_can", 0.349), ("004_sugar_box", 0.514)] {
        let spec = objects::builtin(id).unwrap();
        let scene = Scene::new(robot.clone(), Some(spec), SimConfig::default()).unwrap();
        let m = scene.object_mass().unwrap();
        assert!((m - mass).abs() < 0.01 * mass, "{id}: mass {m}");
    }
}

/// Velocity targets (`Scene::set_ctrl_with_velocity`): a servo on a ramp target lags by
/// damping / kp x speed without one (ARTx: 20 / 175 x 0.2 m/s = 2.3 cm) and follows the ramp
/// with one (the drive becomes kp (target - q) + damping (v - qdot)).
#[test]
fn velocity_targets_remove_the_servo_lag_on_a_ramp() {
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(adroit::load_upstream(&dir).unwrap());
    let config = SimConfig::default();
    let dt = config.control_dt();
    let speed = 0.2; // m/s on ARTx (joint 0)
    let lag = |with_velocity: bool| {
        let mut scene = Scene::new(robot.clone(), None, config.clone()).unwrap();
        let q0 = scene.qpos();
        let mut ctrl = scene.ctrl_for_qpos(&q0);
        let mut vel = vec![0.0; ctrl.len()];
        if with_velocity {
            vel[0] = speed;
        }
        for _ in 0..20 {
            ctrl[0] += speed * dt;
            scene.set_ctrl_with_velocity(&ctrl, &vel).unwrap();
            scene.step();
        }
        assert!(scene.is_finite());
        assert_eq!(scene.ctrl_velocity(), &vel[..]);
        let lag = ctrl[0] - scene.qpos()[0];
        // `set_ctrl` sets zero velocity targets again.
        scene.set_ctrl(&ctrl).unwrap();
        assert!(scene.ctrl_velocity().iter().all(|&v| v == 0.0));
        lag
    };
    let (without, with) = (lag(false), lag(true));
    assert!(without > 0.015, "lag without a velocity target {without} m");
    assert!(with.abs() < 0.3 * without, "lag with a velocity target {with} m (without {without} m)");
}
