//! Actions of an arm + hand robot (the UR5 + Allegro, 22-D) turned into servo targets.
//!
//! Modes:
//! * [`ArmActionMode::Twist`] (upstream [SP], spec section 3): `a[0..6]` in [-1, 1] is the palm
//!   twist `(v, w)` in the world frame scaled by [`MAX_LINEAR_SPEED`] / [`MAX_ANGULAR_SPEED`],
//!   turned into arm joint targets by damped least squares (lambda 0.05) on the palm Jacobian,
//!   joint velocities clipped to +-pi rad/s and integrated over one control step from the joints
//!   `q` the caller passes (the previous targets keep the drives' lag from eating the motion; the
//!   measured joints are the other choice); `a[6..22]` maps linearly onto the finger joint limits (absolute targets).
//! * [`ArmActionMode::Joint`]: every target absolute; the arm's `a[0..6]` is a joint velocity
//!   (`a * pi` rad/s over one control step, the twist mode's clip), fingers as above.
//! * [`ArmActionMode::Relative`]: target = reference qpos of the step + `a * bound` (rad): arm
//!   `bound = arm_bound`, fingers `bound = finger_bound * half range`.

use crate::error::{Result, VividexError};
use crate::model::ik;
use crate::model::robot::Robot;
use rapier3d::na::Vector6;

/// Twist action scale (m/s). Spec section 3 ([SP]).
pub const MAX_LINEAR_SPEED: f64 = 1.0;
/// Twist action scale (rad/s). Spec section 3 ([SP]).
pub const MAX_ANGULAR_SPEED: f64 = 1.0;
/// Default bounds of the relative mode: arm (rad), fingers (fraction of the half range).
pub const DEFAULT_RELATIVE_BOUNDS: (f64, f64) = (0.1, 0.25);

/// How a 22-D action becomes servo targets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ArmActionMode {
    Twist,
    Joint,
    Relative { arm_bound: f64, finger_bound: f64 },
}

impl ArmActionMode {
    /// Parses `"twist"`, `"joint"` or `"relative"`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "twist" => Ok(Self::Twist),
            "joint" => Ok(Self::Joint),
            "relative" => {
                let (arm_bound, finger_bound) = DEFAULT_RELATIVE_BOUNDS;
                Ok(Self::Relative { arm_bound, finger_bound })
            }
            other => Err(VividexError::unknown("arm action mode", other, &["twist", "joint", "relative"])),
        }
    }
}

/// The action layout of an arm + hand robot.
#[derive(Clone, Debug)]
pub struct ArmHandAction {
    pub mode: ArmActionMode,
    /// Number of arm joints (qpos `0..arm_dof`), the rest are fingers.
    pub arm_dof: usize,
    /// The end-effector body (palm).
    pub palm: usize,
    /// Control step (s) over which arm velocities are integrated.
    pub dt: f64,
}

impl ArmHandAction {
    /// Servo targets (one per joint, qpos order) for `action` from joints `q`; `reference` is
    /// the reference qpos of this step (used by the relative mode only).
    pub fn targets(&self, robot: &Robot, q: &[f64], action: &[f64], reference: Option<&[f64]>) -> Result<Vec<f64>> {
        let n = robot.dof();
        if action.len() != n || q.len() != n {
            return Err(VividexError::Value(format!("action must have shape ({n},), got ({},)", action.len())));
        }
        if let Some(i) = action.iter().position(|x| !x.is_finite()) {
            return Err(VividexError::Value(format!("action[{i}] is not finite ({})", action[i])));
        }
        let a: Vec<f64> = action.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
        let limits = robot.joint_limits();
        let finger_abs = |i: usize| {
            let (lo, hi) = limits[i];
            0.5 * (lo + hi) + a[i] * 0.5 * (hi - lo)
        };
        let mut t = vec![0.0; n];
        match self.mode {
            ArmActionMode::Twist => {
                let twist = Vector6::new(
                    a[0] * MAX_LINEAR_SPEED,
                    a[1] * MAX_LINEAR_SPEED,
                    a[2] * MAX_LINEAR_SPEED,
                    a[3] * MAX_ANGULAR_SPEED,
                    a[4] * MAX_ANGULAR_SPEED,
                    a[5] * MAX_ANGULAR_SPEED,
                );
                let arm = ik::twist_to_targets(
                    robot,
                    q,
                    self.palm,
                    0..self.arm_dof,
                    &twist,
                    self.dt,
                    ik::DLS_LAMBDA,
                    ik::MAX_JOINT_SPEED,
                );
                t[..self.arm_dof].copy_from_slice(&arm);
                for (i, ti) in t.iter_mut().enumerate().skip(self.arm_dof) {
                    *ti = finger_abs(i);
                }
            }
            ArmActionMode::Joint => {
                for (i, ti) in t.iter_mut().enumerate() {
                    *ti = if i < self.arm_dof {
                        (q[i] + a[i] * ik::MAX_JOINT_SPEED * self.dt).clamp(limits[i].0, limits[i].1)
                    } else {
                        finger_abs(i)
                    };
                }
            }
            ArmActionMode::Relative { arm_bound, finger_bound } => {
                let r = reference.ok_or_else(|| VividexError::Value("relative actions need a reference".into()))?;
                for i in 0..n {
                    let (lo, hi) = limits[i];
                    let bound = if i < self.arm_dof { arm_bound } else { finger_bound * 0.5 * (hi - lo) };
                    t[i] = (r[i] + a[i] * bound).clamp(lo, hi);
                }
            }
        }
        Ok(t)
    }
}
