//! Per-episode reference augmentation (spec section 1, [MJ] `control.py::initialize_episode`):
//! rotate the canonical reference about world z through the origin, translate it, then retarget its
//! tail to the episode's goal. Object poses, hand points and the Adroit root joints are transformed
//! consistently (the upstream pivot bug, which used qpos[1] as world y, is not reproduced).

use super::trajectory::Reference;
use crate::math::euler_xyz_intrinsic;
use rapier3d::na::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

/// How the tail of the reference is bent toward the goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TailMode {
    /// Straight line, constant orientation (relocate).
    Relocate,
    /// Rotate about world y up to `angle` while moving (pour: -2 pi / 3).
    Pour { angle: f64 },
    /// Rotate about world x up to `angle`, then `descent_steps` frames of `descent` m down (place).
    Place { angle: f64, descent_steps: usize, descent: f64 },
}

/// Parameters of the tail retargeting.
#[derive(Clone, Copy, Debug)]
pub struct TailParams {
    pub mode: TailMode,
    /// Truncate at the first frame where the object rose more than this above frame 0 (m).
    pub lift_truncation: f64,
    /// Waypoint spacing (m).
    pub waypoint_spacing: f64,
    /// Pour and place: the goal height is replaced by the keyframe height.
    pub goal_z_from_keyframe: bool,
    /// Frames over which the tail slows down to rest at the goal (0 = upstream: constant
    /// `waypoint_spacing` up to the goal, then a stop). Ours, see [`tail_offsets`].
    pub ease_steps: usize,
}

/// Distances along the tail (from its start, m) of the waypoints, the last one at `dist`.
///
/// Upstream ([MJ] `reference.py`): `floor(dist / spacing)` waypoints `spacing` apart, then the goal,
/// i.e. the reference moves at `spacing` per control step (0.8 m/s at 2 cm / 25 ms) and stops
/// dead at the goal. With `ease_steps = E > 0` the last stretch decelerates linearly: spacings
/// proportional to E, E-1, ..., 1 that cover what is left after the constant-speed part, so the
/// reference arrives at rest. The kp 175 root servos (docs/results.md) cannot stop the loaded hand
/// from 0.8 m/s in one step; policies trained on the abrupt stop overshoot the goal by 5-8 cm.
pub fn tail_offsets(dist: f64, spacing: f64, ease_steps: usize) -> Vec<f64> {
    if ease_steps == 0 {
        let n = (dist / spacing).floor() as usize;
        let mut s: Vec<f64> = (1..=n).map(|k| spacing * k as f64).collect();
        s.push(dist);
        return s;
    }
    let e = ease_steps as f64;
    let ease_len = spacing * e / 2.0;
    let cruise = ((dist - ease_len).max(0.0) / spacing).floor() as usize;
    let mut s: Vec<f64> = (1..=cruise).map(|k| spacing * k as f64).collect();
    let rest = dist - spacing * cruise as f64;
    let weight = e * (e + 1.0) / 2.0;
    let mut at = spacing * cruise as f64;
    for j in 0..ease_steps {
        at += rest * (e - j as f64) / weight;
        s.push(at);
    }
    *s.last_mut().unwrap() = dist;
    s
}

/// The mapping between the Adroit root joints and a world pose of the forearm.
#[derive(Clone, Debug)]
pub struct RootFrame {
    /// Forearm body pose at zero joints.
    pub base: Isometry3<f64>,
}

impl RootFrame {
    /// The frame of a robot's root body (the Adroit forearm) at zero joints.
    pub fn of(robot: &crate::model::robot::Robot) -> Self {
        RootFrame { base: robot.base * crate::model::robot::body_local(&robot.bodies[0]) }
    }

    /// World position and orientation of the forearm for the first 6 joints.
    pub fn world_pose(&self, q: &[f64]) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let p = self.base.translation.vector + self.base.rotation * Vector3::new(q[0], q[1], q[2]);
        let r = self.base.rotation * euler_xyz_intrinsic(q[3], q[4], q[5]);
        (p, r)
    }

    /// Applies the world rigid motion `m` to the hand pose encoded in `q[..6]`.
    pub fn transform(&self, q: &mut [f64], m: &Isometry3<f64>) {
        let (p, r) = self.world_pose(q);
        let p2 = m.rotation * p + m.translation.vector;
        let local = self.base.rotation.inverse() * (p2 - self.base.translation.vector);
        q[0] = local.x;
        q[1] = local.y;
        q[2] = local.z;
        let rj = self.base.rotation.inverse() * m.rotation * r;
        let (a, b, c) = euler_xyz_from(&rj, [q[3], q[4], q[5]]);
        q[3] = a;
        q[4] = b;
        q[5] = c;
    }

    /// Translates the hand in world coordinates.
    pub fn translate(&self, q: &mut [f64], d: &Vector3<f64>) {
        let local = self.base.rotation.inverse() * d;
        q[0] += local.x;
        q[1] += local.y;
        q[2] += local.z;
    }
}

/// Intrinsic xyz Euler angles of `r` (R = Rx(a) Ry(b) Rz(c)), the branch closest to `near`.
pub fn euler_xyz_from(r: &UnitQuaternion<f64>, near: [f64; 3]) -> (f64, f64, f64) {
    let m: Matrix3<f64> = *r.to_rotation_matrix().matrix();
    let b = m[(0, 2)].clamp(-1.0, 1.0).asin();
    let a = (-m[(1, 2)]).atan2(m[(2, 2)]);
    let c = (-m[(0, 1)]).atan2(m[(0, 0)]);
    let wrap = |x: f64, target: f64| {
        let two_pi = 2.0 * std::f64::consts::PI;
        x + ((target - x) / two_pi).round() * two_pi
    };
    let pi = std::f64::consts::PI;
    let s1 = (wrap(a, near[0]), wrap(b, near[1]), wrap(c, near[2]));
    let s2 = (wrap(a + pi, near[0]), wrap(pi - b, near[1]), wrap(c + pi, near[2]));
    let d = |s: (f64, f64, f64)| (s.0 - near[0]).abs() + (s.1 - near[1]).abs() + (s.2 - near[2]).abs();
    if d(s1) <= d(s2) {
        s1
    } else {
        s2
    }
}

/// The reference of one episode.
#[derive(Clone, Debug)]
pub struct EpisodeReference {
    /// Pre-grasp window, frames `start_step..=pregrasp_step` (length = pregrasp steps).
    pub pre_qpos: Vec<Vec<f64>>,
    pub pre_jpos: Vec<Vec<Vector3<f64>>>,
    /// Manipulation part after augmentation and tail retargeting.
    pub qpos: Vec<Vec<f64>>,
    pub jpos: Vec<Vec<Vector3<f64>>>,
    pub object_pos: Vec<Vector3<f64>>,
    pub object_quat: Vec<UnitQuaternion<f64>>,
    pub goal: Vector3<f64>,
}

impl EpisodeReference {
    /// Number of pre-grasp steps.
    pub fn pregrasp_steps(&self) -> usize {
        self.pre_qpos.len()
    }
    /// Manipulation length L.
    pub fn len(&self) -> usize {
        self.qpos.len()
    }
    /// Whether the manipulation part is empty.
    pub fn is_empty(&self) -> bool {
        self.qpos.is_empty()
    }
    /// Initial object pose.
    pub fn object_init(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.object_pos[0]), self.object_quat[0])
    }
}

/// Builds the episode reference: rigid motion `m` (yaw about world z, then translation) applied to
/// the canonical reference, then the tail retargeted to `goal`.
pub fn augment(reference: &Reference, root: Option<&RootFrame>, m: &Isometry3<f64>, goal: Vector3<f64>, tail: &TailParams) -> EpisodeReference {
    let tq = |q: &Vec<f64>| {
        let mut q = q.clone();
        if let Some(r) = root {
            r.transform(&mut q, m);
        }
        q
    };
    let tj = |j: &Vec<Vector3<f64>>| j.iter().map(|x| m.rotation * x + m.translation.vector).collect::<Vec<_>>();
    let s = reference.start_step;
    let pre_qpos: Vec<Vec<f64>> = reference.pre_qpos[s..].iter().map(tq).collect();
    let pre_jpos: Vec<Vec<Vector3<f64>>> = reference.pre_jpos[s..].iter().map(tj).collect();
    let mut qpos: Vec<Vec<f64>> = reference.qpos.iter().map(tq).collect();
    let mut jpos: Vec<Vec<Vector3<f64>>> = reference.jpos.iter().map(tj).collect();
    let mut object_pos: Vec<Vector3<f64>> = reference.object_pos.iter().map(|x| m.rotation * x + m.translation.vector).collect();
    let mut object_quat: Vec<UnitQuaternion<f64>> = reference.object_quat.iter().map(|q| m.rotation * q).collect();

    // Truncate at the first frame that lifted more than the threshold (keep it).
    let z0 = object_pos[0].z;
    if let Some(i) = object_pos.iter().position(|p| p.z - z0 > tail.lift_truncation) {
        let keep = i + 1;
        qpos.truncate(keep);
        jpos.truncate(keep);
        object_pos.truncate(keep);
        object_quat.truncate(keep);
    }
    let mut goal = goal;
    let last = *object_pos.last().unwrap();
    if tail.goal_z_from_keyframe {
        goal.z = last.z;
    }
    let last_q = qpos.last().unwrap().clone();
    let last_j = jpos.last().unwrap().clone();
    let last_quat = *object_quat.last().unwrap();
    let delta = goal - last;
    let dist = delta.norm();
    let push = |pos: Vector3<f64>, rot: UnitQuaternion<f64>, qpos: &mut Vec<Vec<f64>>, jpos: &mut Vec<Vec<Vector3<f64>>>, object_pos: &mut Vec<Vector3<f64>>, object_quat: &mut Vec<UnitQuaternion<f64>>| {
        // The hand follows the object rigidly: same rotation about the object, same translation.
        let rel = rot * last_quat.inverse();
        let motion = Isometry3::from_parts(Translation3::from(pos - rel * last), rel);
        let mut q = last_q.clone();
        if let Some(r) = root {
            r.transform(&mut q, &motion);
        }
        qpos.push(q);
        jpos.push(last_j.iter().map(|x| motion * rapier3d::na::Point3::from(*x)).map(|p| p.coords).collect());
        object_pos.push(pos);
        object_quat.push(rot);
    };
    let rot_at = |frac: f64| -> UnitQuaternion<f64> {
        match tail.mode {
            TailMode::Relocate => last_quat,
            TailMode::Pour { angle } => UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle * frac) * last_quat,
            TailMode::Place { angle, .. } => UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angle * frac) * last_quat,
        }
    };
    let offsets = tail_offsets(dist, tail.waypoint_spacing, tail.ease_steps);
    let dir = if dist > 0.0 { delta / dist } else { Vector3::zeros() };
    // Upstream: `floor(dist / spacing)` waypoints (all offsets but the last, `dist`), then the goal
    // pushed as its own frame. Eased: the last eased waypoint is the goal.
    let waypoints = if tail.ease_steps == 0 { offsets.len() - 1 } else { offsets.len() };
    for (k, off) in offsets.iter().take(waypoints).enumerate() {
        // Pour and place: the rotation grows linearly over the waypoints, reaching the full angle
        // at the last one ([MJ] `reference.py`: rotation_step = angle / num_step).
        let frac = (k + 1) as f64 / waypoints as f64;
        push(last + dir * *off, rot_at(frac), &mut qpos, &mut jpos, &mut object_pos, &mut object_quat);
    }
    if let TailMode::Place { descent_steps, descent, .. } = tail.mode {
        // [MJ]: no goal frame; the descent starts at the last waypoint (the goal when there is
        // none) and its last frame is the episode goal.
        let start = if waypoints == 0 { goal } else { *object_pos.last().unwrap() };
        if waypoints == 0 {
            push(goal, rot_at(1.0), &mut qpos, &mut jpos, &mut object_pos, &mut object_quat);
        }
        for k in 1..=descent_steps {
            let pos = start - Vector3::new(0.0, 0.0, descent * k as f64);
            push(pos, rot_at(1.0), &mut qpos, &mut jpos, &mut object_pos, &mut object_quat);
        }
        goal = *object_pos.last().unwrap();
    } else if tail.ease_steps == 0 {
        push(goal, rot_at(1.0), &mut qpos, &mut jpos, &mut object_pos, &mut object_quat);
    }
    EpisodeReference { pre_qpos, pre_jpos, qpos, jpos, object_pos, object_quat, goal }
}

#[cfg(test)]
mod tests {
    use super::tail_offsets;

    #[test]
    fn upstream_tail_is_evenly_spaced_then_the_goal() {
        let s = tail_offsets(0.105, 0.02, 0);
        assert_eq!(s.len(), 6);
        for (k, x) in s.iter().take(5).enumerate() {
            assert!((x - 0.02 * (k + 1) as f64).abs() < 1e-12);
        }
        assert_eq!(*s.last().unwrap(), 0.105);
    }

    #[test]
    fn eased_tail_ends_at_rest_on_the_goal_without_speeding_up() {
        for &dist in &[0.0, 0.013, 0.08, 0.2, 0.37] {
            let s = tail_offsets(dist, 0.02, 8);
            assert!((s.last().unwrap() - dist).abs() < 1e-12, "dist {dist}: ends at {:?}", s.last());
            let mut prev = 0.0;
            let steps: Vec<f64> = s.iter().map(|x| { let d = x - prev; prev = *x; d }).collect();
            // Never faster than the upstream speed (with the rounding of the last cruise step).
            assert!(steps.iter().all(|d| *d >= -1e-12 && *d <= 0.02 * 10.0 / 9.0 + 1e-12), "dist {dist}: {steps:?}");
            // The eased part slows down monotonically and its last step is the smallest.
            let tail = &steps[steps.len() - 8..];
            assert!(tail.windows(2).all(|w| w[1] <= w[0] + 1e-12), "dist {dist}: {tail:?}");
            assert!(tail[7] <= 0.02 / 4.0 + 1e-12, "dist {dist}: last step {}", tail[7]);
        }
    }
}
