//! Differential inverse kinematics on a [`Robot`]: the geometric Jacobian of a body frame and
//! damped least squares (DLS), as the SAPIEN version of ViViDex drives the UR5 (spec section 3:
//! twist -> DLS with lambda 0.05 on the palm Jacobian -> joint velocities clipped to +-pi ->
//! integrated over one control step into drive targets).
//!
//! Twists are `(v, w)` in the world frame: `v` the linear velocity of the body frame origin,
//! `w` the angular velocity.

use super::mjcf::JointKind;
use super::jacobian::{ancestor_joints, joint_frames};
use super::robot::Robot;
use rapier3d::na::{DMatrix, DVector, Isometry3, Matrix6, UnitQuaternion, Vector3, Vector6};
use std::ops::Range;

/// DLS damping of the upstream arm controller. Spec section 3 ([SP]).
pub const DLS_LAMBDA: f64 = 0.05;
/// Joint velocity clip of the arm (rad/s). Spec section 3 ([SP]).
pub const MAX_JOINT_SPEED: f64 = std::f64::consts::PI;

/// Geometric Jacobian (6 x joints.len(), rows v then w) of body `body` for the joints `joints`,
/// from the joint frames of [`super::jacobian`] (the retargeting's positional Jacobian).
pub fn jacobian(robot: &Robot, q: &[f64], body: usize, joints: Range<usize>) -> DMatrix<f64> {
    let frames = joint_frames(robot, q);
    let p = frames.poses[body].translation.vector;
    let mut moves = vec![false; robot.dof()];
    for &qi in &ancestor_joints(robot)[body] {
        moves[qi] = true;
    }
    let mut jac = DMatrix::zeros(6, joints.len());
    for (c, qi) in joints.enumerate() {
        if !moves[qi] {
            continue;
        }
        let (axis, pivot) = (frames.axes[qi], frames.pivots[qi]);
        let (lin, ang) = match robot.joints[qi].1.kind {
            JointKind::Hinge => (axis.cross(&(p - pivot)), axis),
            JointKind::Slide => (axis, Vector3::zeros()),
        };
        for k in 0..3 {
            jac[(k, c)] = lin[k];
            jac[(k + 3, c)] = ang[k];
        }
    }
    jac
}

/// Damped least squares: `dq = J^T (J J^T + lambda^2 I)^-1 twist`.
pub fn dls(jac: &DMatrix<f64>, twist: &Vector6<f64>, lambda: f64) -> DVector<f64> {
    let jjt: Matrix6<f64> = {
        let m = jac * jac.transpose();
        Matrix6::from_fn(|r, c| m[(r, c)])
    } + Matrix6::identity() * (lambda * lambda);
    let y = jjt.cholesky().map(|ch| ch.solve(twist)).unwrap_or_else(Vector6::zeros);
    jac.transpose() * DVector::from_column_slice(y.as_slice())
}

/// The pose error `(dp, dw)` that takes `from` to `to` (world frame, rotation as a rotation vector).
pub fn pose_error(from: &Isometry3<f64>, to: &Isometry3<f64>) -> Vector6<f64> {
    let dp = to.translation.vector - from.translation.vector;
    let dr: UnitQuaternion<f64> = to.rotation * from.rotation.inverse();
    let w = dr.scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, w.x, w.y, w.z)
}

/// Arm joint targets after one control step of `dt` seconds following `twist`: DLS joint
/// velocities of `joints`, clipped to `max_speed`, integrated from `q` and clipped into the limits.
#[allow(clippy::too_many_arguments)]
pub fn twist_to_targets(
    robot: &Robot,
    q: &[f64],
    body: usize,
    joints: Range<usize>,
    twist: &Vector6<f64>,
    dt: f64,
    lambda: f64,
    max_speed: f64,
) -> Vec<f64> {
    let jac = jacobian(robot, q, body, joints.clone());
    let dq = dls(&jac, twist, lambda);
    let limits = robot.joint_limits();
    joints
        .enumerate()
        .map(|(c, qi)| (q[qi] + dt * dq[c].clamp(-max_speed, max_speed)).clamp(limits[qi].0, limits[qi].1))
        .collect()
}

/// Iterated DLS towards a body pose: returns the joints `joints` of `q0` moved so that body
/// `body` reaches `target` (at most `iterations` steps) and the final position / angle errors.
pub fn solve_pose(
    robot: &Robot,
    q0: &[f64],
    body: usize,
    joints: Range<usize>,
    target: &Isometry3<f64>,
    iterations: usize,
) -> (Vec<f64>, f64, f64) {
    solve_pose_within(robot, q0, body, joints, target, iterations, None)
}

/// [`solve_pose`] with the joints `joints` kept within `max_step` (rad) of their values in `q0`
/// when `max_step` is given (projected DLS: each iteration is clipped into that box and the joint
/// limits). Near a singularity the unbounded solution can swing two joints far in opposite
/// directions for a small change of the pose (the UR5 wrist with wrist 2 near pi); the bounded one
/// keeps the joints continuous and leaves a pose error instead.
pub fn solve_pose_within(
    robot: &Robot,
    q0: &[f64],
    body: usize,
    joints: Range<usize>,
    target: &Isometry3<f64>,
    iterations: usize,
    max_step: Option<f64>,
) -> (Vec<f64>, f64, f64) {
    let mut q = q0.to_vec();
    let limits: Vec<(f64, f64)> = robot
        .joint_limits()
        .iter()
        .enumerate()
        .map(|(i, &(lo, hi))| match max_step {
            Some(m) if joints.contains(&i) => {
                let a = lo.max(q0[i] - m).min(hi);
                (a, hi.min(q0[i] + m).max(a))
            }
            _ => (lo, hi),
        })
        .collect();
    for _ in 0..iterations {
        let pose = robot.forward_kinematics(&q)[body];
        let e = pose_error(&pose, target);
        if e.fixed_rows::<3>(0).norm() < 1e-6 && e.fixed_rows::<3>(3).norm() < 1e-5 {
            break;
        }
        let jac = jacobian(robot, &q, body, joints.clone());
        let dq = dls(&jac, &e, DLS_LAMBDA);
        for (c, qi) in joints.clone().enumerate() {
            q[qi] = (q[qi] + dq[c].clamp(-0.05, 0.05)).clamp(limits[qi].0, limits[qi].1);
        }
    }
    let pose = robot.forward_kinematics(&q)[body];
    let e = pose_error(&pose, target);
    let (ep, ew) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
    (q, ep, ew)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ur5_allegro;
    use std::path::Path;

    #[test]
    fn bounded_pose_solve_keeps_every_joint_within_its_step() {
        let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/vividex-data");
        if !d.is_dir() {
            return;
        }
        let robot = ur5_allegro::load(Some(&d)).unwrap();
        let palm = robot.body_index(ur5_allegro::PALM_BODY).unwrap();
        let arm = 0..ur5_allegro::ARM_DOF;
        let q0 = ur5_allegro::initial_qpos(&robot);
        // A target 0.6 rad away on every arm joint.
        let mut q1 = q0.clone();
        for q in &mut q1[arm.clone()] {
            *q += 0.6;
        }
        let target = robot.forward_kinematics(&q1)[palm];
        let (free, ep, ew) = solve_pose_within(&robot, &q0, palm, arm.clone(), &target, 300, None);
        assert!(ep < 1e-3 && ew < 1e-2, "unbounded: {ep} m, {ew} rad");
        assert!(arm.clone().any(|i| (free[i] - q0[i]).abs() > 0.2));
        let (bounded, ep_b, _) = solve_pose_within(&robot, &q0, palm, arm.clone(), &target, 300, Some(0.1));
        for i in arm.clone() {
            assert!((bounded[i] - q0[i]).abs() <= 0.1 + 1e-12, "joint {i}: {} -> {}", q0[i], bounded[i]);
        }
        assert!(ep_b > ep, "the bound leaves a pose error");
        assert_eq!(bounded[ur5_allegro::ARM_DOF..], q0[ur5_allegro::ARM_DOF..]);
        assert_eq!(solve_pose(&robot, &q0, palm, arm.clone(), &target, 300).0, free);
    }
}
