//! Analytic positional Jacobians of robot bodies, from the same forward kinematics as
//! [`Robot::forward_kinematics`] (used by the retargeting optimiser).
//!
//! For a point `x` fixed to body `b`, the column of joint `i` is `a_i x (x - p_i)` for a hinge
//! (world axis `a_i` through the world pivot `p_i`) and `a_i` for a slide, when joint `i` moves
//! `b` (lies on the path from the root to `b`), and zero otherwise. Several joints in one MJCF body
//! act one after the other, each in the frame left by the previous ones, exactly as the FK composes them.

use super::mjcf::JointKind;
use super::robot::{body_local, joint_motion, Robot};
use rapier3d::na::{Isometry3, Vector3};

/// World poses of all bodies together with the world axis and pivot of every joint.
#[derive(Clone, Debug)]
pub struct JointFrames {
    /// World pose of every body (same as [`Robot::forward_kinematics`]).
    pub poses: Vec<Isometry3<f64>>,
    /// World axis of every joint (qpos order), unit length.
    pub axes: Vec<Vector3<f64>>,
    /// World point the axis of every joint passes through (its pivot; slides: the body origin).
    pub pivots: Vec<Vector3<f64>>,
}

/// For every body, the qpos indices of the joints that move it (its own and its ancestors').
pub fn ancestor_joints(robot: &Robot) -> Vec<Vec<usize>> {
    let mut first = Vec::with_capacity(robot.bodies.len());
    let mut qi = 0;
    for b in &robot.bodies {
        first.push(qi);
        qi += b.joints.len();
    }
    let mut out: Vec<Vec<usize>> = Vec::with_capacity(robot.bodies.len());
    for (i, b) in robot.bodies.iter().enumerate() {
        let mut js = match b.parent {
            Some(p) => out[p].clone(),
            None => vec![],
        };
        js.extend(first[i]..first[i] + b.joints.len());
        out.push(js);
    }
    out
}

/// Forward kinematics that also records each joint's world axis and pivot.
pub fn joint_frames(robot: &Robot, q: &[f64]) -> JointFrames {
    let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(robot.bodies.len());
    let mut axes = Vec::with_capacity(robot.dof());
    let mut pivots = Vec::with_capacity(robot.dof());
    let mut qi = 0;
    for b in &robot.bodies {
        let parent = match b.parent {
            Some(p) => poses[p],
            None => robot.base,
        };
        let mut pose = parent * body_local(b);
        for j in &b.joints {
            let value = q.get(qi).copied().unwrap_or(0.0);
            qi += 1;
            let axis = pose.rotation * j.axis.normalize();
            let pivot = match j.kind {
                JointKind::Hinge => pose * rapier3d::na::Point3::from(j.pos),
                JointKind::Slide => pose * rapier3d::na::Point3::origin(),
            };
            axes.push(axis);
            pivots.push(pivot.coords);
            pose *= joint_motion(j, value);
        }
        poses.push(pose);
    }
    JointFrames { poses, axes, pivots }
}

/// Writes the 3 x dof Jacobian of the world point `x` (fixed to a body moved by `joints`) into
/// `out` (row-major 3 x dof, overwritten).
pub fn point_jacobian(robot: &Robot, frames: &JointFrames, joints: &[usize], x: &Vector3<f64>, out: &mut [f64]) {
    let dof = robot.dof();
    out[..3 * dof].iter_mut().for_each(|v| *v = 0.0);
    for &i in joints {
        let a = frames.axes[i];
        let col = match robot.joints[i].1.kind {
            JointKind::Hinge => a.cross(&(x - frames.pivots[i])),
            JointKind::Slide => a,
        };
        out[i] = col.x;
        out[dof + i] = col.y;
        out[2 * dof + i] = col.z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::adroit;
    use std::path::Path;

    fn data() -> Option<std::path::PathBuf> {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/vividex-data");
        p.is_dir().then_some(p)
    }

    #[test]
    fn jacobian_matches_finite_differences_on_adroit() {
        let Some(d) = data() else { return };
        let robot = adroit::load_upstream(&d).unwrap();
        let anc = ancestor_joints(&robot);
        let dof = robot.dof();
        let q: Vec<f64> = robot
            .joint_limits()
            .iter()
            .enumerate()
            .map(|(i, (lo, hi))| lo + (hi - lo) * (0.3 + 0.4 * ((i * 7 % 11) as f64 / 11.0)))
            .collect();
        let frames = joint_frames(&robot, &q);
        let fk = robot.forward_kinematics(&q);
        for (a, b) in frames.poses.iter().zip(&fk) {
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
        }
        for name in adroit::JPOS_BODIES {
            let b = robot.body_index(name).unwrap();
            let x = fk[b].translation.vector;
            let mut jac = vec![0.0; 3 * dof];
            point_jacobian(&robot, &frames, &anc[b], &x, &mut jac);
            for k in 0..dof {
                let h = 1e-6;
                let mut qp = q.clone();
                qp[k] += h;
                let mut qm = q.clone();
                qm[k] -= h;
                let d = (robot.forward_kinematics(&qp)[b].translation.vector
                    - robot.forward_kinematics(&qm)[b].translation.vector)
                    / (2.0 * h);
                for r in 0..3 {
                    assert!((d[r] - jac[r * dof + k]).abs() < 1e-6, "{name} joint {k} row {r}: fd {} vs {}", d[r], jac[r * dof + k]);
                }
            }
        }
    }
}
