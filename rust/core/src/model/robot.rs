//! A robot as the simulator and the tasks see it: bodies in tree order, one generalized coordinate
//! per joint (qpos order = MJCF order), position actuators, finger coupling tendons, and forward
//! kinematics in f64 (independent of the physics engine, used by tests, rewards and retargeting).

use super::mjcf::{ActuatorLaw, BodySpec, JointKind, JointSpec, MjcfModel};
use crate::error::{Result, VividexError};
use rapier3d::na::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// A position servo on one joint.
#[derive(Clone, Debug)]
pub struct Actuator {
    pub name: String,
    /// Index into the robot's joints (= qpos index).
    pub joint: usize,
    pub ctrlrange: (f64, f64),
    /// Stiffness of the position servo (N/m or Nm/rad).
    pub kp: f64,
    /// Largest servo force (N or Nm), `None` for unlimited (MJCF servos). Enforced only with
    /// `SimConfig::servo_force_limits`: the scene then drives the joint with a rapier joint motor
    /// (stiffness kp, the joint's damping) whose impulse is clipped at `force_limit x dt`.
    pub force_limit: Option<f64>,
}

/// An equality coupling `q[follower] = coeff * q[leader]` derived from a two-joint fixed tendon
/// with a narrow range (the Adroit `T_*J1c` tendons couple the middle and distal finger joints).
#[derive(Clone, Debug)]
pub struct Coupling {
    pub tendon: String,
    pub leader: usize,
    pub follower: usize,
    pub coeff: f64,
}

/// A kinematic tree with actuators.
#[derive(Clone, Debug)]
pub struct Robot {
    pub name: String,
    /// Bodies in tree order (parents first).
    pub bodies: Vec<BodySpec>,
    /// `(body index, joint)` in qpos order.
    pub joints: Vec<(usize, JointSpec)>,
    pub actuators: Vec<Actuator>,
    pub couplings: Vec<Coupling>,
    /// Pose of the tree's parent frame in the world (identity for MJCF worldbody children).
    pub base: Isometry3<f64>,
}

impl Robot {
    /// Builds a robot from the subtree of `model` rooted at the body `root`.
    pub fn from_mjcf(name: &str, model: &MjcfModel, root: &str) -> Result<Self> {
        let root_index = model.body_index(root).ok_or_else(|| {
            VividexError::format(&model.source, format!("no body named '{root}' in the model"))
        })?;
        // Collect the subtree (tree order is preserved because parents precede children).
        let mut keep = vec![false; model.bodies.len()];
        let mut remap = vec![usize::MAX; model.bodies.len()];
        let mut bodies = Vec::new();
        for (i, b) in model.bodies.iter().enumerate() {
            let inside = i == root_index || b.parent.map(|p| keep[p]).unwrap_or(false);
            if inside {
                keep[i] = true;
                remap[i] = bodies.len();
                let mut nb = b.clone();
                nb.parent = if i == root_index { None } else { b.parent.map(|p| remap[p]) };
                bodies.push(nb);
            }
        }
        let joints: Vec<(usize, JointSpec)> = bodies
            .iter()
            .enumerate()
            .flat_map(|(i, b)| b.joints.iter().cloned().map(move |j| (i, j)))
            .collect();
        let joint_index = |n: &str| joints.iter().position(|(_, j)| j.name == n);
        let mut actuators = Vec::new();
        for a in &model.actuators {
            let j = joint_index(&a.joint).ok_or_else(|| {
                VividexError::format(&model.source, format!("actuator {} drives unknown joint {}", a.name, a.joint))
            })?;
            let kp = match a.law {
                ActuatorLaw::Position { kp } => kp,
                ActuatorLaw::General { gain, bias1 } => {
                    // An affine servo `gain ctrl + bias1 q` is a position servo of stiffness -bias1
                    // towards gain/-bias1 ctrl; only the unit-ratio case is a plain servo.
                    if (gain + bias1).abs() > 1e-9 && gain != 0.0 {
                        return Err(VividexError::format(
                            &model.source,
                            format!(
                                "actuator {}: general gain {gain} / bias {bias1} is not a position servo; \
                                 apply the upstream actuator patch first",
                                a.name
                            ),
                        ));
                    }
                    -bias1
                }
            };
            actuators.push(Actuator { name: a.name.clone(), joint: j, ctrlrange: a.ctrlrange, kp, force_limit: None });
        }
        let mut couplings = Vec::new();
        for t in &model.tendons {
            if t.terms.len() != 2 {
                continue;
            }
            let narrow = t.range.map(|(lo, hi)| (hi - lo) <= 0.0025).unwrap_or(false);
            if !narrow {
                continue;
            }
            // c_a q_a + c_b q_b = 0  =>  q_b = -(c_a / c_b) q_a.
            let (ja, ca) = (&t.terms[0].0, t.terms[0].1);
            let (jb, cb) = (&t.terms[1].0, t.terms[1].1);
            if let (Some(a), Some(b)) = (joint_index(ja), joint_index(jb)) {
                let (leader, follower, coeff) = if a < b { (a, b, -ca / cb) } else { (b, a, -cb / ca) };
                couplings.push(Coupling { tendon: t.name.clone(), leader, follower, coeff });
            }
        }
        let base = match bodies.first().and_then(|_| model.bodies[root_index].parent) {
            None => Isometry3::identity(),
            Some(_) => {
                // Compose the poses of the ancestors (all joint-free in the models we load).
                let mut chain = vec![];
                let mut p = model.bodies[root_index].parent;
                while let Some(i) = p {
                    chain.push(i);
                    p = model.bodies[i].parent;
                }
                chain.iter().rev().fold(Isometry3::identity(), |acc, &i| {
                    acc * body_local(&model.bodies[i])
                })
            }
        };
        Ok(Robot { name: name.to_string(), bodies, joints, actuators, couplings, base })
    }

    /// Number of generalized coordinates.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Index of the body called `name`.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|(_, j)| j.name == name)
    }

    /// Joint names in qpos order.
    pub fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|(_, j)| j.name.clone()).collect()
    }

    /// Joint limits in qpos order (unlimited joints get +-inf).
    pub fn joint_limits(&self) -> Vec<(f64, f64)> {
        self.joints
            .iter()
            .map(|(_, j)| j.range.unwrap_or((f64::NEG_INFINITY, f64::INFINITY)))
            .collect()
    }

    /// World pose of every body for the joint positions `q` (qpos order).
    pub fn forward_kinematics(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(self.bodies.len());
        let mut qi = 0;
        for b in &self.bodies {
            let parent = match b.parent {
                Some(p) => poses[p],
                None => self.base,
            };
            let mut pose = parent * body_local(b);
            for j in &b.joints {
                let value = q.get(qi).copied().unwrap_or(0.0);
                qi += 1;
                pose *= joint_motion(j, value);
            }
            poses.push(pose);
        }
        poses
    }
}

/// Pose of a body in its parent frame at zero joint positions.
pub fn body_local(b: &BodySpec) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(b.pos), b.quat)
}

/// The rigid motion a joint applies at position `q`, in the body frame.
pub fn joint_motion(j: &JointSpec, q: f64) -> Isometry3<f64> {
    match j.kind {
        JointKind::Slide => Isometry3::from_parts(Translation3::from(j.axis * q), UnitQuaternion::identity()),
        JointKind::Hinge => {
            let r = UnitQuaternion::from_scaled_axis(j.axis * q);
            // Rotation about an axis through j.pos: T(p) R T(-p).
            let t: Vector3<f64> = j.pos - r * j.pos;
            Isometry3::from_parts(Translation3::from(t), r)
        }
    }
}
