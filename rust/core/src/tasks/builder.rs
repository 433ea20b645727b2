//! From user-facing arguments (task name, object, trajectory, data dir...) to a ready task.

use super::imitation::{ActionMode, HandInit, ImitationTask, Mode, ObjectServo, TaskConfig};
use super::kind::{TaskKind, TaskOptions};
use super::params::RewardParams;
use crate::builtin;
use crate::error::{Result, VividexError};
use crate::model::objects::{self, ObjectSpec};
use crate::model::hand::Hand;
use crate::model::{adroit, robot::Robot, ur5_allegro};
use super::params::TaskParams;
use crate::reference::allegro::AllegroTrajectory;
use crate::reference::augment::RootFrame;
use crate::reference::{Reference, Trajectory};
use crate::sim::SimConfig;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Everything needed to build a task instance (mirrors the Python `gym.make` arguments).
#[derive(Clone, Debug)]
pub struct EnvSpec {
    /// `"relocate"`, `"pour"` or `"place_inside"` ([`super::kind::TASK_NAMES`]).
    pub task: String,
    /// Options of the task (pour: particle count and radius).
    pub task_options: TaskOptions,
    /// Object id or short name; `None` takes the trajectory's object (or the built-in default).
    pub object: Option<String>,
    /// Path to an npz, or a sequence name inside `<data_dir>/trajectories/ycb`.
    pub trajectory: Option<String>,
    pub data_dir: Option<PathBuf>,
    /// gymnasium-robotics' `adroit_relocate.xml`, used when there is no data dir.
    pub gym_adroit_xml: Option<PathBuf>,
    pub mode: Mode,
    pub stage: u8,
    pub action_mode: ActionMode,
    pub reward: RewardParams,
    pub sim: SimConfig,
    /// See [`TaskConfig::grasp_squeeze`].
    pub grasp_squeeze: f64,
    /// See [`TaskConfig::hand_init`].
    pub hand_init: HandInit,
    /// The robot. [`Hand::Allegro`] needs `data_dir`, an arm action mode
    /// ([`ActionMode::parse_for`]) and, as upstream, `sim = SimConfig::sapien()`.
    pub hand: Hand,
}

impl Default for EnvSpec {
    fn default() -> Self {
        Self {
            task: "relocate".into(),
            task_options: TaskOptions::default(),
            object: None,
            trajectory: None,
            data_dir: None,
            gym_adroit_xml: None,
            mode: Mode::Train,
            stage: 0,
            action_mode: ActionMode::Absolute,
            reward: RewardParams::default(),
            sim: SimConfig::default(),
            grasp_squeeze: 0.0,
            hand_init: HandInit::Zero,
            hand: Hand::Adroit,
        }
    }
}

/// Shared, immutable parts of a task (robot, object, reference) built once for many instances.
#[derive(Clone)]
pub struct Assets {
    pub robot: Arc<Robot>,
    pub object: ObjectSpec,
    pub reference: Arc<Reference>,
    pub config: TaskConfig,
}

/// Loads the robot: upstream hand from the data dir, else gymnasium-robotics' copy patched.
pub fn load_robot(data_dir: Option<&Path>, gym_xml: Option<&Path>) -> Result<Robot> {
    match (data_dir, gym_xml) {
        (Some(d), _) => adroit::load_upstream(d),
        (None, Some(x)) => adroit::load_from_gymnasium_robotics(x),
        (None, None) => Err(VividexError::Value(
            "no Adroit model: pass a data directory (VIVIDEX_DATA) or install gymnasium-robotics".into(),
        )),
    }
}

fn resolve_trajectory(spec: &EnvSpec, name: &str) -> Result<PathBuf> {
    resolve_trajectory_in(spec, name, "ycb")
}

/// A trajectory path, or a sequence name looked up in `<data_dir>/trajectories/<subdir>`.
fn resolve_trajectory_in(spec: &EnvSpec, name: &str, subdir: &str) -> Result<PathBuf> {
    let direct = PathBuf::from(name);
    if direct.extension().map(|e| e == "npz").unwrap_or(false) || direct.exists() {
        return Ok(direct);
    }
    let Some(dir) = &spec.data_dir else {
        return Err(VividexError::Value(format!(
            "trajectory '{name}' is not a file and no data_dir is set to look it up in"
        )));
    };
    let base = dir.join("trajectories").join(subdir);
    let file = base.join(format!("{name}.npz"));
    if file.exists() {
        return Ok(file);
    }
    let mut known: Vec<String> = std::fs::read_dir(&base)
        .map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().trim_end_matches(".npz").to_string()).collect())
        .unwrap_or_default();
    known.sort();
    let shown: Vec<&str> = known.iter().take(20).map(String::as_str).collect();
    Err(VividexError::UnknownName {
        kind: "trajectory".into(),
        name: name.into(),
        known: format!("{} (and {} more in {})", shown.join(", "), known.len().saturating_sub(20), base.display()),
    })
}

/// The first Protocol #1 sequence of an object (`shared/vividex-data/README.md`).
pub fn default_sequence(object_id: &str) -> Option<&'static str> {
    match object_id {
        "006_mustard_bottle" => Some("ycb-006_mustard_bottle-20200709-subject-01-20200709_143211"),
        "005_tomato_soup_can" => Some("ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853"),
        "004_sugar_box" => Some("ycb-004_sugar_box-20200918-subject-06-20200918_113441"),
        "052_extra_large_clamp" => Some("ycb-052_extra_large_clamp-20200709-subject-01-20200709_152843"),
        "025_mug" => Some("ycb-025_mug-20200709-subject-01-20200709_150949"),
        "011_banana" => Some("ycb-011_banana-20200820-subject-03-20200820_141935"),
        _ => None,
    }
}

/// Sets the ranges of the Adroit root slides (ARTx, ARTy, ARTz): joint limits (in the qpos
/// table and in the body tree the scene is built from) and the control ranges of their servos.
fn widen_root_slides(robot: &mut Robot, ranges: &[(f64, f64); 3]) -> Result<()> {
    for (name, range) in ["ARTx", "ARTy", "ARTz"].iter().zip(ranges) {
        let j = robot.joint_index(name).ok_or_else(|| VividexError::Value(format!("robot has no root slide '{name}'")))?;
        robot.joints[j].1.range = Some(*range);
        let body = robot.joints[j].0;
        for bj in robot.bodies[body].joints.iter_mut().filter(|bj| bj.name == *name) {
            bj.range = Some(*range);
        }
        for a in robot.actuators.iter_mut().filter(|a| a.joint == j) {
            a.ctrlrange = *range;
        }
    }
    Ok(())
}

/// The task configuration of `spec` for `kind` with its `params` on `hand`.
fn task_config(spec: &EnvSpec, kind: TaskKind, mut params: TaskParams, hand: Hand) -> TaskConfig {
    if let Some(e) = spec.task_options.tail_ease_steps {
        params.tail.ease_steps = e;
    }
    TaskConfig {
        params,
        task: kind,
        reward: spec.reward.clone(),
        mode: spec.mode,
        stage: spec.stage,
        action_mode: spec.action_mode,
        sim: spec.sim.clone(),
        grasp_squeeze: spec.grasp_squeeze,
        approach_open: spec.task_options.approach_open.unwrap_or(0.0),
        arm_ik_max_step: spec.task_options.arm_ik_max_step,
        fit_root_in_range: spec.task_options.fit_root_in_range.unwrap_or(false),
        object_servo: spec.task_options.object_servo.map(|(gain, damping, integral)| ObjectServo { gain, damping, integral }),
        grasp_squeeze_at_lift: spec.task_options.grasp_squeeze_at_lift.unwrap_or(false),
        grasp_palm_offset: spec.task_options.grasp_palm_offset.map(|[x, y, z]| rapier3d::na::Vector3::new(x, y, z)),
        grasp_carry_offset: spec.task_options.grasp_carry_offset.map(|[x, y, z]| rapier3d::na::Vector3::new(x, y, z)),
        hand_init: spec.hand_init,
        hand,
    }
}

/// Builds the shared assets of a spec.
pub fn build_assets(spec: &EnvSpec) -> Result<Assets> {
    if spec.hand == Hand::Allegro {
        return build_allegro_assets(spec);
    }
    if spec.task_options.arm_ik_max_step.is_some() {
        return Err(VividexError::Value("arm_ik_max_step is an option of hand 'allegro' (the Adroit hand has no arm IK)".into()));
    }
    let kind = TaskKind::parse(&spec.task, &spec.task_options)?;
    let params = kind.params();
    let mut robot = load_robot(spec.data_dir.as_deref(), spec.gym_adroit_xml.as_deref())?;
    if let Some(ranges) = params.root_slide_ranges {
        widen_root_slides(&mut robot, &ranges)?;
    }
    let robot = Arc::new(robot);
    let data = spec.data_dir.as_deref();
    let root = RootFrame::of(&robot);
    let object_id = match &spec.object {
        Some(o) => Some(objects::resolve_object_id(o, data)?),
        None => None,
    };
    let trajectory = match (&spec.trajectory, &object_id, data) {
        (Some(t), _, _) => Some(Trajectory::load(&resolve_trajectory(spec, t)?)?),
        (None, Some(id), Some(_)) => match default_sequence(id) {
            Some(seq) => Some(Trajectory::load(&resolve_trajectory(spec, seq)?)?),
            None => None,
        },
        (None, None, Some(_)) => {
            let seq = kind.default_sequence().or_else(|| default_sequence(kind.default_object())).unwrap();
            Some(Trajectory::load(&resolve_trajectory(spec, seq)?)?)
        }
        _ => None,
    };
    let (object, mut reference) = match trajectory {
        Some(t) => {
            let id = object_id.clone().unwrap_or_else(|| t.object_name.clone());
            let object = match data {
                Some(d) => objects::load_from_data(d, &id)?,
                None => objects::builtin(&id)?,
            };
            (object, Reference::from_trajectory(&t, Some(&root)))
        }
        None => {
            let id = object_id.unwrap_or_else(|| kind.default_object().into());
            let object = match data {
                Some(d) => objects::load_from_data(d, &id)?,
                None => objects::builtin(&id)?,
            };
            let t = builtin::default_reference(&robot, &object)?;
            (object, Reference::from_trajectory(&t, Some(&root)))
        }
    };
    apply_pregrasp_window(&mut reference, spec.task_options.pregrasp_window);
    let added = spec.task_options.approach_slowdown.map_or(0, |k| reference.slow_approach(k));
    let mut config = task_config(spec, kind, params, Hand::Adroit);
    config.params.horizon += added;
    Ok(Assets { robot, object, reference: Arc::new(reference), config })
}

/// The UR5 + Allegro tasks in the SAPIEN scene ([SP]): robot and floating hand from the data
/// dir's URDF, the reference `<data_dir>/trajectories/allegro/<sequence>.npz` in palm form
/// (`AllegroTrajectory::to_palm_form`, arm joints from IK at each reset), the object with the
/// SAPIEN material, the task's SAPIEN constants ([`TaskKind::sapien_params`]: relocate, pour,
/// place inside). Pour and place inside default to the [SP] references `pour.npz` / `place.npz`.
fn build_allegro_assets(spec: &EnvSpec) -> Result<Assets> {
    let kind = TaskKind::parse(&spec.task, &spec.task_options)?;
    let robot = Arc::new(ur5_allegro::load(spec.data_dir.as_deref())?);
    let data = spec.data_dir.as_deref().expect("ur5_allegro::load checked the data dir");
    let floating = ur5_allegro::load_floating(Some(data))?;
    let object_id = match &spec.object {
        Some(o) => Some(objects::resolve_object_id(o, Some(data))?),
        None => None,
    };
    let task_sequence = |id: &str| if id == kind.default_object() { kind.allegro_sequence() } else { None };
    let sequence = match (&spec.trajectory, &object_id) {
        (Some(t), _) => t.clone(),
        (None, Some(id)) => task_sequence(id)
            .or_else(|| default_sequence(id))
            .ok_or_else(|| VividexError::Value(format!("no default Allegro sequence for object '{id}': pass trajectory")))?
            .to_string(),
        (None, None) => task_sequence(kind.default_object()).or_else(|| default_sequence(kind.default_object())).unwrap().to_string(),
    };
    let t = AllegroTrajectory::load(&resolve_trajectory_in(spec, &sequence, "allegro")?)?;
    let id = object_id.unwrap_or_else(|| t.object_name.clone());
    let mut object = objects::load_from_data(data, &id)?;
    Hand::Allegro.adapt_object(&mut object);
    let params = kind.sapien_params();
    let mut reference = Reference::from_trajectory(&t.to_palm_form(&floating)?, Some(&RootFrame { base: rapier3d::na::Isometry3::identity() }));
    apply_pregrasp_window(&mut reference, spec.task_options.pregrasp_window.or(params.pregrasp_steps));
    let added = spec.task_options.approach_slowdown.map_or(0, |k| reference.slow_approach(k));
    let mut config = task_config(spec, kind, params, Hand::Allegro);
    config.params.horizon += added;
    Ok(Assets { robot, object, reference: Arc::new(reference), config })
}

/// The pre-grasp window becomes the last `n` pre-grasp frames (all of them when the reference has
/// fewer): the `pregrasp_window` task option, or the task's fixed window ([SP] 15); `None` keeps
/// the [MJ] rule of `Reference::from_trajectory`.
fn apply_pregrasp_window(reference: &mut Reference, n: Option<usize>) {
    if let Some(n) = n {
        reference.start_step = reference.pre_qpos.len().saturating_sub(n);
    }
}

impl Assets {
    /// A new task instance seeded with `seed`.
    pub fn instantiate(&self, seed: u64) -> Result<ImitationTask> {
        ImitationTask::new(self.robot.clone(), self.object.clone(), self.reference.clone(), self.config.clone(), seed)
    }
}
