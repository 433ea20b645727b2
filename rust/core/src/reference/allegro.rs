//! The Allegro references (`trajectories/allegro/*.npz`, [SP]) and their conversion to the
//! UR5 + Allegro robot's joints.
//!
//! What the files hold (checked against the data, see `model::ur5_allegro`):
//! * `robot_qpos` (T, 22): the floating Allegro hand (6 root coordinates, then 16 finger joints);
//! * `robot_jpos` (N, 5, 3) and `object_translation` / `object_orientation` (N, ...) with N <= T:
//!   frames `0..K` follow `robot_qpos` frame by frame; frames `K..N` are the retargeted relocate
//!   tail (the hand points and the object move together towards the goal) and have no qpos;
//! * object positions with the object starting at xy = (0, 0).
//!
//! [`AllegroTrajectory::to_arm`] turns it into a [`Trajectory`] of the arm robot in the SAPIEN
//! scene: object start moved to `object_start`, the palm pose of every frame solved for the UR5
//! by damped least squares (warm-started frame to frame), the fingers taken from the reference
//! (tail frames: the palm translated with the hand points, the fingers of frame `K - 1`).

use super::augment::euler_xyz_from;
use super::npz::{read_npz, NpyArray};
use super::trajectory::Trajectory;
use crate::error::{Result, VividexError};
use crate::math::quat_wxyz;
use crate::model::robot::Robot;
use crate::model::{ik, ur5_allegro};
use rapier3d::na::{Isometry3, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

/// An Allegro reference as stored.
#[derive(Clone, Debug)]
pub struct AllegroTrajectory {
    pub object_name: String,
    /// (T, 22) floating-hand qpos.
    pub qpos: Vec<Vec<f64>>,
    /// (N, 5) palm, thumb, index, middle, ring tip positions.
    pub jpos: Vec<Vec<Vector3<f64>>>,
    pub object_translation: Vec<Vector3<f64>>,
    pub object_orientation: Vec<UnitQuaternion<f64>>,
    pub pregrasp_step: usize,
    /// Frames `0..qpos_frames` of `jpos` follow `qpos`; the rest is the retargeted tail.
    pub qpos_frames: usize,
    pub source: PathBuf,
}

fn numeric(path: &Path, a: &std::collections::BTreeMap<String, NpyArray>, key: &str) -> Result<(Vec<usize>, Vec<f64>)> {
    match a.get(key) {
        Some(NpyArray::Numeric { shape, data, .. }) => Ok((shape.clone(), data.clone())),
        Some(_) => Err(VividexError::format(path, format!("key '{key}' must be numeric"))),
        None => Err(VividexError::format(path, format!("missing key '{key}'"))),
    }
}

impl AllegroTrajectory {
    /// Loads and validates an Allegro reference.
    pub fn load(path: &Path) -> Result<Self> {
        if !path.exists() {
            return Err(VividexError::io(path, "trajectory file does not exist".into()));
        }
        let a = read_npz(path)?;
        let (qs, q) = numeric(path, &a, "robot_qpos")?;
        if qs.len() != 2 || qs[1] != 22 || qs[0] < 2 {
            return Err(VividexError::format(path, format!("key 'robot_qpos' must have shape (T, 22), got {qs:?}")));
        }
        let (js, j) = numeric(path, &a, "robot_jpos")?;
        if js.len() != 3 || js[1] != 5 || js[2] != 3 || js[0] > qs[0] || js[0] < 2 {
            return Err(VividexError::format(path, format!("key 'robot_jpos' must have shape (N <= {}, 5, 3), got {js:?}", qs[0])));
        }
        let n = js[0];
        let (ts, tr) = numeric(path, &a, "object_translation")?;
        let (os, or) = numeric(path, &a, "object_orientation")?;
        if ts != [n, 3] || os != [n, 4] {
            return Err(VividexError::format(path, format!("object arrays must have shapes ({n}, 3) and ({n}, 4), got {ts:?} {os:?}")));
        }
        let (_, p) = numeric(path, &a, "pregrasp_step")?;
        let pregrasp = p.first().copied().unwrap_or(-1.0);
        if pregrasp < 0.0 || pregrasp as usize >= n - 1 {
            return Err(VividexError::format(path, format!("key 'pregrasp_step' = {pregrasp} must lie in [0, {}]", n - 2)));
        }
        let object_name = match a.get("object_name") {
            Some(NpyArray::Str(s)) => s.clone(),
            _ => return Err(VividexError::format(path, "missing key 'object_name' (a string)".into())),
        };
        let qpos: Vec<Vec<f64>> = (0..qs[0]).map(|t| q[t * 22..(t + 1) * 22].to_vec()).collect();
        let jpos: Vec<Vec<Vector3<f64>>> = (0..n)
            .map(|t| (0..5).map(|k| Vector3::new(j[t * 15 + k * 3], j[t * 15 + k * 3 + 1], j[t * 15 + k * 3 + 2])).collect())
            .collect();
        // The palm is at Rz(pi) (x, y, z) of the root coordinates.
        let qpos_frames = (0..n)
            .take_while(|&t| {
                let palm = Vector3::new(-qpos[t][0], -qpos[t][1], qpos[t][2]);
                (palm - jpos[t][0]).norm() < 1e-9
            })
            .count();
        if qpos_frames <= pregrasp as usize {
            return Err(VividexError::format(path, format!("robot_jpos follows robot_qpos for only {qpos_frames} frames")));
        }
        Ok(Self {
            object_name,
            qpos,
            jpos,
            object_translation: (0..n).map(|t| Vector3::new(tr[3 * t], tr[3 * t + 1], tr[3 * t + 2])).collect(),
            object_orientation: (0..n).map(|t| quat_wxyz([or[4 * t], or[4 * t + 1], or[4 * t + 2], or[4 * t + 3]])).collect(),
            pregrasp_step: pregrasp as usize,
            qpos_frames,
            source: path.to_path_buf(),
        })
    }

    /// Converts to the arm robot (module docs). Returns the trajectory (N frames, 22-D arm + hand
    /// qpos, jpos and object in the scene's world frame) and the worst palm IK residual (m, rad).
    pub fn to_arm(&self, arm: &Robot, floating: &Robot, object_start: [f64; 2]) -> Result<(Trajectory, f64, f64)> {
        let palm_arm = arm
            .body_index(ur5_allegro::PALM_BODY)
            .ok_or_else(|| VividexError::Value(format!("robot {} has no body {}", arm.name, ur5_allegro::PALM_BODY)))?;
        let palm_f = floating
            .body_index(ur5_allegro::PALM_BODY)
            .ok_or_else(|| VividexError::Value(format!("robot {} has no body {}", floating.name, ur5_allegro::PALM_BODY)))?;
        let shift = Vector3::new(object_start[0], object_start[1], 0.0);
        let n = self.jpos.len();
        let k = self.qpos_frames;
        let mut q = ur5_allegro::initial_qpos(arm);
        let (mut worst_p, mut worst_w) = (0.0f64, 0.0f64);
        let mut out_q = Vec::with_capacity(n);
        let last_palm: Isometry3<f64> = floating.forward_kinematics(&self.qpos[k - 1])[palm_f];
        for t in 0..n {
            let (mut target, fingers) = if t < k {
                (floating.forward_kinematics(&self.qpos[t])[palm_f], &self.qpos[t][6..])
            } else {
                let mut p = last_palm;
                p.translation.vector += self.jpos[t][0] - self.jpos[k - 1][0];
                (p, &self.qpos[k - 1][6..])
            };
            target.translation.vector += shift;
            q[ur5_allegro::ARM_DOF..].copy_from_slice(fingers);
            let (sol, ep, ew) = ik::solve_pose(arm, &q, palm_arm, 0..ur5_allegro::ARM_DOF, &target, 300);
            worst_p = worst_p.max(ep);
            worst_w = worst_w.max(ew);
            q = sol;
            out_q.push(q.clone());
        }
        let t = Trajectory {
            object_name: self.object_name.clone(),
            robot_qpos: out_q,
            robot_jpos: self.jpos.iter().map(|f| f.iter().map(|x| x + shift).collect()).collect(),
            object_translation: self.object_translation.iter().map(|x| x + shift).collect(),
            object_orientation: self.object_orientation.clone(),
            pregrasp_step: self.pregrasp_step,
            source: self.source.clone(),
        };
        Ok((t, worst_p, worst_w))
    }

    /// The reference in "palm form", the representation the tasks augment (the arm joints come
    /// from IK at each reset): per frame `(x, y, z, rx, ry, rz)` of the palm in the world
    /// (rotation `Rx(rx) Ry(ry) Rz(rz)`, the branch nearest the previous frame), then the 16
    /// finger joints. Tail frames (no qpos) move the last palm pose with the hand points and keep
    /// the fingers of frame `K - 1`, as [`Self::to_arm`]. Positions as stored (object start xy 0).
    pub fn to_palm_form(&self, floating: &Robot) -> Result<Trajectory> {
        let palm_f = floating
            .body_index(ur5_allegro::PALM_BODY)
            .ok_or_else(|| VividexError::Value(format!("robot {} has no body {}", floating.name, ur5_allegro::PALM_BODY)))?;
        let k = self.qpos_frames;
        let last_palm: Isometry3<f64> = floating.forward_kinematics(&self.qpos[k - 1])[palm_f];
        let mut near = [0.0; 3];
        let mut out = Vec::with_capacity(self.jpos.len());
        for t in 0..self.jpos.len() {
            let (pose, fingers) = if t < k {
                (floating.forward_kinematics(&self.qpos[t])[palm_f], &self.qpos[t][6..])
            } else {
                let mut p = last_palm;
                p.translation.vector += self.jpos[t][0] - self.jpos[k - 1][0];
                (p, &self.qpos[k - 1][6..])
            };
            let (a, b, c) = euler_xyz_from(&pose.rotation, near);
            near = [a, b, c];
            let p = pose.translation.vector;
            let mut q = vec![p.x, p.y, p.z, a, b, c];
            q.extend_from_slice(fingers);
            out.push(q);
        }
        Ok(Trajectory {
            object_name: self.object_name.clone(),
            robot_qpos: out,
            robot_jpos: self.jpos.clone(),
            object_translation: self.object_translation.clone(),
            object_orientation: self.object_orientation.clone(),
            pregrasp_step: self.pregrasp_step,
            source: self.source.clone(),
        })
    }
}
