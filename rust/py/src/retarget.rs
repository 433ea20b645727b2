//! Python bindings of `vividex_core::retarget` (Eq. 1 retargeting) and generic robot kinematics.
//! Kept apart from lib.rs; registered by [`register`]. Robots are named as in
//! `vividex_core::retarget::robots` ("adroit", "ur5_allegro").

use super::{guard, to_py};
use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rapier3d::na::{Isometry3, Translation3, Vector3};
use std::path::PathBuf;
use std::sync::Arc;
use vividex_core::math::quat_wxyz;
use vividex_core::model::objects;
use vividex_core::model::robot::Robot;
use vividex_core::retarget::correspondence::hand_table;
use vividex_core::retarget::demo::{retarget_demo, DemoOptions, HumanDemo};
use vividex_core::retarget::robots;
use vividex_core::retarget::{RetargetConfig, Retargeter};
use vividex_core::VividexError;

fn load(robot: &str, data_dir: &Option<PathBuf>, gym: &Option<PathBuf>) -> PyResult<Robot> {
    robots::load(robot, data_dir.as_deref(), gym.as_deref()).map_err(to_py)
}

fn rt<E: std::fmt::Display>(e: E) -> PyErr {
    PyRuntimeError::new_err(e.to_string())
}

fn config(alpha: f64, first_frame_iters: Option<usize>, frame_iters: Option<usize>) -> RetargetConfig {
    let d = RetargetConfig::default();
    RetargetConfig {
        alpha,
        first_frame_iters: first_frame_iters.unwrap_or(d.first_frame_iters),
        frame_iters: frame_iters.unwrap_or(d.frame_iters),
    }
}

/// (qpos (T, dof), keypoint_error (T,), iterations (T,)).
type RetargetArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<usize>>);

/// Eq. 1 for `targets` (T, K, 3) of the K bodies `link_names`: returns (qpos (T, dof),
/// keypoint_error (T,), iterations (T,)).
#[pyfunction]
#[pyo3(signature = (robot, link_names, targets, alpha=vividex_core::retarget::ALPHA, q_init=None, data_dir=None, gym_adroit_xml=None, first_frame_iters=None, frame_iters=None))]
#[allow(clippy::too_many_arguments)]
fn retarget_keypoints<'py>(
    py: Python<'py>,
    robot: &str,
    link_names: Vec<String>,
    targets: PyReadonlyArray3<'py, f64>,
    alpha: f64,
    q_init: Option<PyReadonlyArray1<'py, f64>>,
    data_dir: Option<PathBuf>,
    gym_adroit_xml: Option<PathBuf>,
    first_frame_iters: Option<usize>,
    frame_iters: Option<usize>,
) -> PyResult<RetargetArrays<'py>> {
    guard(|| {
        let r = load(robot, &data_dir, &gym_adroit_xml)?;
        let a = targets.as_array();
        let (t, k) = (a.shape()[0], a.shape()[1]);
        if a.shape()[2] != 3 || k != link_names.len() {
            return Err(PyValueError::new_err(format!(
                "targets must have shape (T, {}, 3) (one point per link name), got {:?}",
                link_names.len(),
                a.shape()
            )));
        }
        let tg: Vec<Vec<Vector3<f64>>> =
            (0..t).map(|i| (0..k).map(|j| Vector3::new(a[[i, j, 0]], a[[i, j, 1]], a[[i, j, 2]])).collect()).collect();
        let qi: Option<Vec<f64>> = q_init.map(|q| q.as_array().to_vec());
        let solver = Retargeter::new(&r, &link_names, config(alpha, first_frame_iters, frame_iters)).map_err(to_py)?;
        let out = py.detach(|| solver.retarget(&tg, qi.as_deref())).map_err(to_py)?;
        Ok((
            PyArray2::from_vec2(py, &out.qpos).map_err(rt)?,
            PyArray1::from_vec(py, out.keypoint_error),
            PyArray1::from_vec(py, out.iterations),
        ))
    })
}

/// World positions of robot bodies for qpos (T, dof): dict body name -> (T, 3). `links=None`: all.
#[pyfunction]
#[pyo3(signature = (robot, qpos, links=None, data_dir=None, gym_adroit_xml=None))]
fn robot_forward<'py>(
    py: Python<'py>,
    robot: &str,
    qpos: PyReadonlyArray2<'py, f64>,
    links: Option<Vec<String>>,
    data_dir: Option<PathBuf>,
    gym_adroit_xml: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let r = load(robot, &data_dir, &gym_adroit_xml)?;
        let q = qpos.as_array();
        if q.shape()[1] != r.dof() {
            return Err(PyValueError::new_err(format!(
                "qpos must have shape (T, {}) for robot '{robot}', got {:?}",
                r.dof(),
                q.shape()
            )));
        }
        if let Some(bad) = q.iter().position(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!("qpos has a non-finite value at flat index {bad}")));
        }
        let names: Vec<String> = links.unwrap_or_else(|| r.bodies.iter().map(|b| b.name.clone()).collect());
        let idx: Vec<usize> = names
            .iter()
            .map(|n| {
                r.body_index(n).ok_or_else(|| {
                    let known: Vec<&str> = r.bodies.iter().map(|b| b.name.as_str()).collect();
                    to_py(VividexError::unknown(&format!("body of robot '{robot}'"), n, &known))
                })
            })
            .collect::<PyResult<_>>()?;
        let t = q.shape()[0];
        let mut cols: Vec<Vec<Vec<f64>>> = vec![Vec::with_capacity(t); idx.len()];
        for i in 0..t {
            let poses = r.forward_kinematics(&q.row(i).to_vec());
            for (c, &b) in cols.iter_mut().zip(&idx) {
                c.push(poses[b].translation.vector.as_slice().to_vec());
            }
        }
        let d = PyDict::new(py);
        for (n, c) in names.iter().zip(cols) {
            let arr = if c.is_empty() { PyArray2::zeros(py, [0, 3], false) } else { PyArray2::from_vec2(py, &c).map_err(rt)? };
            d.set_item(n, arr)?;
        }
        Ok(d)
    })
}

/// Names, limits and tables of a robot: dict with dof, joint_names, joint_limits (dof, 2),
/// body_names, jpos_bodies, hand_table [(mano index, body)], couplings [(leader, follower, coeff)].
#[pyfunction]
#[pyo3(signature = (robot, data_dir=None, gym_adroit_xml=None))]
fn robot_info<'py>(py: Python<'py>, robot: &str, data_dir: Option<PathBuf>, gym_adroit_xml: Option<PathBuf>) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let r = load(robot, &data_dir, &gym_adroit_xml)?;
        let d = PyDict::new(py);
        d.set_item("name", &r.name)?;
        d.set_item("dof", r.dof())?;
        d.set_item("joint_names", r.joint_names())?;
        let lim: Vec<Vec<f64>> = r.joint_limits().iter().map(|&(a, b)| vec![a, b]).collect();
        d.set_item("joint_limits", PyArray2::from_vec2(py, &lim).map_err(rt)?)?;
        d.set_item("body_names", r.bodies.iter().map(|b| b.name.clone()).collect::<Vec<_>>())?;
        d.set_item("jpos_bodies", robots::jpos_bodies(robot).map_err(to_py)?)?;
        d.set_item("hand_table", hand_table(robot).map_err(to_py)?.to_vec())?;
        let cpl: Vec<(String, String, f64)> = r
            .couplings
            .iter()
            .map(|c| (r.joints[c.leader].1.name.clone(), r.joints[c.follower].1.name.clone(), c.coeff))
            .collect();
        d.set_item("couplings", cpl)?;
        let solver = Retargeter::new(&r, &[r.bodies[0].name.clone()], RetargetConfig::default()).map_err(to_py)?;
        d.set_item("initial_qpos", PyArray1::from_vec(py, solver.initial_qpos()))?;
        Ok(d)
    })
}

/// A human demonstration (world frame) to a reference trajectory: hand_joints (T, 21, 3) MANO
/// order, object_pos (T, 3) body origin, object_quat (T, 4) wxyz. Writes `out` (npz) when given.
#[pyfunction]
#[pyo3(signature = (robot, object_name, hand_joints, object_pos, object_quat, out=None, hand_scale=1.0, alpha=vividex_core::retarget::ALPHA, q_init=None, data_dir=None, gym_adroit_xml=None))]
#[allow(clippy::too_many_arguments)]
fn retarget_human_demo<'py>(
    py: Python<'py>,
    robot: &str,
    object_name: &str,
    hand_joints: PyReadonlyArray3<'py, f64>,
    object_pos: PyReadonlyArray2<'py, f64>,
    object_quat: PyReadonlyArray2<'py, f64>,
    out: Option<PathBuf>,
    hand_scale: f64,
    alpha: f64,
    q_init: Option<PyReadonlyArray1<'py, f64>>,
    data_dir: Option<PathBuf>,
    gym_adroit_xml: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let r = Arc::new(load(robot, &data_dir, &gym_adroit_xml)?);
        let id = objects::resolve_object_id(object_name, data_dir.as_deref()).map_err(to_py)?;
        let obj = match &data_dir {
            Some(d) => objects::load_from_data(d, &id),
            None => objects::builtin(&id),
        }
        .map_err(to_py)?;
        let hj = hand_joints.as_array();
        let (op, oq) = (object_pos.as_array(), object_quat.as_array());
        let t = hj.shape()[0];
        if hj.shape()[1..] != [21, 3] {
            return Err(PyValueError::new_err(format!("hand_joints must have shape (T, 21, 3), got {:?}", hj.shape())));
        }
        if op.shape() != [t, 3] || oq.shape() != [t, 4] {
            return Err(PyValueError::new_err(format!(
                "object_pos must have shape ({t}, 3) and object_quat ({t}, 4), got {:?} and {:?}",
                op.shape(),
                oq.shape()
            )));
        }
        let mut poses = Vec::with_capacity(t);
        for i in 0..t {
            let w = [oq[[i, 0]], oq[[i, 1]], oq[[i, 2]], oq[[i, 3]]];
            let n = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !(n.is_finite() && (n - 1.0).abs() < 1e-3) || op.row(i).iter().any(|x| !x.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "object pose of frame {i} is invalid (finite position and unit wxyz quaternion needed, |q| = {n})"
                )));
            }
            poses.push(Isometry3::from_parts(Translation3::new(op[[i, 0]], op[[i, 1]], op[[i, 2]]), quat_wxyz(w)));
        }
        let demo = HumanDemo {
            object_name: id.clone(),
            hand_joints: (0..t).map(|i| (0..21).map(|j| Vector3::new(hj[[i, j, 0]], hj[[i, j, 1]], hj[[i, j, 2]])).collect()).collect(),
            object_poses: poses,
        };
        let opts = DemoOptions {
            hand_scale,
            config: RetargetConfig { alpha, ..Default::default() },
            q_init: q_init.map(|q| q.as_array().to_vec()),
        };
        let res = py.detach(|| retarget_demo(r, obj, &demo, &opts)).map_err(to_py)?;
        if let Some(p) = &out {
            res.trajectory.save(p).map_err(to_py)?;
        }
        let tr = &res.trajectory;
        let d = PyDict::new(py);
        d.set_item("object_name", &tr.object_name)?;
        d.set_item("robot_qpos", PyArray2::from_vec2(py, &tr.robot_qpos).map_err(rt)?)?;
        let jpos: Vec<Vec<Vec<f64>>> = tr.robot_jpos.iter().map(|f| f.iter().map(|p| p.as_slice().to_vec()).collect()).collect();
        d.set_item("robot_jpos", PyArray3::from_vec3(py, &jpos).map_err(rt)?)?;
        let trans: Vec<Vec<f64>> = tr.object_translation.iter().map(|p| p.as_slice().to_vec()).collect();
        d.set_item("object_translation", PyArray2::from_vec2(py, &trans).map_err(rt)?)?;
        let quat: Vec<Vec<f64>> = tr.object_orientation.iter().map(|q| vec![q.w, q.i, q.j, q.k]).collect();
        d.set_item("object_orientation", PyArray2::from_vec2(py, &quat).map_err(rt)?)?;
        d.set_item("length", tr.len())?;
        d.set_item("pregrasp_step", tr.pregrasp_step)?;
        d.set_item("first_contact", res.first_contact)?;
        d.set_item("keypoint_error", PyArray1::from_vec(py, res.retarget.keypoint_error.clone()))?;
        d.set_item("links", res.links.clone())?;
        d.set_item("path", out.map(|p| p.display().to_string()))?;
        Ok(d)
    })
}

/// A kinematics-only URDF of the robot (joints in qpos order; couplings not written).
#[pyfunction]
#[pyo3(signature = (robot, data_dir=None, gym_adroit_xml=None))]
fn robot_urdf(robot: &str, data_dir: Option<PathBuf>, gym_adroit_xml: Option<PathBuf>) -> PyResult<String> {
    guard(|| Ok(vividex_core::model::urdf_export::kinematic_urdf(&load(robot, &data_dir, &gym_adroit_xml)?)))
}

/// Adds the functions to the extension module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(retarget_keypoints, m)?)?;
    m.add_function(wrap_pyfunction!(robot_forward, m)?)?;
    m.add_function(wrap_pyfunction!(robot_info, m)?)?;
    m.add_function(wrap_pyfunction!(robot_urdf, m)?)?;
    m.add_function(wrap_pyfunction!(retarget_human_demo, m)?)?;
    m.add("ROBOT_NAMES", robots::ROBOT_NAMES.to_vec())?;
    Ok(())
}
