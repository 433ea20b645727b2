//! `pregrasp_step` of a retargeted reference: the last frame before the hand first touches the
//! object when the reference is replayed kinematically in our simulator (spec section 1).
//!
//! Each frame the robot is teleported to its joint positions and the object to its pose; a touch is
//! an exact shape intersection between any robot collision shape and any convex piece of the object
//! (the colliders the simulator's contact queries use), no physics step in between.

use crate::error::{Result, VividexError};
use crate::model::objects::ObjectSpec;
use crate::model::robot::Robot;
use crate::sim::{Scene, SimConfig};
use rapier3d::na::Isometry3;
use rapier3d::parry::query::distance;
use std::sync::Arc;

/// Outcome of the kinematic replay.
#[derive(Clone, Debug, PartialEq)]
pub struct PregraspReplay {
    /// First frame in which the hand touches the object, if any.
    pub first_contact: Option<usize>,
    /// The `pregrasp_step` to store, in `[0, T-2]`: `first_contact - 1` (0 if the hand touches in
    /// frame 0); without any touch, the last frame before the object first moves more than
    /// [`OBJECT_MOTION`] from its first pose, else `T - 2`.
    pub pregrasp_step: usize,
}

/// Distance (m) under which a robot shape counts as touching the object. Calibrated on the 284
/// references of `trajectories/ycb` (replaying their own qpos and object poses): 3 mm gives the
/// stored `pregrasp_step` exactly on 220 of 284 and within one frame on 278; 0 mm (exact touch)
/// is one frame late on most (see `examples/pregrasp_agreement.rs`, docs/retarget.md).
pub const CONTACT_MARGIN: f64 = 0.003;

/// Object displacement (m) that marks the start of the manipulation when the hand never touches.
pub const OBJECT_MOTION: f64 = 0.005;

/// Replays `qpos` with the object at `object_poses` (body origin, world) and finds the first touch.
pub fn kinematic_pregrasp(
    robot: Arc<Robot>,
    object: ObjectSpec,
    qpos: &[Vec<f64>],
    object_poses: &[Isometry3<f64>],
) -> Result<PregraspReplay> {
    kinematic_pregrasp_with_margin(robot, object, qpos, object_poses, CONTACT_MARGIN)
}

/// [`kinematic_pregrasp`] with a touch distance `margin` (m) other than [`CONTACT_MARGIN`].
pub fn kinematic_pregrasp_with_margin(
    robot: Arc<Robot>,
    object: ObjectSpec,
    qpos: &[Vec<f64>],
    object_poses: &[Isometry3<f64>],
    margin: f64,
) -> Result<PregraspReplay> {
    let t = qpos.len();
    if t < 2 || object_poses.len() != t {
        return Err(VividexError::Value(format!(
            "kinematic replay needs T >= 2 frames of qpos and object poses, got {t} and {}",
            object_poses.len()
        )));
    }
    let mut scene = Scene::new(robot, Some(object), SimConfig::default())?;
    let mut first_contact = None;
    for (f, (q, pose)) in qpos.iter().zip(object_poses).enumerate() {
        scene.set_qpos(q)?;
        scene.set_object_pose(pose);
        if touches(&scene, margin) {
            first_contact = Some(f);
            break;
        }
    }
    let last = t - 2;
    let pregrasp_step = match first_contact {
        Some(f) => f.saturating_sub(1).min(last),
        None => {
            let p0 = object_poses[0].translation.vector;
            object_poses
                .iter()
                .position(|p| (p.translation.vector - p0).norm() > OBJECT_MOTION)
                .map(|f| f.saturating_sub(1).min(last))
                .unwrap_or(last)
        }
    };
    Ok(PregraspReplay { first_contact, pregrasp_step })
}

/// Whether any robot collider comes within `margin` of any object collider at the current poses.
pub fn touches(scene: &Scene, margin: f64) -> bool {
    let Some(obj) = &scene.object else { return false };
    let colliders = scene.colliders();
    let bodies = scene.bodies();
    let world = |h: rapier3d::prelude::ColliderHandle| {
        let c = &colliders[h];
        let parent = c.parent().map(|p| *bodies[p].position()).unwrap_or_else(|| *c.position());
        let local = c.position_wrt_parent().copied().unwrap_or_default();
        (parent * local, c.shape())
    };
    let object_parts: Vec<_> = obj.colliders.iter().map(|&h| world(h)).collect();
    scene.robot_colliders.iter().any(|&h| {
        let (p1, s1) = world(h);
        object_parts
            .iter()
            .any(|(p2, s2)| distance(&p1, s1, p2, *s2).map(|r| (r.distance as f64) <= margin).unwrap_or(false))
    })
}
