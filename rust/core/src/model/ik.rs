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
    let mut q = q0.to_vec();
    let limits = robot.joint_limits();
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
