//! A human demonstration (per frame: 21 MANO hand joints and the object pose, world frame) to a
//! robot reference trajectory in the npz format of `trajectories/ycb` (spec section 1).
//!
//! Steps: scale the hand about its wrist (`hand_scale`), pick the robot's keypoints from its
//! correspondence table, solve Eq. 1 for the whole sequence, store `robot_jpos` = forward
//! kinematics of the robot's trajectory bodies, and find `pregrasp_step` by a kinematic replay.

use super::correspondence::{hand_table, MANO_JOINTS};
use super::optimizer::{RetargetConfig, RetargetOutput, Retargeter};
use super::pregrasp::kinematic_pregrasp;
use super::robots::jpos_bodies;
use crate::error::{Result, VividexError};
use crate::model::objects::ObjectSpec;
use crate::model::robot::Robot;
use crate::reference::Trajectory;
use rapier3d::na::{Isometry3, Vector3};
use std::path::PathBuf;
use std::sync::Arc;

/// One demonstration in the world frame of the simulator (table top at z = 0).
#[derive(Clone, Debug)]
pub struct HumanDemo {
    /// YCB id of the object (`006_mustard_bottle`).
    pub object_name: String,
    /// (T, 21) hand joints in MANO order (DexYCB `joint_3d`), metres.
    pub hand_joints: Vec<Vec<Vector3<f64>>>,
    /// (T,) object body-origin pose (DexYCB `pose_y` of the grasped object, in the world frame).
    pub object_poses: Vec<Isometry3<f64>>,
}

/// Options of [`retarget_demo`].
#[derive(Clone, Debug)]
pub struct DemoOptions {
    /// Human keypoints are scaled by this factor about the wrist before retargeting.
    pub hand_scale: f64,
    pub config: RetargetConfig,
    /// Warm start / temporal anchor of frame 0 instead of the mean of the joint limits.
    pub q_init: Option<Vec<f64>>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self { hand_scale: 1.0, config: RetargetConfig::default(), q_init: None }
    }
}

/// A retargeted demonstration.
#[derive(Clone, Debug)]
pub struct DemoResult {
    pub trajectory: Trajectory,
    pub retarget: RetargetOutput,
    /// First frame of hand-object contact in the kinematic replay.
    pub first_contact: Option<usize>,
    /// Robot bodies that followed the human keypoints (same order as the table).
    pub links: Vec<String>,
}

/// Retargets `demo` to `robot` (registered under its name in [`super::robots`]).
pub fn retarget_demo(robot: Arc<Robot>, object: ObjectSpec, demo: &HumanDemo, opts: &DemoOptions) -> Result<DemoResult> {
    let t = demo.hand_joints.len();
    if t < 2 {
        return Err(VividexError::Value(format!("a demonstration needs at least 2 frames, got {t}")));
    }
    if demo.object_poses.len() != t {
        return Err(VividexError::Value(format!(
            "hand joints have {t} frames but object poses have {}",
            demo.object_poses.len()
        )));
    }
    if !(opts.hand_scale > 0.0 && opts.hand_scale.is_finite()) {
        return Err(VividexError::Value(format!("hand_scale must be finite and > 0, got {}", opts.hand_scale)));
    }
    for (f, j) in demo.hand_joints.iter().enumerate() {
        if j.len() != MANO_JOINTS {
            return Err(VividexError::Value(format!(
                "hand joints frame {f} has {} joints, expected {MANO_JOINTS} (MANO order)",
                j.len()
            )));
        }
        if let Some(k) = j.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
            return Err(VividexError::Value(format!("joint_3d[{f}, {k}] is not finite")));
        }
    }
    let table = hand_table(&robot.name)?;
    let links: Vec<String> = table.iter().map(|(_, b)| b.to_string()).collect();
    let targets: Vec<Vec<Vector3<f64>>> = demo
        .hand_joints
        .iter()
        .map(|j| {
            let w = j[0];
            table.iter().map(|&(m, _)| w + (j[m] - w) * opts.hand_scale).collect()
        })
        .collect();
    let solver = Retargeter::new(&robot, &links, opts.config.clone())?;
    let out = solver.retarget(&targets, opts.q_init.as_deref())?;
    let jb = jpos_bodies(&robot.name)?;
    let jidx: Vec<usize> = jb
        .iter()
        .map(|b| {
            robot.body_index(b).ok_or_else(|| {
                VividexError::Value(format!("robot '{}' lacks its trajectory body '{b}'", robot.name))
            })
        })
        .collect::<Result<_>>()?;
    let robot_jpos: Vec<Vec<Vector3<f64>>> = out
        .qpos
        .iter()
        .map(|q| {
            let poses = robot.forward_kinematics(q);
            jidx.iter().map(|&i| poses[i].translation.vector).collect()
        })
        .collect();
    let replay = kinematic_pregrasp(robot.clone(), object, &out.qpos, &demo.object_poses)?;
    let trajectory = Trajectory {
        object_name: demo.object_name.clone(),
        robot_qpos: out.qpos.clone(),
        robot_jpos,
        object_translation: demo.object_poses.iter().map(|p| p.translation.vector).collect(),
        object_orientation: demo.object_poses.iter().map(|p| p.rotation).collect(),
        pregrasp_step: replay.pregrasp_step,
        source: PathBuf::from("<retargeted>"),
    };
    Ok(DemoResult { trajectory, retarget: out, first_contact: replay.first_contact, links })
}
