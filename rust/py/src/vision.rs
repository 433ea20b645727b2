//! PyO3 glue of the point-cloud observations and RGB rendering (`obs_mode`, `point_cloud={...}`,
//! `render_rgb`), kept apart from `lib.rs` so that the task glue stays small.

use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vividex_core::render::camera::{upstream_camera, Camera, SAPIEN_CAMERA_POS, SAPIEN_CAMERA_TARGET, SAPIEN_FOVY_DEG, SAPIEN_RESOLUTION, UPSTREAM_FOVY_DEG, UPSTREAM_RESOLUTION};
use vividex_core::render::pointcloud::PointSource;
use vividex_core::render::{FrameFeatures, HandGeometry, ObsMode, PointCloudConfig, PointCloudObserver, RgbRenderer, Sampling};
use vividex_core::model::hand::Hand;
use vividex_core::tasks::imitation::ImitationTask;
use vividex_core::VividexError;

use crate::to_py;

/// Keys accepted by `point_cloud={...}`.
pub const POINT_CLOUD_KEYS: [&str; 13] = [
    "num_points", "sampling", "frame", "depth_noise", "cameras", "resolution", "fovy", "crop_z_min", "crop_box",
    "hand_geometry", "hand_mesh_cell", "mesh_error", "parallel_cameras",
];

fn value_error(key: &str, e: PyErr) -> PyErr {
    PyValueError::new_err(format!("point_cloud['{key}']: {e}"))
}

fn camera_from_dict(d: &Bound<'_, PyDict>, k: usize, res: (usize, usize), fovy: f64) -> PyResult<Camera> {
    let get = |key: &str| d.get_item(key);
    let name: String = match get("name")? {
        Some(n) => n.extract()?,
        None => format!("camera{k}"),
    };
    let (w, h) = match get("resolution")? {
        Some(r) => parse_resolution(&r)?,
        None => res,
    };
    let fovy: f64 = match get("fovy")? {
        Some(f) => f.extract()?,
        None => fovy,
    };
    for key in d.keys() {
        let key: String = key.extract()?;
        if !["name", "pos", "quat", "target", "resolution", "fovy"].contains(&key.as_str()) {
            return Err(to_py(VividexError::unknown("camera option", &key, &["name", "pos", "quat", "target", "resolution", "fovy"])));
        }
    }
    let pos: [f64; 3] = get("pos")?
        .ok_or_else(|| PyValueError::new_err(format!("point_cloud['cameras'][{k}] needs 'pos' (3 floats)")))?
        .extract()
        .map_err(|e| value_error("cameras", e))?;
    let cam = match (get("quat")?, get("target")?) {
        (Some(q), None) => Camera::from_pos_quat(&name, pos, q.extract().map_err(|e| value_error("cameras", e))?, w, h, fovy),
        (None, Some(t)) => Camera::look_at(&name, pos, t.extract().map_err(|e| value_error("cameras", e))?, w, h, fovy),
        _ => {
            return Err(PyValueError::new_err(format!(
                "point_cloud['cameras'][{k}] needs exactly one of 'quat' (w, x, y, z) or 'target' (3 floats)"
            )))
        }
    };
    cam.map_err(to_py)
}

fn parse_resolution(r: &Bound<'_, PyAny>) -> PyResult<(usize, usize)> {
    if let Ok(n) = r.extract::<usize>() {
        return Ok((n, n));
    }
    match r.extract::<Vec<usize>>() {
        Ok(v) if v.len() == 2 => Ok((v[0], v[1])),
        _ => Err(PyValueError::new_err(format!("resolution must be an int or (width, height), got {r}"))),
    }
}

/// Parses `point_cloud={...}` (None: the defaults of `hand`: [MJ]'s three cameras for the Adroit
/// hand, the SAPIEN scene's camera and crop box for the UR5 + Allegro, `PointCloudConfig::sapien`).
pub fn point_cloud_config(d: Option<&Bound<'_, PyDict>>, hand: Hand) -> PyResult<PointCloudConfig> {
    let mut c = match hand {
        Hand::Adroit => PointCloudConfig::default(),
        Hand::Allegro => PointCloudConfig::sapien(),
    };
    let Some(d) = d else { return Ok(c) };
    // Camera dicts without their own size / field of view take the hand's scene's.
    let (mut res, mut fovy) = match hand {
        Hand::Adroit => ((UPSTREAM_RESOLUTION, UPSTREAM_RESOLUTION), UPSTREAM_FOVY_DEG),
        Hand::Allegro => (SAPIEN_RESOLUTION, SAPIEN_FOVY_DEG),
    };
    if let Some(r) = d.get_item("resolution")? {
        res = parse_resolution(&r)?;
    }
    if let Some(f) = d.get_item("fovy")? {
        fovy = f.extract().map_err(|e| value_error("fovy", e))?;
    }
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        match key.as_str() {
            "num_points" => c.num_points = v.extract().map_err(|e| value_error(&key, e))?,
            "sampling" => c.sampling = Sampling::parse(&v.extract::<String>()?).map_err(to_py)?,
            "frame" => c.features = FrameFeatures::parse(&v.extract::<String>()?).map_err(to_py)?,
            "depth_noise" => c.depth_noise_std = v.extract().map_err(|e| value_error(&key, e))?,
            "crop_z_min" => c.crop_z_min = v.extract().map_err(|e| value_error(&key, e))?,
            "crop_box" => {
                c.crop_box = if v.is_none() { None } else { Some(v.extract().map_err(|e| value_error(&key, e))?) }
            }
            "hand_geometry" => c.hand = HandGeometry::parse(&v.extract::<String>()?).map_err(to_py)?,
            "hand_mesh_cell" => c.hand_mesh_cell = v.extract().map_err(|e| value_error(&key, e))?,
            "mesh_error" => c.mesh_error = v.extract().map_err(|e| value_error(&key, e))?,
            "parallel_cameras" => c.parallel_cameras = v.extract().map_err(|e| value_error(&key, e))?,
            "resolution" | "fovy" | "cameras" => {}
            other => return Err(to_py(VividexError::unknown("point_cloud option", other, &POINT_CLOUD_KEYS))),
        }
    }
    let cams: Vec<Camera> = match d.get_item("cameras")? {
        None => c.cameras.clone(),
        Some(list) => {
            let list = list.cast_into::<PyList>().map_err(|_| PyValueError::new_err("point_cloud['cameras'] must be a list of camera names or dicts"))?;
            let mut out = vec![];
            for (k, item) in list.iter().enumerate() {
                if let Ok(name) = item.extract::<String>() {
                    out.push(upstream_camera(&name).map_err(to_py)?);
                } else if let Ok(cd) = item.cast::<PyDict>() {
                    out.push(camera_from_dict(cd, k, res, fovy)?);
                } else {
                    return Err(PyValueError::new_err(format!("point_cloud['cameras'][{k}] must be a camera name or a dict, got {item}")));
                }
            }
            out
        }
    };
    c.cameras = cams
        .into_iter()
        .map(|cam| Camera { fovy_deg: if d.contains("fovy").unwrap_or(false) { fovy } else { cam.fovy_deg }, ..cam })
        .map(|cam| if d.contains("resolution").unwrap_or(false) { cam.with_resolution(res.0, res.1) } else { cam })
        .collect();
    c.validate().map_err(to_py)?;
    Ok(c)
}

/// Parses `obs_mode`.
pub fn obs_mode(name: &str) -> PyResult<ObsMode> {
    ObsMode::parse(name).map_err(to_py)
}

/// One env's observation parts, computed without the GIL.
#[derive(Clone)]
pub struct ObsParts {
    pub state: Option<Vec<f32>>,
    pub agent_pos: Option<Vec<f32>>,
    pub point_cloud: Option<Vec<f32>>,
}

/// Computes the observation parts of `task` for `mode` (`state` reuses an already computed
/// state vector when given).
pub fn observe(mode: ObsMode, task: &ImitationTask, observer: Option<&mut PointCloudObserver>, state: Option<Vec<f32>>) -> ObsParts {
    let state = if mode.has_state() { Some(state.unwrap_or_else(|| task.observation())) } else { None };
    let (agent_pos, point_cloud) = match (mode.has_point_cloud(), observer) {
        (true, Some(o)) => (Some(task.proprioception()), Some(o.observe(&task.scene, &task.episode.goal))),
        _ => (None, None),
    };
    ObsParts { state, agent_pos, point_cloud }
}

/// A single env's observation as Python: the state array, or a dict.
pub fn obs_to_py<'py>(py: Python<'py>, mode: ObsMode, parts: ObsParts, observer: Option<&PointCloudObserver>) -> PyResult<Bound<'py, PyAny>> {
    if mode == ObsMode::State {
        return Ok(PyArray1::from_vec(py, parts.state.unwrap_or_default()).into_any());
    }
    let d = PyDict::new(py);
    if let Some(s) = parts.state {
        d.set_item("state", PyArray1::from_vec(py, s))?;
    }
    d.set_item("agent_pos", PyArray1::from_vec(py, parts.agent_pos.unwrap_or_default()))?;
    let o = observer.ok_or_else(|| PyRuntimeError::new_err("point-cloud mode without an observer"))?;
    let c = o.channels();
    let pc = PyArray1::from_vec(py, parts.point_cloud.unwrap_or_default()).reshape([o.config.num_points, c])?;
    d.set_item("point_cloud", pc)?;
    Ok(d.into_any())
}

/// Batched observations: (N, D) state array, or a dict of (N, ...) arrays.
pub fn batch_obs_to_py<'py>(py: Python<'py>, mode: ObsMode, parts: Vec<ObsParts>, num_points: usize, channels: usize) -> PyResult<Bound<'py, PyAny>> {
    let n = parts.len();
    let mut states = vec![];
    let mut agent = vec![];
    let mut pcs: Vec<f32> = vec![];
    for p in parts {
        if let Some(s) = p.state {
            states.push(s);
        }
        if let Some(a) = p.agent_pos {
            agent.push(a);
        }
        if let Some(c) = p.point_cloud {
            pcs.extend(c);
        }
    }
    let state_arr = || PyArray2::from_vec2(py, &states).map_err(|e| PyRuntimeError::new_err(e.to_string()));
    if mode == ObsMode::State {
        return Ok(state_arr()?.into_any());
    }
    let d = PyDict::new(py);
    if mode.has_state() {
        d.set_item("state", state_arr()?)?;
    }
    d.set_item("agent_pos", PyArray2::from_vec2(py, &agent).map_err(|e| PyRuntimeError::new_err(e.to_string()))?)?;
    d.set_item("point_cloud", PyArray1::from_vec(py, pcs).reshape([n, num_points, channels])?)?;
    Ok(d.into_any())
}

/// Source of each row of the last point cloud: 0 object, 1 hand, 255 padding.
pub fn sources_to_py<'py>(py: Python<'py>, o: &PointCloudObserver) -> Bound<'py, PyArray1<u8>> {
    let mut s: Vec<u8> = o.sampled_sources().iter().map(|s| if *s == PointSource::Object { 0 } else { 1 }).collect();
    s.resize(o.config.num_points, 255);
    PyArray1::from_vec(py, s)
}

/// Default `render_rgb` view: from the far side of the table, facing the hand as it reaches in.
pub const DEFAULT_RENDER_EYE: [f64; 3] = [0.35, 0.55, 0.45];
pub const DEFAULT_RENDER_TARGET: [f64; 3] = [-0.05, -0.1, 0.1];

/// The camera of `render_rgb`: an upstream name or a dict as in `point_cloud['cameras']`; `None`:
/// [`DEFAULT_RENDER_EYE`] for the Adroit hand, the SAPIEN scene's depth camera pose
/// (`SAPIEN_CAMERA_POS`, fovy 42.5 deg) for the UR5 + Allegro.
pub fn render_camera(camera: Option<&Bound<'_, PyAny>>, width: usize, height: usize, hand: Hand) -> PyResult<Camera> {
    let cam = match (camera, hand) {
        (None, Hand::Adroit) => Camera::look_at("render", DEFAULT_RENDER_EYE, DEFAULT_RENDER_TARGET, width, height, UPSTREAM_FOVY_DEG).map_err(to_py)?,
        (None, Hand::Allegro) => Camera::look_at("render", SAPIEN_CAMERA_POS, SAPIEN_CAMERA_TARGET, width, height, SAPIEN_FOVY_DEG).map_err(to_py)?,
        (Some(c), _) => {
            if let Ok(name) = c.extract::<String>() {
                upstream_camera(&name).map_err(to_py)?.with_resolution(width, height)
            } else if let Ok(d) = c.cast::<PyDict>() {
                camera_from_dict(d, 0, (width, height), UPSTREAM_FOVY_DEG)?
            } else {
                return Err(PyValueError::new_err(format!("camera must be None, a camera name or a dict, got {c}")));
            }
        }
    };
    cam.validate().map_err(to_py)?;
    Ok(cam)
}

/// Renders `task` into an (H, W, 3) uint8 array.
pub fn render_rgb<'py>(py: Python<'py>, renderer: &mut RgbRenderer, task: &ImitationTask, cam: &Camera, show_marker: bool) -> Bound<'py, PyArray3<u8>> {
    let img = py.detach(|| renderer.render(&task.scene, cam, show_marker));
    PyArray1::from_vec(py, img).reshape([cam.height, cam.width, 3]).expect("image size")
}

/// Camera parameters as dicts: name, width, height, fovy, focal (px), cx, cy, and
/// `pose` (4 x 4 camera-to-world, MuJoCo convention: the camera looks along its -z axis).
pub fn cameras_to_py<'py>(py: Python<'py>, cams: &[Camera]) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for c in cams {
        let d = PyDict::new(py);
        d.set_item("name", &c.name)?;
        d.set_item("width", c.width)?;
        d.set_item("height", c.height)?;
        d.set_item("fovy", c.fovy_deg)?;
        d.set_item("focal", c.focal_px())?;
        let (cx, cy) = c.principal_point();
        d.set_item("cx", cx)?;
        d.set_item("cy", cy)?;
        let m = c.pose.to_homogeneous();
        let rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| m[(i, j)]).collect()).collect();
        d.set_item("pose", PyArray2::from_vec2(py, &rows).map_err(|e| PyRuntimeError::new_err(e.to_string()))?)?;
        out.append(d)?;
    }
    Ok(out)
}

/// Depth images (K, H, W) float32 (cameras of equal size) of the object and hand.
pub fn depth_to_py<'py>(py: Python<'py>, o: &mut PointCloudObserver, task: &ImitationTask) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let (w, h) = (o.config.cameras[0].width, o.config.cameras[0].height);
    if o.config.cameras.iter().any(|c| c.width != w || c.height != h) {
        return Err(PyValueError::new_err("depth_images needs cameras of one resolution"));
    }
    let k = o.config.cameras.len();
    let imgs = py.detach(|| o.depth_images(&task.scene));
    PyArray1::from_vec(py, imgs.concat()).reshape([k, h, w])
}

/// The meshes the depth cameras see, posed in the world: list of dicts name, source (0 object,
/// 1 hand), vertices (V, 3) float32, triangles (T, 3) uint32.
pub fn meshes_to_py<'py>(py: Python<'py>, o: &PointCloudObserver, task: &ImitationTask) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for (name, src, v, t) in o.posed_meshes(&task.scene) {
        let d = PyDict::new(py);
        d.set_item("name", name)?;
        d.set_item("source", if src == PointSource::Object { 0 } else { 1 })?;
        let flat: Vec<f32> = v.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        d.set_item("vertices", PyArray1::from_vec(py, flat).reshape([v.len(), 3])?)?;
        let tf: Vec<u32> = t.iter().flat_map(|x| *x).collect();
        d.set_item("triangles", PyArray1::from_vec(py, tf).reshape([t.len(), 3])?)?;
        out.append(d)?;
    }
    Ok(out)
}
