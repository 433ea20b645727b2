//! Keeping an augmented Adroit reference within the root slides' ranges (ours, not upstream's).
//!
//! The augmentation ([`super::augment`]) moves the whole reference rigidly: the object's start by
//! the y shift and the yaw, its tail to a goal drawn in `goal_x` x `goal_y` x `goal_z`. The root
//! slides ARTx / ARTy / ARTz have fixed ranges (+-0.25, +-0.2, [-0.3, 0.5] m), and for far goals
//! the moved reference takes them up to 10-20 cm past their range. The servos clip such targets,
//! so the reference the residual policy corrects is no longer the hand the reward asks for: over
//! 1200 evaluation episodes of the committed policies, SR3 is 0.88 inside the range and 0.02 for
//! the 7 % of goals 10 cm or more past it (docs/results.md, "Session 22").
//!
//! Those hands are reachable by turning the root hinges instead: [`fit_root_in_range`] re-solves,
//! for every frame whose slides leave their range, the six root joints (slides and hinges, each
//! within its limits) that put the palm and the five fingertips where the unclipped frame puts
//! them, the fingers kept as the reference's (the Eq. 1 optimiser of
//! [`crate::retarget::optimizer`], frame to frame warm-started). The hand points of the reference
//! (`jpos`, what the hand reward compares with) are left as they are.

use super::augment::EpisodeReference;
use crate::error::Result;
use crate::model::robot::Robot;
use crate::retarget::optimizer::{RetargetConfig, Retargeter};
use rapier3d::na::Vector3;

/// The Adroit root joints (ARTx, ARTy, ARTz, ARRx, ARRy, ARRz): the first six of qpos.
pub const ROOT_JOINTS: [usize; 6] = [0, 1, 2, 3, 4, 5];
/// The root slides among them.
const ROOT_SLIDES: [usize; 3] = [0, 1, 2];
/// Iteration cap per re-solved frame (each is warm-started from the previous one).
const FIT_ITERS: usize = 60;

/// What [`fit_root_in_range`] changed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RootFit {
    /// Frames whose root was re-solved (pre-grasp window and manipulation together).
    pub frames: usize,
    /// Largest mean distance (m) over the palm and fingertips between a re-solved frame's hand and
    /// the unclipped frame's.
    pub worst_error: f64,
}

/// Re-solves the root joints of every frame of `episode` (pre-grasp window, then manipulation)
/// whose root slides lie outside their limits, within the limits; `bodies` are the hand bodies
/// fitted (the palm and the five fingertips of `robot_jpos`). Frames inside the range are kept.
pub fn fit_root_in_range(robot: &Robot, bodies: &[String], episode: &mut EpisodeReference) -> Result<RootFit> {
    let limits = robot.joint_limits();
    let outside = |q: &[f64]| ROOT_SLIDES.iter().any(|&i| q[i] < limits[i].0 || q[i] > limits[i].1);
    if !episode.pre_qpos.iter().chain(episode.qpos.iter()).any(|q| outside(q)) {
        return Ok(RootFit::default());
    }
    let solver = Retargeter::new(robot, bodies, RetargetConfig::default())?;
    let index: Vec<usize> = bodies.iter().map(|b| robot.body_index(b).expect("the retargeter checked the names")).collect();
    let mut fit = RootFit::default();
    // The previous frame as output (the warm start and temporal anchor of the next one).
    let mut prev: Option<Vec<f64>> = None;
    let mut prev_refit = false;
    for frames in [&mut episode.pre_qpos, &mut episode.qpos] {
        for q in frames.iter_mut() {
            if !outside(q) {
                prev = Some(q.clone());
                prev_refit = false;
                continue;
            }
            let poses = robot.forward_kinematics(q);
            let targets: Vec<Vector3<f64>> = index.iter().map(|&b| poses[b].translation.vector).collect();
            let mut start = q.clone();
            if let (Some(p), true) = (&prev, prev_refit) {
                start[..ROOT_JOINTS.len()].copy_from_slice(&p[..ROOT_JOINTS.len()]);
            }
            let anchor = prev.clone().unwrap_or_else(|| start.clone());
            let (solved, err) = solver.solve_joints(&start, &ROOT_JOINTS, &targets, &anchor, FIT_ITERS);
            q[..ROOT_JOINTS.len()].copy_from_slice(&solved[..ROOT_JOINTS.len()]);
            fit.frames += 1;
            fit.worst_error = fit.worst_error.max(err);
            prev = Some(q.clone());
            prev_refit = true;
        }
    }
    Ok(fit)
}
