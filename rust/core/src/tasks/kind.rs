//! Which ViViDex task an instance runs: relocate, pour or place inside. The task decides the
//! constants ([`TaskParams`]), the default object, the scene additions (containers, particles),
//! the success measure and the extra observation; everything else (reference, reward, stages,
//! termination) is the shared [`super::imitation::ImitationTask`].

use super::params::TaskParams;
use super::place_inside::PlaceScene;
use super::pour::{PourOptions, PourScene};
use crate::error::{Result, VividexError};
use crate::sim::Scene;
use rapier3d::na::Isometry3;

/// The task names accepted by [`TaskKind::parse`].
pub const TASK_NAMES: [&str; 3] = ["relocate", "pour", "place_inside"];

/// A task and its options.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskKind {
    Relocate,
    Pour(PourOptions),
    PlaceInside,
}

/// Task options given by name (the Python `gym.make` keyword arguments of a task).
#[derive(Clone, Debug, Default)]
pub struct TaskOptions {
    pub particle_count: Option<usize>,
    pub particle_radius: Option<f64>,
    /// All tasks: frames over which the reference tail slows to rest at the goal
    /// (`TailParams::ease_steps`; None = 0, upstream).
    pub tail_ease_steps: Option<usize>,
    /// All tasks: blend in [0, 1] of the reference's finger targets towards the open hand during
    /// the approach (`TaskConfig::approach_open`; None = 0, upstream).
    pub approach_open: Option<f64>,
    /// All tasks: length of the pre-grasp window in steps, the last frames up to `pregrasp_step`
    /// (`Reference::start_step`; None = the task's rule: [MJ] first frame with ARTz > 0, [SP] 15).
    pub pregrasp_window: Option<usize>,
    /// UR5 + Allegro: largest arm joint change (rad) per reference frame in the per-reset IK
    /// (`TaskConfig::arm_ik_max_step`; None = unbounded, as before).
    pub arm_ik_max_step: Option<f64>,
    /// All tasks: factor k >= 1 by which the pre-grasp window is slowed, its frames resampled by
    /// linear interpolation to `round((n - 1) k) + 1` steps (`Reference::slow_approach`; None = 1,
    /// the human's pace).
    pub approach_slowdown: Option<f64>,
    /// Adroit: re-solve the reference's root joints within their limits where the slides leave
    /// their range (`TaskConfig::fit_root_in_range`; None = false, upstream).
    pub fit_root_in_range: Option<bool>,
    /// Adroit, residual actions: (gain, damping in s, integral gain in 1/s) of the object servo
    /// on the root slides' targets (`TaskConfig::object_servo`; None = off, upstream).
    pub object_servo: Option<(f64, f64, f64)>,
    /// Palm displacement (m) of the grasp (`TaskConfig::grasp_palm_offset`; None = off, upstream):
    /// Adroit with residual actions, world frame, on the root slides' reference targets after the
    /// pre-grasp; UR5 + Allegro, on the palm targets of the per-reset arm IK, ramped in over the
    /// pre-grasp window.
    pub grasp_palm_offset: Option<[f64; 3]>,
    /// UR5 + Allegro: the palm offset (m) the carry ends with (`TaskConfig::grasp_carry_offset`;
    /// None = `grasp_palm_offset` all through).
    pub grasp_carry_offset: Option<[f64; 3]>,
    /// All hands: start `grasp_squeeze` at the reference's lift frame instead of at the end of the
    /// pre-grasp (`TaskConfig::grasp_squeeze_at_lift`; None = false, upstream's timing).
    pub grasp_squeeze_at_lift: Option<bool>,
}

/// Largest `approach_slowdown` accepted.
pub const MAX_APPROACH_SLOWDOWN: f64 = 8.0;

/// Largest `pregrasp_window` accepted (the longest pre-grasp in the data has 72 frames).
pub const MAX_PREGRASP_WINDOW: usize = 80;

/// Largest `tail_ease_steps` accepted (a 60-step relocate episode).
pub const MAX_TAIL_EASE_STEPS: usize = 30;

impl TaskKind {
    /// Parses a task name with its options (options of another task are an error).
    pub fn parse(name: &str, options: &TaskOptions) -> Result<Self> {
        let pour_only = options.particle_count.is_some() || options.particle_radius.is_some();
        if let Some(e) = options.tail_ease_steps {
            if e > MAX_TAIL_EASE_STEPS {
                return Err(VividexError::Value(format!("tail_ease_steps must lie in [0, {MAX_TAIL_EASE_STEPS}], got {e}")));
            }
        }
        if let Some(b) = options.approach_open {
            if !(0.0..=1.0).contains(&b) {
                return Err(VividexError::Value(format!("approach_open must lie in [0, 1], got {b}")));
            }
        }
        if let Some(n) = options.pregrasp_window {
            if !(1..=MAX_PREGRASP_WINDOW).contains(&n) {
                return Err(VividexError::Value(format!("pregrasp_window must lie in [1, {MAX_PREGRASP_WINDOW}], got {n}")));
            }
        }
        if let Some(m) = options.arm_ik_max_step {
            if !(m > 0.0 && m.is_finite()) {
                return Err(VividexError::Value(format!("arm_ik_max_step must be positive and finite (rad), got {m}")));
            }
        }
        if let Some(k) = options.approach_slowdown {
            if !(1.0..=MAX_APPROACH_SLOWDOWN).contains(&k) {
                return Err(VividexError::Value(format!("approach_slowdown must lie in [1, {MAX_APPROACH_SLOWDOWN}], got {k}")));
            }
        }
        let kind = match name {
            "relocate" => TaskKind::Relocate,
            "pour" => {
                let d = PourOptions::default();
                let o = PourOptions {
                    particle_count: options.particle_count.unwrap_or(d.particle_count),
                    particle_radius: options.particle_radius.unwrap_or(d.particle_radius),
                };
                o.check()?;
                return Ok(TaskKind::Pour(o));
            }
            "place_inside" => TaskKind::PlaceInside,
            other => return Err(VividexError::unknown("task", other, &TASK_NAMES)),
        };
        if pour_only {
            return Err(VividexError::Value(format!("particle_count and particle_radius are options of 'pour', not of '{name}'")));
        }
        Ok(kind)
    }

    /// The task's name.
    pub fn name(&self) -> &'static str {
        match self {
            TaskKind::Relocate => "relocate",
            TaskKind::Pour(_) => "pour",
            TaskKind::PlaceInside => "place_inside",
        }
    }

    /// The task's constants (`params.rs`).
    pub fn params(&self) -> TaskParams {
        match self {
            TaskKind::Relocate => TaskParams::relocate(),
            TaskKind::Pour(_) => TaskParams::pour(),
            TaskKind::PlaceInside => TaskParams::place_inside(),
        }
    }

    /// The task's constants in the SAPIEN scene (UR5 + Allegro, `params.rs`).
    pub fn sapien_params(&self) -> TaskParams {
        match self {
            TaskKind::Relocate => TaskParams::relocate_sapien(),
            TaskKind::Pour(_) => TaskParams::pour_sapien(),
            TaskKind::PlaceInside => TaskParams::place_inside_sapien(),
        }
    }

    /// The Allegro reference of the task in `<data_dir>/trajectories/allegro` when neither
    /// trajectory nor another object is given (`None`: the object's Protocol #1 sequence).
    /// [SP] ships `pour.npz` (025_mug) and `place.npz` (011_banana).
    pub fn allegro_sequence(&self) -> Option<&'static str> {
        match self {
            TaskKind::Relocate => None,
            TaskKind::Pour(_) => Some("pour"),
            TaskKind::PlaceInside => Some("place"),
        }
    }

    /// The object of the task when none is given. [MJ] pour 025_mug, place inside 011_banana.
    pub fn default_object(&self) -> &'static str {
        match self {
            TaskKind::Relocate => "006_mustard_bottle",
            TaskKind::Pour(_) => "025_mug",
            TaskKind::PlaceInside => "011_banana",
        }
    }

    /// The upstream sequence of the task when none is given (`None`: the object's Protocol #1
    /// sequence). Spec: pour `ycb-025_mug-20200709-subject-01-20200709_150949`, place inside
    /// `ycb-011_banana-20200820-subject-03-20200820_141935`.
    pub fn default_sequence(&self) -> Option<&'static str> {
        match self {
            TaskKind::Relocate => None,
            TaskKind::Pour(_) => Some("ycb-025_mug-20200709-subject-01-20200709_150949"),
            TaskKind::PlaceInside => Some("ycb-011_banana-20200820-subject-03-20200820_141935"),
        }
    }
}

/// The task-specific part of a scene.
#[derive(Clone, Debug)]
pub enum TaskScene {
    Relocate,
    Pour(PourScene),
    PlaceInside(PlaceScene),
}

/// Size of the extra observation of pour and place inside: the container's position and
/// rotation vector relative to its start (6) and its linear and angular velocity (6), which
/// makes the upstream 358 (spec section 3) from relocate's 346.
pub const CONTAINER_OBSERVATION: usize = 12;

impl TaskScene {
    /// Adds the task's bodies to `scene` (before its reset snapshot is taken), the container at
    /// `params.container_xy`.
    pub fn build(kind: &TaskKind, scene: &mut Scene, params: &TaskParams) -> Result<Self> {
        Ok(match kind {
            TaskKind::Relocate => TaskScene::Relocate,
            TaskKind::Pour(o) => TaskScene::Pour(PourScene::build(scene, *o, params.container_xy)?),
            TaskKind::PlaceInside => TaskScene::PlaceInside(PlaceScene::build(scene, params.container_xy)?),
        })
    }

    /// Episode start, after the object was put at `object_init`.
    pub fn reset(&self, scene: &mut Scene, object_init: &Isometry3<f64>) {
        match self {
            TaskScene::Relocate => {}
            TaskScene::Pour(p) => p.reset(scene, object_init),
            TaskScene::PlaceInside(p) => p.reset(scene),
        }
    }

    /// Success in [0, 1]: relocate 1 when the object is within the SR10 radius of the goal;
    /// pour the fraction of particles in the tank; place inside the fraction of the object's
    /// volume in the mug (spec section 2).
    pub fn success(&self, scene: &Scene, goal_distance: f64, params: &TaskParams) -> f64 {
        match self {
            TaskScene::Relocate => (goal_distance < params.success_radii[0]) as u8 as f64,
            TaskScene::Pour(p) => p.success(scene),
            TaskScene::PlaceInside(p) => p.success(scene),
        }
    }

    /// The container body (index in `scene.extras`) and its start pose.
    pub fn container(&self) -> Option<(usize, Isometry3<f64>)> {
        match self {
            TaskScene::Relocate => None,
            TaskScene::Pour(p) => Some((p.tank, p.tank_init)),
            TaskScene::PlaceInside(p) => Some((p.mug, p.mug_init)),
        }
    }

    /// Size of [`Self::observe`]'s output.
    pub fn observation_size(&self) -> usize {
        if self.container().is_some() {
            CONTAINER_OBSERVATION
        } else {
            0
        }
    }

    /// Appends the task's observation (see [`CONTAINER_OBSERVATION`]).
    pub fn observe(&self, scene: &Scene, o: &mut Vec<f64>) {
        if let Some((c, init)) = self.container() {
            let pose = scene.extra_pose(c);
            o.extend((pose.translation.vector - init.translation.vector).iter());
            o.extend((pose.rotation * init.rotation.inverse()).scaled_axis().iter());
            let (lin, ang) = scene.extra_velocity(c);
            o.extend(lin.iter());
            o.extend(ang.iter());
        }
    }
}
