//! The project's own default reference: a scripted reach-grasp-lift of a built-in object, so that
//! `gym.make("ViViDex-Relocate-v0")` works with no data at all.
//!
//! It is authored in the paper's own terms: keypoint targets (palm and grasp centre of the hand)
//! are placed around the object, turned into joint angles by damped least squares on our forward
//! kinematics (warm-started frame to frame), and the finger joints follow an open-to-power-grasp
//! profile. `pregrasp_step` is the last frame before the fingers start closing.

use crate::error::Result;
use crate::model::adroit::{FINGERTIP_BODIES, JPOS_BODIES};
use crate::model::objects::ObjectSpec;
use crate::model::robot::Robot;
use crate::reference::Trajectory;
use rapier3d::na::{DMatrix, DVector, UnitQuaternion, Vector3};
use std::path::PathBuf;

/// Frames of the approach (pre-grasp part).
const APPROACH_FRAMES: usize = 16;
/// Frames during which the fingers close.
const CLOSE_FRAMES: usize = 10;
/// Frames of the lift.
const LIFT_FRAMES: usize = 30;
/// Total lift height of the reference (m); the tail is retargeted at 10 cm anyway.
const LIFT_HEIGHT: f64 = 0.25;

/// Finger flexion of the power grasp (rad) per joint name prefix; open hand uses 15 % of it.
fn grasp_posture(name: &str) -> f64 {
    match name {
        "FFJ2" | "MFJ2" | "RFJ2" | "LFJ2" => 0.75,
        "FFJ1" | "MFJ1" | "RFJ1" | "LFJ1" => 0.9,
        "FFJ0" | "MFJ0" | "RFJ0" | "LFJ0" => 0.8,
        "THJ4" => 0.6,
        "THJ3" => 1.1,
        "THJ2" => 0.15,
        "THJ1" => 0.35,
        "THJ0" => -0.4,
        _ => 0.0,
    }
}

/// Positions of the palm and the fingertips' centroid for joint positions `q`.
fn hand_keypoints(robot: &Robot, q: &[f64], palm: usize, tips: &[usize]) -> (Vector3<f64>, Vector3<f64>) {
    let poses = robot.forward_kinematics(q);
    let p = poses[palm].translation.vector;
    let c = tips.iter().map(|&t| poses[t].translation.vector).sum::<Vector3<f64>>() / tips.len() as f64;
    (p, c)
}

/// Solves for the 6 root joints so that the palm and the grasp centre reach their targets
/// (damped least squares on a finite-difference Jacobian; regularised toward the warm start).
fn solve_root(robot: &Robot, q: &mut [f64], palm_target: Vector3<f64>, centre_target: Vector3<f64>, palm: usize, tips: &[usize]) {
    let limits = robot.joint_limits();
    let lambda = 1e-3;
    for _ in 0..60 {
        let (p, c) = hand_keypoints(robot, q, palm, tips);
        let mut err = DVector::zeros(6);
        err.fixed_rows_mut::<3>(0).copy_from(&(palm_target - p));
        err.fixed_rows_mut::<3>(3).copy_from(&(centre_target - c));
        if err.norm() < 1e-5 {
            break;
        }
        let mut jac = DMatrix::zeros(6, 6);
        let h = 1e-6;
        for k in 0..6 {
            let mut qh = q.to_vec();
            qh[k] += h;
            let (ph, ch) = hand_keypoints(robot, &qh, palm, tips);
            jac.fixed_view_mut::<3, 1>(0, k).copy_from(&((ph - p) / h));
            jac.fixed_view_mut::<3, 1>(3, k).copy_from(&((ch - c) / h));
        }
        let jt = jac.transpose();
        let a = &jt * &jac + DMatrix::identity(6, 6) * lambda;
        if let Some(dq) = a.lu().solve(&(&jt * err)) {
            for k in 0..6 {
                q[k] = (q[k] + dq[k].clamp(-0.1, 0.1)).clamp(limits[k].0, limits[k].1);
            }
        }
    }
}

/// The built-in reference for `object` (canonical: object origin at xy = 0 on the table).
pub fn default_reference(robot: &Robot, object: &ObjectSpec) -> Result<Trajectory> {
    let palm = robot.body_index(JPOS_BODIES[0]).expect("Adroit palm");
    let tips: Vec<usize> = FINGERTIP_BODIES.iter().map(|n| robot.body_index(n).expect("Adroit fingertip")).collect();
    let jpos_idx: Vec<usize> = JPOS_BODIES.iter().map(|n| robot.body_index(n).expect("Adroit body")).collect();
    let dof = robot.dof();
    let names = robot.joint_names();
    let h = object.origin_height;
    // Grasp height: 60 % of the object's height, at most 12 cm above the table.
    let grasp_z = (1.2 * h).min(0.12).max(0.03);
    let centre = Vector3::new(0.0, 0.0, grasp_z);
    // The hand comes from -y (the forearm sits at y = -0.7): palm behind the object, slightly above.
    let palm_grasp = Vector3::new(0.0, -0.075, grasp_z + 0.035);
    let palm_pre = palm_grasp + Vector3::new(0.0, -0.03, 0.02);
    let palm_start = palm_grasp + Vector3::new(0.0, -0.22, 0.12);
    let mut frames_q: Vec<Vec<f64>> = vec![];
    let mut obj_t: Vec<Vector3<f64>> = vec![];
    let mut q = vec![0.0; dof];
    let finger = |alpha: f64, q: &mut Vec<f64>| {
        for (i, n) in names.iter().enumerate().skip(6) {
            q[i] = grasp_posture(n) * (0.15 + 0.85 * alpha);
        }
        for c in &robot.couplings {
            q[c.follower] = c.coeff * q[c.leader];
        }
    };
    let smooth = |x: f64| x * x * (3.0 - 2.0 * x);
    let base = Vector3::new(0.0, 0.0, h);
    for k in 0..APPROACH_FRAMES {
        let s = smooth(k as f64 / (APPROACH_FRAMES - 1) as f64);
        finger(0.0, &mut q);
        let pt = palm_start.lerp(&palm_pre, s);
        solve_root(robot, &mut q, pt, pt + (centre - palm_pre) + Vector3::new(0.0, 0.0, 0.0) * s, palm, &tips);
        frames_q.push(q.clone());
        obj_t.push(base);
    }
    for k in 1..=CLOSE_FRAMES {
        let s = smooth(k as f64 / CLOSE_FRAMES as f64);
        finger(s, &mut q);
        let pt = palm_pre.lerp(&palm_grasp, s);
        solve_root(robot, &mut q, pt, centre, palm, &tips);
        frames_q.push(q.clone());
        obj_t.push(base);
    }
    let q_grasp = q.clone();
    let (p_grasp, c_grasp) = hand_keypoints(robot, &q_grasp, palm, &tips);
    for k in 1..=LIFT_FRAMES {
        let s = smooth(k as f64 / LIFT_FRAMES as f64);
        let up = Vector3::new(0.0, 0.0, LIFT_HEIGHT * s);
        solve_root(robot, &mut q, p_grasp + up, c_grasp + up, palm, &tips);
        frames_q.push(q.clone());
        obj_t.push(base + up);
    }
    let jpos: Vec<Vec<Vector3<f64>>> = frames_q
        .iter()
        .map(|q| {
            let poses = robot.forward_kinematics(q);
            jpos_idx.iter().map(|&i| poses[i].translation.vector).collect()
        })
        .collect();
    let n = frames_q.len();
    Ok(Trajectory {
        object_name: object.id.clone(),
        robot_qpos: frames_q,
        robot_jpos: jpos,
        object_translation: obj_t,
        object_orientation: vec![UnitQuaternion::identity(); n],
        pregrasp_step: APPROACH_FRAMES - 1,
        source: PathBuf::from(format!("<built-in reference for {}>", object.id)),
    })
}
