//! Python bindings of vividex-core: `vividex_envs._vividex`.
//!
//! All PyO3 glue lives here. Errors become Python exceptions in one place ([`to_py`]); every entry
//! point runs inside [`guard`], so a Rust panic surfaces as a `RuntimeError`, never as a crash or a
//! `PanicException`. Heavy work (stepping) runs with the GIL released.

use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::Arc;
use vividex_core::model::objects;
use vividex_core::model::robot::Robot;
use vividex_core::reference::Trajectory;
use vividex_core::model::hand::Hand;
use vividex_core::sim::{ArmCollisions, Scene, SimConfig, Snapshot};
use vividex_core::tasks::builder::{build_assets, load_robot, Assets, EnvSpec};
use vividex_core::tasks::imitation::{Evaluation, HandInit, ImitationTask, RewardTerms, StepResult};
use vividex_core::tasks::params::{RewardParams, RewardVariant};
use vividex_core::tasks::{ActionMode, Mode, TaskOptions};
use vividex_core::VividexError;
use vividex_core::render::{HandGeometry, ObsMode, PointCloudObserver, RgbRenderer};

mod vision;

mod retarget;

create_exception!(_vividex, VividexDataError, PyValueError, "A data file (MJCF, mesh, trajectory) is malformed.");
create_exception!(_vividex, UnknownNameError, PyValueError, "A name (object, trajectory, task) is not among the known ones.");

fn to_py(e: VividexError) -> PyErr {
    match e {
        VividexError::Io { .. } => PyFileNotFoundError::new_err(e.to_string()),
        VividexError::Format { .. } => VividexDataError::new_err(e.to_string()),
        VividexError::UnknownName { .. } => UnknownNameError::new_err(e.to_string()),
        VividexError::Value(_) => PyValueError::new_err(e.to_string()),
    }
}

/// Runs `f`, turning panics into `RuntimeError`.
fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!("internal error in vividex core: {msg}")))
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn make_spec(
    task: &str,
    object: Option<String>,
    trajectory: Option<String>,
    data_dir: Option<PathBuf>,
    gym_adroit_xml: Option<PathBuf>,
    mode: &str,
    stage: u8,
    action_mode: &str,
    residual_scale: Option<f64>,
    residual_finger_scale: Option<f64>,
    grasp_squeeze: f64,
    reward: Option<&Bound<'_, PyDict>>,
    sim: Option<&Bound<'_, PyDict>>,
    hand_init: &str,
    task_options: Option<&Bound<'_, PyDict>>,
    hand: &str,
) -> PyResult<EnvSpec> {
    let hand = Hand::parse(hand).map_err(to_py)?;
    let mode = match mode {
        "train" => Mode::Train,
        "test" => Mode::Test,
        other => return Err(to_py(VividexError::unknown("mode", other, &["train", "test"]))),
    };
    let mut spec = EnvSpec {
        task: task.to_string(),
        object,
        trajectory,
        data_dir,
        gym_adroit_xml,
        mode,
        stage,
        action_mode: ActionMode::parse_for(hand, action_mode, residual_scale, residual_finger_scale).map_err(to_py)?,
        grasp_squeeze,
        hand_init: HandInit::parse(hand_init).map_err(to_py)?,
        hand,
        sim: hand.sim_config(),
        ..Default::default()
    };
    if let Some(r) = reward {
        // The variant first: it is a preset the other keys then override.
        if let Some(v) = r.get_item("variant")? {
            let name: String = v.extract()?;
            if RewardVariant::parse(&name).map_err(to_py)? == RewardVariant::Sapien {
                spec.reward = RewardParams::sapien();
            }
        }
        for (k, v) in r.iter() {
            let key: String = k.extract()?;
            let p = &mut spec.reward;
            let f = || -> PyResult<f64> { v.extract::<f64>() };
            let b = || -> PyResult<bool> { v.extract::<bool>() };
            match key.as_str() {
                "gate_on_contact" => p.gate_on_contact = b()?,
                "gate_hand_term" => p.gate_hand_term = b()?,
                "pregrasp_contact_terminates" => p.pregrasp_contact_terminates = b()?,
                "use_pregrasp_hand_reward" => p.use_pregrasp_hand_reward = b()?,
                "use_manipulation_hand_reward" => p.use_manipulation_hand_reward = b()?,
                "hand_weight" => p.hand_weight = f()?,
                "object_weight" => p.object_weight = f()?,
                "contact_weight" => p.contact_weight = f()?,
                "lift_bonus" => p.lift_bonus = f()?,
                "pregrasp_scale" => p.pregrasp_scale = f()?,
                "pregrasp_success_err" | "imitation_success_err" | "hold_approach_time" | "object_err_scale" => {
                    let x = f()?;
                    let unit = match key.as_str() {
                        "hold_approach_time" => "s",
                        "object_err_scale" => "1/m",
                        _ => "m",
                    };
                    if !(x > 0.0 && x.is_finite()) {
                        return Err(to_py(VividexError::Value(format!(
                            "reward option {key} must be positive and finite ({unit}), got {x}"
                        ))));
                    }
                    match key.as_str() {
                        "pregrasp_success_err" => p.pregrasp_success_err = x,
                        "imitation_success_err" => p.imitation_success_err = x,
                        "object_err_scale" => p.object_err_scale = x,
                        _ => p.hold_approach_time = x,
                    }
                }
                "qvel_penalty" | "hold_qvel_penalty" | "hold_object_speed_penalty" | "hold_approach_penalty" => {
                    let x = f()?;
                    if !(x >= 0.0 && x.is_finite()) {
                        return Err(to_py(VividexError::Value(format!(
                            "reward option {key} must be non-negative and finite, got {x}"
                        ))));
                    }
                    match key.as_str() {
                        "qvel_penalty" => p.qvel_penalty = x,
                        "hold_qvel_penalty" => p.hold_qvel_penalty = x,
                        "hold_object_speed_penalty" => p.hold_object_speed_penalty = x,
                        _ => p.hold_approach_penalty = x,
                    }
                }
                "variant" => {}
                other => {
                    return Err(to_py(VividexError::unknown(
                        "reward option",
                        other,
                        &[
                            "gate_on_contact", "gate_hand_term", "pregrasp_contact_terminates", "use_pregrasp_hand_reward",
                            "use_manipulation_hand_reward", "hand_weight", "object_weight",
                            "contact_weight", "lift_bonus", "pregrasp_scale", "pregrasp_success_err", "imitation_success_err", "object_err_scale", "qvel_penalty",
                            "hold_qvel_penalty", "hold_object_speed_penalty", "hold_approach_penalty",
                            "hold_approach_time", "variant",
                        ],
                    )))
                }
            }
        }
    }
    if let Some(s) = sim {
        spec.sim = sim_config_from(hand.sim_config(), s)?;
    }
    if let Some(o) = task_options {
        spec.task_options = task_options_of(o)?;
    }
    Ok(spec)
}

/// Task options (pour: `particle_count`, `particle_radius`; all: `tail_ease_steps`, `approach_open`, `pregrasp_window`, `approach_slowdown`; Allegro: `arm_ik_max_step`; Adroit: `fit_root_in_range`, `object_servo`; all: `grasp_palm_offset`, `grasp_squeeze_at_lift`; Allegro: `grasp_carry_offset`); `None` values mean the default.
fn task_options_of(d: &Bound<'_, PyDict>) -> PyResult<TaskOptions> {
    let mut o = TaskOptions::default();
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        match key.as_str() {
            "particle_count" => o.particle_count = v.extract()?,
            "particle_radius" => o.particle_radius = v.extract()?,
            "tail_ease_steps" => o.tail_ease_steps = v.extract()?,
            "approach_open" => o.approach_open = v.extract()?,
            "pregrasp_window" => o.pregrasp_window = v.extract()?,
            "arm_ik_max_step" => o.arm_ik_max_step = v.extract()?,
            "approach_slowdown" => o.approach_slowdown = v.extract()?,
            "fit_root_in_range" => o.fit_root_in_range = v.extract()?,
            "object_servo" => o.object_servo = v.extract()?,
            "grasp_palm_offset" => o.grasp_palm_offset = v.extract()?,
            "grasp_carry_offset" => o.grasp_carry_offset = v.extract()?,
            "grasp_squeeze_at_lift" => o.grasp_squeeze_at_lift = v.extract()?,
            other => {
                return Err(to_py(VividexError::unknown(
                    "task option",
                    other,
                    &["particle_count", "particle_radius", "tail_ease_steps", "approach_open", "pregrasp_window", "arm_ik_max_step", "approach_slowdown", "fit_root_in_range", "object_servo", "grasp_palm_offset", "grasp_carry_offset", "grasp_squeeze_at_lift"],
                )))
            }
        }
    }
    Ok(o)
}

fn sim_config_from(base: SimConfig, s: &Bound<'_, PyDict>) -> PyResult<SimConfig> {
    let mut c = base;
    for (k, v) in s.iter() {
        let key: String = k.extract()?;
        match key.as_str() {
            "timestep" => c.timestep = v.extract()?,
            "substeps" => c.substeps = v.extract()?,
            "solver_iterations" => c.solver_iterations = v.extract()?,
            "contact_frequency" => c.contact_frequency = v.extract()?,
            "contact_damping_ratio" => c.contact_damping_ratio = v.extract()?,
            "allowed_linear_error" => c.allowed_linear_error = v.extract()?,
            "coulomb_friction" => c.coulomb_friction = v.extract()?,
            "pgs_iterations" => c.pgs_iterations = v.extract()?,
            "drive_velocity_targets" => c.drive_velocity_targets = v.extract()?,
            "servo_force_limits" => c.servo_force_limits = v.extract()?,
            "arm_collisions" => c.arm_collisions = ArmCollisions::parse(&v.extract::<String>()?).map_err(to_py)?,
            other => {
                return Err(to_py(VividexError::unknown(
                    "sim option",
                    other,
                    &["timestep", "substeps", "solver_iterations", "contact_frequency", "contact_damping_ratio", "allowed_linear_error", "coulomb_friction", "pgs_iterations", "drive_velocity_targets", "servo_force_limits", "arm_collisions"],
                )))
            }
        }
    }
    Ok(c)
}

fn terms_dict(d: &Bound<'_, PyDict>, r: &RewardTerms) -> PyResult<()> {
    d.set_item("reward_pregrasp", r.pregrasp)?;
    d.set_item("reward_contact", r.contact)?;
    d.set_item("reward_object", r.object)?;
    d.set_item("reward_lift", r.lift)?;
    d.set_item("reward_hand", r.hand)?;
    d.set_item("reward_penalty", r.penalty)?;
    Ok(())
}

fn eval_dict<'py>(py: Python<'py>, e: &Evaluation) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("object_pos", PyArray1::from_slice(py, e.object_pos.as_slice()))?;
    let q = e.object_quat;
    d.set_item("object_quat", PyArray1::from_slice(py, &[q.w, q.i, q.j, q.k]))?;
    d.set_item("object_com", PyArray1::from_slice(py, e.object_com.as_slice()))?;
    d.set_item("fingertip_contact", PyArray1::from_slice(py, &e.fingertip_contacts))?;
    d.set_item("robot_object_contact", e.robot_object_contact)?;
    d.set_item("object_table_contact", e.object_table_contact)?;
    d.set_item("lifted", e.lifted)?;
    d.set_item("stage", e.stage)?;
    d.set_item("ref_index", e.ref_index)?;
    d.set_item("pregrasp_success", e.pregrasp_success)?;
    d.set_item("pregrasp_error", e.pregrasp_error)?;
    d.set_item("object_error", e.object_error)?;
    d.set_item("orientation_error", e.orientation_error)?;
    d.set_item("hand_error", e.hand_error)?;
    d.set_item("goal_distance", e.goal_distance)?;
    d.set_item("success", e.success)?;
    d.set_item("tracking_error", e.tracking_error)?;
    Ok(d)
}

fn metrics_dict<'py>(py: Python<'py>, task: &ImitationTask) -> PyResult<Bound<'py, PyDict>> {
    let m = task.metrics();
    let d = PyDict::new(py);
    d.set_item("SR10", m.sr10)?;
    d.set_item("SR5", m.sr5)?;
    d.set_item("SR3", m.sr3)?;
    d.set_item("final_goal_distance", m.final_goal_distance)?;
    d.set_item("E_o", m.e_o)?;
    d.set_item("E_h", m.e_h)?;
    d.set_item("SR_o", m.sr_o)?;
    d.set_item("SR_h", m.sr_h)?;
    d.set_item("max_lift", m.max_lift)?;
    d.set_item("pregrasp_error", m.pregrasp_error)?;
    d.set_item("pregrasp_success", m.pregrasp_success)?;
    d.set_item("success", m.success)?;
    Ok(d)
}

fn action_vec(a: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let arr: PyReadonlyArray1<f64> = a.extract().map_err(|_| {
        PyValueError::new_err("action must be a 1-D array of floats")
    })?;
    Ok(arr.as_slice()?.to_vec())
}

/// One ViViDex task instance (Adroit hand or UR5 + Allegro, one object, one reference).
#[pyclass(module = "vividex_envs._vividex", unsendable)]
struct TaskEnv {
    assets: Arc<Assets>,
    task: ImitationTask,
    /// Which observations reset/step return (`obs_mode`).
    obs_mode: ObsMode,
    /// Point-cloud cameras (point-cloud modes only).
    observer: Option<PointCloudObserver>,
    /// RGB renderer, made on the first `render_rgb`.
    renderer: Option<RgbRenderer>,
}

#[pymethods]
impl TaskEnv {
    #[new]
    #[pyo3(signature = (task="relocate", object=None, trajectory=None, data_dir=None, gym_adroit_xml=None, mode="train", stage=0, action_mode="absolute", residual_scale=None, residual_finger_scale=None, grasp_squeeze=0.0, reward=None, sim=None, seed=0, hand_init="zero", task_options=None, obs_mode="state", point_cloud=None, hand="adroit"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        task: &str,
        object: Option<String>,
        trajectory: Option<String>,
        data_dir: Option<PathBuf>,
        gym_adroit_xml: Option<PathBuf>,
        mode: &str,
        stage: u8,
        action_mode: &str,
        residual_scale: Option<f64>,
        residual_finger_scale: Option<f64>,
        grasp_squeeze: f64,
        reward: Option<&Bound<'_, PyDict>>,
        sim: Option<&Bound<'_, PyDict>>,
        seed: u64,
        hand_init: &str,
        task_options: Option<&Bound<'_, PyDict>>,
        obs_mode: &str,
        point_cloud: Option<&Bound<'_, PyDict>>,
        hand: &str,
    ) -> PyResult<Self> {
        guard(|| {
            let mode_v = vision::obs_mode(obs_mode)?;
            let spec = make_spec(task, object, trajectory, data_dir, gym_adroit_xml, mode, stage, action_mode, residual_scale, residual_finger_scale, grasp_squeeze, reward, sim, hand_init, task_options, hand)?;
            let pc = vision::point_cloud_config(point_cloud, spec.hand)?;
            let assets = Arc::new(build_assets(&spec).map_err(to_py)?);
            let task = assets.instantiate(seed).map_err(to_py)?;
            let observer = if mode_v.has_point_cloud() { Some(PointCloudObserver::new(pc, &task.scene, seed).map_err(to_py)?) } else { None };
            Ok(TaskEnv { assets, task, obs_mode: mode_v, observer, renderer: None })
        })
    }

    /// `"state"`, `"pointcloud"` or `"state+pointcloud"`.
    #[getter]
    fn obs_mode(&self) -> &'static str {
        self.obs_mode.name()
    }

    /// (num_points, channels) of `point_cloud` observations (None in state mode).
    #[getter]
    fn point_cloud_shape(&self) -> Option<(usize, usize)> {
        self.observer.as_ref().map(|o| (o.config.num_points, o.channels()))
    }

    /// Size of `agent_pos` (robot joint positions then velocities).
    #[getter]
    fn agent_pos_size(&self) -> usize {
        2 * self.task.scene.robot.dof()
    }

    /// Number of real (not padded) points in the last point cloud.
    #[getter]
    fn point_cloud_valid_points(&self) -> Option<usize> {
        self.observer.as_ref().map(|o| o.valid_points())
    }

    /// Source of each row of the last point cloud: 0 object, 1 hand, 255 padding.
    fn point_cloud_sources<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u8>>> {
        let o = self.observer.as_ref().ok_or_else(|| PyValueError::new_err("point_cloud_sources needs obs_mode 'pointcloud' or 'state+pointcloud'"))?;
        Ok(vision::sources_to_py(py, o))
    }

    /// Every fused, cropped world point of the current state before sampling: (points (M, 3)
    /// float32, sources (M,) uint8: 0 object, 1 hand). Does not advance the sampling generator
    /// unless depth noise is on.
    fn fused_point_cloud<'py>(&mut self, py: Python<'py>) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<u8>>)> {
        guard(|| {
            let o = self.observer.as_mut().ok_or_else(|| PyValueError::new_err("fused_point_cloud needs obs_mode 'pointcloud' or 'state+pointcloud'"))?;
            let (pts, src) = o.fuse(&self.task.scene);
            let p: Vec<Vec<f32>> = pts.iter().map(|p| vec![p.x, p.y, p.z]).collect();
            let s: Vec<u8> = src.iter().map(|s| if *s == vividex_core::render::pointcloud::PointSource::Object { 0 } else { 1 }).collect();
            let arr = if p.is_empty() { numpy::PyArray2::zeros(py, [0, 3], false) } else { PyArray2::from_vec2(py, &p).map_err(|e| PyRuntimeError::new_err(e.to_string()))? };
            Ok((arr, PyArray1::from_vec(py, s)))
        })
    }

    /// A fresh point cloud (num_points, C) float32 of the current state (advances the sampling
    /// generator like an observation does).
    fn point_cloud_observation<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        guard(|| {
            let o = self.observer.as_mut().ok_or_else(|| PyValueError::new_err("point_cloud_observation needs obs_mode 'pointcloud' or 'state+pointcloud'"))?;
            let task = &self.task;
            let pc = py.detach(|| o.observe(&task.scene, &task.episode.goal));
            let parts = vision::ObsParts { state: None, agent_pos: Some(vec![]), point_cloud: Some(pc) };
            let d = vision::obs_to_py(py, ObsMode::PointCloud, parts, self.observer.as_ref())?;
            d.get_item("point_cloud")
        })
    }

    /// Depth images (cameras, H, W) float32 of the object and hand (0 = nothing seen).
    fn depth_images<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let o = self.observer.as_mut().ok_or_else(|| PyValueError::new_err("depth_images needs a point-cloud obs_mode"))?;
        guard(|| vision::depth_to_py(py, o, &self.task))
    }

    /// The point-cloud cameras: list of dicts (name, width, height, fovy, focal, cx, cy, pose 4x4).
    fn point_cloud_cameras<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyList>> {
        let o = self.observer.as_ref().ok_or_else(|| PyValueError::new_err("point_cloud_cameras needs a point-cloud obs_mode"))?;
        vision::cameras_to_py(py, &o.config.cameras)
    }

    /// The meshes the depth cameras see, posed in the world (for peers and exporters).
    fn depth_meshes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyList>> {
        let o = self.observer.as_ref().ok_or_else(|| PyValueError::new_err("depth_meshes needs a point-cloud obs_mode"))?;
        vision::meshes_to_py(py, o, &self.task)
    }

    /// An RGB image (height, width, 3) uint8 of the current state. `camera`: None (a default view
    /// of the workspace), an upstream camera name (`front`, `left`, `right`) or a dict with `pos`
    /// and `quat` or `target`. The goal marker is drawn translucent unless `show_marker=False`.
    #[pyo3(signature = (width=480, height=480, camera=None, show_marker=true))]
    fn render_rgb<'py>(&mut self, py: Python<'py>, width: usize, height: usize, camera: Option<&Bound<'py, PyAny>>, show_marker: bool) -> PyResult<Bound<'py, PyArray3<u8>>> {
        guard(|| {
            let cam = vision::render_camera(camera, width, height, self.task.config.hand)?;
            if self.renderer.is_none() {
                self.renderer = Some(RgbRenderer::new(&self.task.scene, HandGeometry::Visual).map_err(to_py)?);
            }
            Ok(vision::render_rgb(py, self.renderer.as_mut().unwrap(), &self.task, &cam, show_marker))
        })
    }

    /// Observation size.
    #[getter]
    fn observation_size(&self) -> usize {
        self.task.observation_size()
    }

    /// Action size.
    #[getter]
    fn action_size(&self) -> usize {
        self.task.action_size()
    }

    /// Episode length (control steps).
    #[getter]
    fn horizon(&self) -> usize {
        self.task.config.params.horizon
    }

    /// Task name (`relocate`, `pour`, `place_inside`).
    #[getter]
    fn task_name(&self) -> &'static str {
        self.task.config.task.name()
    }

    /// Control step (s).
    #[getter]
    fn control_dt(&self) -> f64 {
        self.task.config.sim.control_dt()
    }

    /// Object id.
    #[getter]
    fn object_id(&self) -> String {
        self.task.scene.object.as_ref().map(|o| o.spec.id.clone()).unwrap_or_default()
    }

    /// Where the reference came from.
    #[getter]
    fn reference_source(&self) -> String {
        self.task.reference.source.display().to_string()
    }

    /// Augmentation stage.
    #[getter]
    fn get_stage(&self) -> u8 {
        self.task.config.stage
    }

    /// Sets the augmentation stage for later resets (curriculum).
    fn set_stage(&mut self, stage: u8) -> PyResult<()> {
        if stage > 2 {
            return Err(PyValueError::new_err(format!("stage must be 0, 1 or 2, got {stage}")));
        }
        self.task.config.stage = stage;
        Ok(())
    }

    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
        guard(|| {
            let obs = self.task.reset(seed);
            if let (Some(o), Some(s)) = (self.observer.as_mut(), seed) {
                o.reseed(s);
            }
            let parts = vision::observe(self.obs_mode, &self.task, self.observer.as_mut(), Some(obs));
            let info = eval_dict(py, self.task.last_evaluation())?;
            Ok((vision::obs_to_py(py, self.obs_mode, parts, self.observer.as_ref())?, info))
        })
    }

    /// Steps with an action; returns (obs, reward, terminated, truncated, info).
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<(Bound<'py, PyAny>, f64, bool, bool, Bound<'py, PyDict>)> {
        guard(|| {
            let a = action_vec(action)?;
            let task = &mut self.task;
            let (mode, observer) = (self.obs_mode, self.observer.as_mut());
            let r: Result<(StepResult, vision::ObsParts), VividexError> = py.detach(|| {
                let r = task.step(&a)?;
                Ok((r, vision::observe(mode, task, observer, None)))
            });
            let (r, parts) = r.map_err(to_py)?;
            let obs = vision::obs_to_py(py, self.obs_mode, parts, self.observer.as_ref())?;
            let info = eval_dict(py, &r.eval)?;
            terms_dict(&info, &r.reward)?;
            if r.terminated || r.truncated {
                info.set_item("episode_metrics", metrics_dict(py, &self.task)?)?;
            }
            Ok((obs, r.reward.total, r.terminated, r.truncated, info))
        })
    }

    /// Actions that replay the episode's augmented reference, shape (horizon, action_size).
    fn reference_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        guard(|| {
            let a = self.task.reference_actions();
            PyArray2::from_vec2(py, &a).map_err(|e| PyRuntimeError::new_err(e.to_string()))
        })
    }

    /// Episode metrics so far (SR10, SR5, SR3, E_o, E_h, SR_o, SR_h, ...).
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        metrics_dict(py, &self.task)
    }

    /// The last step's action as the same env without `object_servo` would need it to set the
    /// same servo targets (the servo's shares folded into the root slides' residuals, unclipped;
    /// the action as given without the servo). Empty before the first step.
    fn applied_action<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.task.applied_action())
    }

    /// Robot joint positions.
    fn qpos<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.task.scene.qpos())
    }

    /// Robot proprioception (qpos, qvel) as float32.
    fn proprioception<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.task.proprioception())
    }

    /// Episode goal position.
    fn goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.task.episode.goal.as_slice())
    }

    /// The episode's reference: object_pos (L,3), object_quat (L,4), qpos (L,30), jpos (L,6,3), and
    /// the pre-grasp window's pre_qpos (P,30) and pre_jpos (P,6,3), goal (3,).
    fn episode_reference<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = &self.task.episode;
        let d = PyDict::new(py);
        let pos: Vec<Vec<f64>> = e.object_pos.iter().map(|p| p.as_slice().to_vec()).collect();
        let quat: Vec<Vec<f64>> = e.object_quat.iter().map(|q| vec![q.w, q.i, q.j, q.k]).collect();
        let pre: Vec<Vec<f64>> = e.pre_qpos.clone();
        d.set_item("object_pos", PyArray2::from_vec2(py, &pos).map_err(|x| PyRuntimeError::new_err(x.to_string()))?)?;
        d.set_item("object_quat", PyArray2::from_vec2(py, &quat).map_err(|x| PyRuntimeError::new_err(x.to_string()))?)?;
        d.set_item("qpos", PyArray2::from_vec2(py, &e.qpos).map_err(|x| PyRuntimeError::new_err(x.to_string()))?)?;
        d.set_item("pre_qpos", PyArray2::from_vec2(py, &pre).map_err(|x| PyRuntimeError::new_err(x.to_string()))?)?;
        let jpos: Vec<Vec<Vec<f64>>> = e.jpos.iter().map(|f| f.iter().map(|p| p.as_slice().to_vec()).collect()).collect();
        d.set_item("jpos", PyArray3::from_vec3(py, &jpos).map_err(|x| PyRuntimeError::new_err(x.to_string()))?)?;
        let pre_jpos: Vec<Vec<Vec<f64>>> = e.pre_jpos.iter().map(|f| f.iter().map(|p| p.as_slice().to_vec()).collect()).collect();
        d.set_item("pre_jpos", PyArray3::from_vec3(py, &pre_jpos).map_err(|x| PyRuntimeError::new_err(x.to_string()))?)?;
        d.set_item("pregrasp_steps", e.pregrasp_steps())?;
        d.set_item("goal", PyArray1::from_slice(py, e.goal.as_slice()))?;
        let fit = self.task.root_fit();
        d.set_item("root_fit_frames", fit.frames)?;
        d.set_item("root_fit_error", fit.worst_error)?;
        Ok(d)
    }

    /// A copy of this env (same assets, same state is not copied: a fresh instance with `seed`).
    fn spawn(&self, seed: u64) -> PyResult<TaskEnv> {
        guard(|| {
            let task = self.assets.instantiate(seed).map_err(to_py)?;
            let observer = match &self.observer {
                Some(o) => Some(PointCloudObserver::with_geometry(o.config.clone(), o.geometry.clone(), &task.scene, seed).map_err(to_py)?),
                None => None,
            };
            Ok(TaskEnv { assets: self.assets.clone(), task, obs_mode: self.obs_mode, observer, renderer: None })
        })
    }
}

/// Many task instances stepped together in Rust (rayon), with auto-reset.
#[pyclass(module = "vividex_envs._vividex")]
struct BatchEnv {
    tasks: Vec<ImitationTask>,
    pool: rayon::ThreadPool,
    obs_mode: ObsMode,
    /// One point-cloud observer per env (point-cloud modes), sharing one scene geometry.
    observers: Vec<Option<PointCloudObserver>>,
}

#[pymethods]
impl BatchEnv {
    #[new]
    #[pyo3(signature = (num_envs, task="relocate", object=None, trajectory=None, data_dir=None, gym_adroit_xml=None, mode="train", stage=0, action_mode="absolute", residual_scale=None, residual_finger_scale=None, grasp_squeeze=0.0, reward=None, sim=None, seed=0, hand_init="zero", num_threads=0, task_options=None, obs_mode="state", point_cloud=None, hand="adroit"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        task: &str,
        object: Option<String>,
        trajectory: Option<String>,
        data_dir: Option<PathBuf>,
        gym_adroit_xml: Option<PathBuf>,
        mode: &str,
        stage: u8,
        action_mode: &str,
        residual_scale: Option<f64>,
        residual_finger_scale: Option<f64>,
        grasp_squeeze: f64,
        reward: Option<&Bound<'_, PyDict>>,
        sim: Option<&Bound<'_, PyDict>>,
        seed: u64,
        hand_init: &str,
        num_threads: usize,
        task_options: Option<&Bound<'_, PyDict>>,
        obs_mode: &str,
        point_cloud: Option<&Bound<'_, PyDict>>,
        hand: &str,
    ) -> PyResult<Self> {
        guard(|| {
            if num_envs == 0 {
                return Err(PyValueError::new_err("num_envs must be >= 1"));
            }
            let mode_v = vision::obs_mode(obs_mode)?;
            let spec = make_spec(task, object, trajectory, data_dir, gym_adroit_xml, mode, stage, action_mode, residual_scale, residual_finger_scale, grasp_squeeze, reward, sim, hand_init, task_options, hand)?;
            let pc = vision::point_cloud_config(point_cloud, spec.hand)?;
            let assets = build_assets(&spec).map_err(to_py)?;
            let tasks = (0..num_envs)
                .map(|i| assets.instantiate(seed + i as u64))
                .collect::<Result<Vec<_>, _>>()
                .map_err(to_py)?;
            let threads = if num_threads == 0 { std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1) } else { num_threads };
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            let mut observers: Vec<Option<PointCloudObserver>> = Vec::with_capacity(num_envs);
            if mode_v.has_point_cloud() {
                let first = PointCloudObserver::new(pc, &tasks[0].scene, seed).map_err(to_py)?;
                for (i, t) in tasks.iter().enumerate().skip(1) {
                    observers.push(Some(
                        PointCloudObserver::with_geometry(first.config.clone(), first.geometry.clone(), &t.scene, seed + i as u64).map_err(to_py)?,
                    ));
                }
                observers.insert(0, Some(first));
            } else {
                observers.resize_with(num_envs, || None);
            }
            Ok(BatchEnv { tasks, pool, obs_mode: mode_v, observers })
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.tasks.len()
    }

    #[getter]
    fn observation_size(&self) -> usize {
        self.tasks[0].observation_size()
    }

    #[getter]
    fn action_size(&self) -> usize {
        self.tasks[0].action_size()
    }

    #[getter]
    fn horizon(&self) -> usize {
        self.tasks[0].config.params.horizon
    }

    /// Sets the augmentation stage of every env (applies at their next reset).
    fn set_stage(&mut self, stage: u8) -> PyResult<()> {
        if stage > 2 {
            return Err(PyValueError::new_err(format!("stage must be 0, 1 or 2, got {stage}")));
        }
        for t in &mut self.tasks {
            t.config.stage = stage;
        }
        Ok(())
    }

    /// `"state"`, `"pointcloud"` or `"state+pointcloud"`.
    #[getter]
    fn obs_mode(&self) -> &'static str {
        self.obs_mode.name()
    }

    /// (num_points, channels) of `point_cloud` observations (None in state mode).
    #[getter]
    fn point_cloud_shape(&self) -> Option<(usize, usize)> {
        self.observers[0].as_ref().map(|o| (o.config.num_points, o.channels()))
    }

    /// Size of `agent_pos` (robot joint positions then velocities).
    #[getter]
    fn agent_pos_size(&self) -> usize {
        2 * self.tasks[0].scene.robot.dof()
    }

    /// Resets every env; `seeds` (one per env) re-seeds them. Returns obs: (N, D) in state mode,
    /// else a dict of arrays `agent_pos` (N, P), `point_cloud` (N, num_points, C) and `state`.
    #[pyo3(signature = (seeds=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Option<Vec<u64>>) -> PyResult<Bound<'py, PyAny>> {
        guard(|| {
            if let Some(s) = &seeds {
                if s.len() != self.tasks.len() {
                    return Err(PyValueError::new_err(format!("seeds must have length {}, got {}", self.tasks.len(), s.len())));
                }
            }
            let mode = self.obs_mode;
            let parts: Vec<vision::ObsParts> = self
                .tasks
                .iter_mut()
                .zip(self.observers.iter_mut())
                .enumerate()
                .map(|(i, (t, o))| {
                    let seed = seeds.as_ref().map(|s| s[i]);
                    let obs = t.reset(seed);
                    if let (Some(o), Some(s)) = (o.as_mut(), seed) {
                        o.reseed(s);
                    }
                    vision::observe(mode, t, o.as_mut(), Some(obs))
                })
                .collect();
            self.batch_obs(py, parts)
        })
    }

    /// Steps every env with actions (N, A). Finished envs are reset automatically; their last
    /// observation is returned in `final_obs` (rows of other envs are zero).
    /// Returns (obs, rewards, terminated, truncated, final_obs, infos) where infos is a dict of
    /// arrays: success (N,) final goal distance < 0.1 m, goal_distance, object_error, stage, lifted,
    /// and per finished env its episode metrics columns (NaN elsewhere).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyAny>,
        Bound<'py, PyDict>,
    )> {
        guard(|| {
            let n = self.tasks.len();
            let a = actions.as_array();
            let na = self.tasks[0].action_size();
            if a.shape() != [n, na] {
                return Err(PyValueError::new_err(format!("actions must have shape ({n}, {na}), got {:?}", a.shape())));
            }
            let rows: Vec<Vec<f64>> = (0..n).map(|i| a.row(i).to_vec()).collect();
            for (i, r) in rows.iter().enumerate() {
                if let Some(j) = r.iter().position(|x| !x.is_finite()) {
                    return Err(PyValueError::new_err(format!("actions[{i}, {j}] is not finite ({})", r[j])));
                }
            }
            let tasks = &mut self.tasks;
            let observers = &mut self.observers;
            let pool = &self.pool;
            let mode = self.obs_mode;
            type Out = (vision::ObsParts, f64, bool, bool, Option<vision::ObsParts>, Evaluation, Option<[f64; 8]>);
            let out: Vec<Result<Out, VividexError>> = py.detach(|| {
                pool.install(|| {
                    tasks
                        .par_iter_mut()
                        .zip(observers.par_iter_mut())
                        .zip(rows.par_iter())
                        .map(|((t, o), act)| {
                            let r = t.step(act)?;
                            let mut obs = vision::observe(mode, t, o.as_mut(), None);
                            let mut final_obs = None;
                            let mut metrics = None;
                            if r.terminated || r.truncated {
                                let m = t.metrics();
                                metrics = Some([m.sr10, m.sr5, m.sr3, m.e_o, m.e_h, m.sr_o, m.sr_h, m.max_lift]);
                                let first = t.reset(None);
                                final_obs = Some(std::mem::replace(&mut obs, vision::observe(mode, t, o.as_mut(), Some(first))));
                            }
                            Ok((obs, r.reward.total, r.terminated, r.truncated, final_obs, r.eval, metrics))
                        })
                        .collect()
                })
            });
            let mut obs = Vec::with_capacity(n);
            let mut rew = Vec::with_capacity(n);
            let mut term = Vec::with_capacity(n);
            let mut trunc = Vec::with_capacity(n);
            let zero = self.zero_obs();
            let mut fin = Vec::with_capacity(n);
            let mut goal_d = vec![0.0; n];
            let mut obj_e = vec![0.0; n];
            let mut stage = vec![0u8; n];
            let mut lifted = vec![false; n];
            let mut pre_ok = vec![false; n];
            let mut success = vec![0.0; n];
            let mut mcols: Vec<Vec<f64>> = vec![vec![f64::NAN; n]; 8];
            for (i, o) in out.into_iter().enumerate() {
                let (ob, r, te, tr, f, e, m) = o.map_err(to_py)?;
                obs.push(ob);
                rew.push(r);
                term.push(te);
                trunc.push(tr);
                fin.push(f.unwrap_or_else(|| zero.clone()));
                goal_d[i] = e.goal_distance;
                obj_e[i] = e.object_error;
                stage[i] = e.stage;
                lifted[i] = e.lifted;
                pre_ok[i] = e.pregrasp_success;
                success[i] = e.success;
                if let Some(m) = m {
                    for k in 0..8 {
                        mcols[k][i] = m[k];
                    }
                }
            }
            let infos = PyDict::new(py);
            infos.set_item("goal_distance", PyArray1::from_vec(py, goal_d))?;
            infos.set_item("object_error", PyArray1::from_vec(py, obj_e))?;
            infos.set_item("stage", PyArray1::from_vec(py, stage))?;
            infos.set_item("lifted", PyArray1::from_vec(py, lifted))?;
            infos.set_item("pregrasp_success", PyArray1::from_vec(py, pre_ok))?;
            infos.set_item("success", PyArray1::from_vec(py, success))?;
            for (k, name) in ["SR10", "SR5", "SR3", "E_o", "E_h", "SR_o", "SR_h", "max_lift"].iter().enumerate() {
                infos.set_item(*name, PyArray1::from_vec(py, mcols[k].clone()))?;
            }
            Ok((self.batch_obs(py, obs)?, PyArray1::from_vec(py, rew), PyArray1::from_vec(py, term), PyArray1::from_vec(py, trunc), self.batch_obs(py, fin)?, infos))
        })
    }

    /// Render env `i` as an RGB image (height, width, 3) uint8; see `TaskEnv.render_rgb`.
    #[pyo3(signature = (i=0, width=480, height=480, camera=None, show_marker=true))]
    fn render_rgb<'py>(&self, py: Python<'py>, i: usize, width: usize, height: usize, camera: Option<&Bound<'py, PyAny>>, show_marker: bool) -> PyResult<Bound<'py, PyArray3<u8>>> {
        guard(|| {
            let t = self.tasks.get(i).ok_or_else(|| PyValueError::new_err(format!("env index {i} out of range")))?;
            let cam = vision::render_camera(camera, width, height, t.config.hand)?;
            let mut r = RgbRenderer::new(&t.scene, HandGeometry::Visual).map_err(to_py)?;
            Ok(vision::render_rgb(py, &mut r, t, &cam, show_marker))
        })
    }

    /// Reference-replay actions of env `i` for its current episode.
    fn reference_actions<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let t = self.tasks.get(i).ok_or_else(|| PyValueError::new_err(format!("env index {i} out of range")))?;
        PyArray2::from_vec2(py, &t.reference_actions()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }
}

impl BatchEnv {
    fn zero_obs(&self) -> vision::ObsParts {
        let mode = self.obs_mode;
        let pc = self.observers[0].as_ref().map(|o| o.observation_len()).unwrap_or(0);
        vision::ObsParts {
            state: mode.has_state().then(|| vec![0.0; self.tasks[0].observation_size()]),
            agent_pos: mode.has_point_cloud().then(|| vec![0.0; 2 * self.tasks[0].scene.robot.dof()]),
            point_cloud: mode.has_point_cloud().then(|| vec![0.0; pc]),
        }
    }

    fn batch_obs<'py>(&self, py: Python<'py>, parts: Vec<vision::ObsParts>) -> PyResult<Bound<'py, PyAny>> {
        let (np, c) = self.observers[0].as_ref().map(|o| (o.config.num_points, o.channels())).unwrap_or((0, 0));
        vision::batch_obs_to_py(py, self.obs_mode, parts, np, c)
    }
}

/// Low-level access to the simulator (robot + object + table), for tests and benchmarks.
#[pyclass(module = "vividex_envs._vividex", unsendable)]
struct Simulator {
    scene: Scene,
    saved: Option<Snapshot>,
    hand: Hand,
}

#[pymethods]
impl Simulator {
    #[new]
    #[pyo3(signature = (object=None, data_dir=None, gym_adroit_xml=None, sim=None, hand="adroit"))]
    fn new(
        object: Option<String>,
        data_dir: Option<PathBuf>,
        gym_adroit_xml: Option<PathBuf>,
        sim: Option<&Bound<'_, PyDict>>,
        hand: &str,
    ) -> PyResult<Self> {
        guard(|| {
            let hand = Hand::parse(hand).map_err(to_py)?;
            let robot = Arc::new(hand.load_robot(data_dir.as_deref(), gym_adroit_xml.as_deref()).map_err(to_py)?);
            let spec = match &object {
                Some(o) => {
                    let id = objects::resolve_object_id(o, data_dir.as_deref()).map_err(to_py)?;
                    let mut spec = match &data_dir {
                        Some(d) => objects::load_from_data(d, &id).map_err(to_py)?,
                        None => objects::builtin(&id).map_err(to_py)?,
                    };
                    hand.adapt_object(&mut spec);
                    Some(spec)
                }
                None => None,
            };
            let cfg = match sim {
                Some(s) => sim_config_from(hand.sim_config(), s)?,
                None => hand.sim_config(),
            };
            Ok(Simulator { scene: Scene::new(robot, spec, cfg).map_err(to_py)?, saved: None, hand })
        })
    }

    /// `"adroit"` or `"allegro"`.
    #[getter]
    fn hand(&self) -> &'static str {
        self.hand.name()
    }

    /// Palm body name.
    #[getter]
    fn palm_body(&self) -> &'static str {
        self.hand.palm_body()
    }

    /// Arm joints `[0, n_arm)` of `q0` moved by damped least squares so that body `body` reaches
    /// the world pose (`pos` (3,), `quat` wxyz (4,)); returns (q, position error m, angle error rad).
    #[pyo3(signature = (body, pos, quat, q0, n_arm=6, iterations=200))]
    fn arm_ik<'py>(
        &self,
        py: Python<'py>,
        body: &str,
        pos: PyReadonlyArray1<f64>,
        quat: PyReadonlyArray1<f64>,
        q0: PyReadonlyArray1<f64>,
        n_arm: usize,
        iterations: usize,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, f64)> {
        let robot = &self.scene.robot;
        let i = robot.body_index(body).ok_or_else(|| to_py(VividexError::unknown("body", body, &[])))?;
        let (p, q, q0) = (pos.as_slice()?, quat.as_slice()?, q0.as_slice()?);
        if p.len() != 3 || q.len() != 4 || q0.len() != robot.dof() || n_arm > robot.dof() {
            return Err(PyValueError::new_err(format!(
                "arm_ik needs pos (3,), quat (4,), q0 ({},) and n_arm <= {}",
                robot.dof(),
                robot.dof()
            )));
        }
        let target = rapier3d::na::Isometry3::from_parts(
            rapier3d::na::Translation3::new(p[0], p[1], p[2]),
            vividex_core::math::quat_wxyz([q[0], q[1], q[2], q[3]]),
        );
        let (sol, ep, ew) = vividex_core::model::ik::solve_pose(robot, q0, i, 0..n_arm, &target, iterations);
        Ok((PyArray1::from_vec(py, sol), ep, ew))
    }

    #[getter]
    fn dof(&self) -> usize {
        self.scene.robot.dof()
    }

    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.scene.robot.joint_names()
    }

    #[getter]
    fn body_names(&self) -> Vec<String> {
        self.scene.robot.bodies.iter().map(|b| b.name.clone()).collect()
    }

    /// (lo, hi) per actuator.
    #[getter]
    fn ctrl_ranges(&self) -> Vec<(f64, f64)> {
        self.scene.robot.actuators.iter().map(|a| a.ctrlrange).collect()
    }

    /// Servo stiffness per actuator.
    #[getter]
    fn actuator_kp(&self) -> Vec<f64> {
        self.scene.robot.actuators.iter().map(|a| a.kp).collect()
    }

    #[getter]
    fn joint_ranges(&self) -> Vec<(f64, f64)> {
        self.scene.robot.joint_limits()
    }

    #[getter]
    fn object_mass(&self) -> Option<f64> {
        self.scene.object_mass()
    }

    #[getter]
    fn object_origin_height(&self) -> Option<f64> {
        self.scene.object.as_ref().map(|o| o.spec.origin_height)
    }

    fn qpos<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.scene.qpos())
    }

    fn qvel<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.scene.qvel())
    }

    fn set_qpos(&mut self, q: PyReadonlyArray1<f64>) -> PyResult<()> {
        guard(|| self.scene.set_qpos(q.as_slice()?).map_err(to_py))
    }

    fn set_ctrl(&mut self, c: PyReadonlyArray1<f64>) -> PyResult<()> {
        guard(|| self.scene.set_ctrl(c.as_slice()?).map_err(to_py))
    }

    fn ctrl_for_qpos<'py>(&self, py: Python<'py>, q: PyReadonlyArray1<f64>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = q.as_slice()?;
        if q.len() != self.scene.robot.dof() {
            return Err(PyValueError::new_err(format!("qpos must have shape ({},), got ({},)", self.scene.robot.dof(), q.len())));
        }
        Ok(PyArray1::from_vec(py, self.scene.ctrl_for_qpos(q)))
    }

    /// Advances `n` control steps.
    #[pyo3(signature = (n=1))]
    fn step(&mut self, py: Python<'_>, n: usize) -> PyResult<()> {
        guard(|| {
            let scene = &mut self.scene;
            py.detach(|| {
                for _ in 0..n {
                    scene.step();
                }
            });
            Ok(())
        })
    }

    /// World position of a robot body.
    fn body_position<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let i = self.scene.robot.body_index(name).ok_or_else(|| {
            let names: Vec<String> = self.scene.robot.bodies.iter().map(|b| b.name.clone()).collect();
            to_py(VividexError::UnknownName { kind: "body".into(), name: name.into(), known: names.join(", ") })
        })?;
        Ok(PyArray1::from_slice(py, self.scene.body_pose(i).translation.vector.as_slice()))
    }

    /// World pose of a robot body as (position (3,), quaternion wxyz (4,)).
    fn body_pose<'py>(&self, py: Python<'py>, name: &str) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
        let i = self.scene.robot.body_index(name).ok_or_else(|| PyValueError::new_err(format!("unknown body '{name}'")))?;
        let p = self.scene.body_pose(i);
        let q = p.rotation;
        Ok((PyArray1::from_slice(py, p.translation.vector.as_slice()), PyArray1::from_slice(py, &[q.w, q.i, q.j, q.k])))
    }

    /// Object body origin (3,) and quaternion wxyz (4,).
    fn object_pose<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
        let p = self.scene.object_pose().ok_or_else(|| PyValueError::new_err("scene has no object"))?;
        let q = p.rotation;
        Ok((PyArray1::from_slice(py, p.translation.vector.as_slice()), PyArray1::from_slice(py, &[q.w, q.i, q.j, q.k])))
    }

    fn object_com<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let c = self.scene.object_com().ok_or_else(|| PyValueError::new_err("scene has no object"))?;
        Ok(PyArray1::from_slice(py, c.as_slice()))
    }

    /// Teleports the object (origin position, quaternion wxyz) with zero velocity.
    fn set_object_pose(&mut self, pos: PyReadonlyArray1<f64>, quat: PyReadonlyArray1<f64>) -> PyResult<()> {
        let p = pos.as_slice()?;
        let q = quat.as_slice()?;
        if p.len() != 3 || q.len() != 4 || p.iter().chain(q).any(|x| !x.is_finite()) {
            return Err(PyValueError::new_err("object pose needs a finite position (3,) and quaternion (4,)"));
        }
        let iso = rapier3d::na::Isometry3::from_parts(
            rapier3d::na::Translation3::new(p[0], p[1], p[2]),
            vividex_core::math::quat_wxyz([q[0], q[1], q[2], q[3]]),
        );
        self.scene.set_object_pose(&iso);
        Ok(())
    }

    /// Per-fingertip contact with the object (thumb, index, middle, ring[, little]).
    fn fingertip_contacts(&self) -> Vec<bool> {
        let tips: &[&str] = match self.hand {
            Hand::Adroit => &["thdistal", "ffdistal", "mfdistal", "rfdistal", "lfdistal"],
            Hand::Allegro => self.hand.fingertip_bodies(),
        };
        tips.iter()
            .map(|n| self.scene.robot.body_index(n).map(|i| self.scene.body_touches_object(i)).unwrap_or(false))
            .collect()
    }

    /// Moves the goal marker (visual only).
    fn set_marker(&mut self, pos: PyReadonlyArray1<f64>) -> PyResult<()> {
        let p = pos.as_slice()?;
        if p.len() != 3 || p.iter().any(|x| !x.is_finite()) {
            return Err(PyValueError::new_err("marker position needs 3 finite numbers"));
        }
        self.scene.set_marker(&rapier3d::na::Vector3::new(p[0], p[1], p[2]));
        Ok(())
    }

    /// Whether anything touches the goal marker (never).
    fn marker_touched(&self) -> bool {
        self.scene.marker_touched()
    }

    fn robot_touches_object(&self) -> bool {
        self.scene.robot_touches_object()
    }

    fn object_touches_table(&self) -> bool {
        self.scene.object_touches_table()
    }

    fn robot_object_contact_count(&self) -> usize {
        self.scene.robot_object_contact_count()
    }

    /// Total (normal, tangential) robot-object contact force over the last physics step (N).
    fn contact_force(&self) -> (f64, f64) {
        self.scene.robot_object_contact_force()
    }

    fn max_penetration(&self) -> f64 {
        self.scene.max_robot_object_penetration()
    }

    fn is_finite(&self) -> bool {
        self.scene.is_finite()
    }

    /// Saves the state (one slot).
    fn save(&mut self) {
        self.saved = Some(self.scene.snapshot());
    }

    /// Restores the state saved by `save`.
    fn restore(&mut self) -> PyResult<()> {
        let s = self.saved.as_ref().ok_or_else(|| PyValueError::new_err("nothing saved"))?;
        self.scene.restore(s);
        Ok(())
    }
}

/// Forward kinematics: world positions (T, K, 3) of `bodies` for qpos (T, dof).
#[pyfunction]
#[pyo3(signature = (qpos, bodies, data_dir=None, gym_adroit_xml=None))]
fn forward_kinematics<'py>(
    py: Python<'py>,
    qpos: PyReadonlyArray2<'py, f64>,
    bodies: Vec<String>,
    data_dir: Option<PathBuf>,
    gym_adroit_xml: Option<PathBuf>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    guard(|| {
        let robot: Robot = load_robot(data_dir.as_deref(), gym_adroit_xml.as_deref()).map_err(to_py)?;
        let q = qpos.as_array();
        if q.shape()[1] != robot.dof() {
            return Err(PyValueError::new_err(format!("qpos must have shape (T, {}), got {:?}", robot.dof(), q.shape())));
        }
        let idx: Vec<usize> = bodies
            .iter()
            .map(|b| {
                robot.body_index(b).ok_or_else(|| {
                    let names: Vec<String> = robot.bodies.iter().map(|x| x.name.clone()).collect();
                    to_py(VividexError::UnknownName { kind: "body".into(), name: b.clone(), known: names.join(", ") })
                })
            })
            .collect::<PyResult<_>>()?;
        let out: Vec<Vec<Vec<f64>>> = (0..q.shape()[0])
            .map(|t| {
                let poses = robot.forward_kinematics(&q.row(t).to_vec());
                idx.iter().map(|&i| poses[i].translation.vector.as_slice().to_vec()).collect()
            })
            .collect();
        PyArray3::from_vec3(py, &out).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    })
}

/// Loads and validates a trajectory npz; returns its arrays as a dict.
#[pyfunction]
fn load_trajectory<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let t = Trajectory::load(&path).map_err(to_py)?;
        let d = PyDict::new(py);
        d.set_item("object_name", &t.object_name)?;
        d.set_item("robot_qpos", PyArray2::from_vec2(py, &t.robot_qpos).map_err(|e| PyRuntimeError::new_err(e.to_string()))?)?;
        let jpos: Vec<Vec<Vec<f64>>> = t.robot_jpos.iter().map(|f| f.iter().map(|p| p.as_slice().to_vec()).collect()).collect();
        d.set_item("robot_jpos", PyArray3::from_vec3(py, &jpos).map_err(|e| PyRuntimeError::new_err(e.to_string()))?)?;
        let tr: Vec<Vec<f64>> = t.object_translation.iter().map(|p| p.as_slice().to_vec()).collect();
        d.set_item("object_translation", PyArray2::from_vec2(py, &tr).map_err(|e| PyRuntimeError::new_err(e.to_string()))?)?;
        let q: Vec<Vec<f64>> = t.object_orientation.iter().map(|q| vec![q.w, q.i, q.j, q.k]).collect();
        d.set_item("object_orientation", PyArray2::from_vec2(py, &q).map_err(|e| PyRuntimeError::new_err(e.to_string()))?)?;
        d.set_item("pregrasp_step", t.pregrasp_step)?;
        d.set_item("length", t.len())?;
        Ok(d)
    })
}

/// World poses of the palm and the 4 fingertips of the floating Allegro hand for reference qpos
/// rows (T, 22) of `trajectories/allegro`: array (T, 5, 7) of position + quaternion wxyz.
#[pyfunction]
fn allegro_reference_poses<'py>(py: Python<'py>, data_dir: PathBuf, qpos: PyReadonlyArray2<f64>) -> PyResult<Bound<'py, PyArray3<f64>>> {
    guard(|| {
        let robot = vividex_core::model::ur5_allegro::load_floating(Some(&data_dir)).map_err(to_py)?;
        let q = qpos.as_array();
        if q.ncols() != robot.dof() {
            return Err(PyValueError::new_err(format!("qpos must have shape (T, {}), got {:?}", robot.dof(), q.shape())));
        }
        let idx: Vec<usize> =
            vividex_core::model::ur5_allegro::JPOS_BODIES.iter().map(|b| robot.body_index(b).unwrap()).collect();
        let out: Vec<Vec<Vec<f64>>> = q
            .rows()
            .into_iter()
            .map(|row| {
                let fk = robot.forward_kinematics(&row.to_vec());
                idx.iter()
                    .map(|&i| {
                        let (t, r) = (fk[i].translation.vector, fk[i].rotation);
                        vec![t.x, t.y, t.z, r.w, r.i, r.j, r.k]
                    })
                    .collect()
            })
            .collect();
        PyArray3::from_vec3(py, &out).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    })
}

/// Ids and short names of the built-in object stand-ins.
#[pyfunction]
fn builtin_objects() -> Vec<(String, String)> {
    objects::BUILTIN_OBJECTS.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect()
}

/// Triggers an internal panic (tests check it surfaces as RuntimeError).
#[pyfunction]
fn _panic_for_tests() -> PyResult<()> {
    guard(|| panic!("deliberate test panic"))
}

#[pymodule]
fn _vividex(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<TaskEnv>()?;
    m.add_class::<BatchEnv>()?;
    m.add_class::<Simulator>()?;
    m.add_function(wrap_pyfunction!(forward_kinematics, m)?)?;
    m.add_function(wrap_pyfunction!(load_trajectory, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_objects, m)?)?;
    m.add_function(wrap_pyfunction!(allegro_reference_poses, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    retarget::register(m)?;
    m.add("VividexDataError", m.py().get_type::<VividexDataError>())?;
    m.add("UnknownNameError", m.py().get_type::<UnknownNameError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("build_profile", if cfg!(debug_assertions) { "debug" } else { "release" })?;
    Ok(())
}
