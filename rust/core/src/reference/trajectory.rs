//! Reference trajectories: the npz format of `trajectories/ycb` (spec section 1), validated, split at
//! `pregrasp_step` and canonicalised as upstream (`hand_imitation/env/models/reference.py`).

use super::augment::RootFrame;
use super::npz::{read_npz, write_npz, NpyArray};
use crate::error::{Result, VividexError};
use crate::math::quat_wxyz;
use rapier3d::na::{UnitQuaternion, Vector3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A trajectory exactly as stored (one frame per 25 ms control step).
#[derive(Clone, Debug)]
pub struct Trajectory {
    pub object_name: String,
    /// (T, dof) absolute joint positions.
    pub robot_qpos: Vec<Vec<f64>>,
    /// (T, K, 3) world positions of the tracked bodies (Adroit: palm + 5 fingertips).
    pub robot_jpos: Vec<Vec<Vector3<f64>>>,
    /// (T, 3) object body origin, world frame, table top at z = 0.
    pub object_translation: Vec<Vector3<f64>>,
    /// (T,) object orientation (stored wxyz).
    pub object_orientation: Vec<UnitQuaternion<f64>>,
    /// Last frame before the replayed hand first touches the object.
    pub pregrasp_step: usize,
    /// Where it was read from (for messages).
    pub source: PathBuf,
}

fn numeric<'a>(path: &Path, arrays: &'a BTreeMap<String, NpyArray>, key: &str) -> Result<(&'a [usize], &'a [f64])> {
    match arrays.get(key) {
        Some(NpyArray::Numeric { shape, data, .. }) => {
            if let Some(i) = data.iter().position(|x| !x.is_finite()) {
                return Err(VividexError::format(path, format!("key '{key}' has a non-finite value at flat index {i}")));
            }
            Ok((shape, data))
        }
        Some(NpyArray::Str(_)) => Err(VividexError::format(path, format!("key '{key}' must be numeric, got a string"))),
        None => Err(VividexError::format(
            path,
            format!("missing key '{key}' (found: {})", arrays.keys().cloned().collect::<Vec<_>>().join(", ")),
        )),
    }
}

fn shape_err(path: &Path, key: &str, want: &str, got: &[usize]) -> VividexError {
    VividexError::format(path, format!("key '{key}' must have shape {want}, got {got:?}"))
}

impl Trajectory {
    /// Loads and validates an npz trajectory.
    pub fn load(path: &Path) -> Result<Self> {
        if !path.exists() {
            return Err(VividexError::io(path, "trajectory file does not exist".into()));
        }
        let arrays = read_npz(path)?;
        let (qs, q) = numeric(path, &arrays, "robot_qpos")?;
        if qs.len() != 2 || qs[0] < 2 {
            return Err(shape_err(path, "robot_qpos", "(T, dof) with T >= 2", qs));
        }
        let (t, dof) = (qs[0], qs[1]);
        let (js, j) = numeric(path, &arrays, "robot_jpos")?;
        if js.len() != 3 || js[0] != t || js[2] != 3 {
            return Err(shape_err(path, "robot_jpos", &format!("({t}, K, 3)"), js));
        }
        let k = js[1];
        let (ts, tr) = numeric(path, &arrays, "object_translation")?;
        if ts != [t, 3] {
            return Err(shape_err(path, "object_translation", &format!("({t}, 3)"), ts));
        }
        let (os, or) = numeric(path, &arrays, "object_orientation")?;
        if os != [t, 4] {
            return Err(shape_err(path, "object_orientation", &format!("({t}, 4)"), os));
        }
        let mut quats = Vec::with_capacity(t);
        for i in 0..t {
            let w = [or[4 * i], or[4 * i + 1], or[4 * i + 2], or[4 * i + 3]];
            let n = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            if (n - 1.0).abs() > 1e-3 {
                return Err(VividexError::format(
                    path,
                    format!("key 'object_orientation': frame {i} has quaternion norm {n:.6} (expected 1, wxyz)"),
                ));
            }
            quats.push(quat_wxyz(w));
        }
        let (_, p) = numeric(path, &arrays, "pregrasp_step")?;
        let pregrasp = p.first().copied().unwrap_or(-1.0);
        if pregrasp < 0.0 || pregrasp as usize >= t - 1 {
            return Err(VividexError::format(
                path,
                format!("key 'pregrasp_step' = {pregrasp} must lie in [0, {}]", t - 2),
            ));
        }
        if let Ok((_, l)) = numeric(path, &arrays, "length") {
            if l.first().map(|&x| x as usize) != Some(t) {
                return Err(VividexError::format(path, format!("key 'length' = {:?} but robot_qpos has {t} frames", l)));
            }
        }
        let object_name = match arrays.get("object_name") {
            Some(NpyArray::Str(s)) => s.clone(),
            _ => return Err(VividexError::format(path, "missing key 'object_name' (a string)".into())),
        };
        Ok(Trajectory {
            object_name,
            robot_qpos: (0..t).map(|i| q[i * dof..(i + 1) * dof].to_vec()).collect(),
            robot_jpos: (0..t)
                .map(|i| (0..k).map(|kk| Vector3::new(j[(i * k + kk) * 3], j[(i * k + kk) * 3 + 1], j[(i * k + kk) * 3 + 2])).collect())
                .collect(),
            object_translation: (0..t).map(|i| Vector3::new(tr[3 * i], tr[3 * i + 1], tr[3 * i + 2])).collect(),
            object_orientation: quats,
            pregrasp_step: pregrasp as usize,
            source: path.to_path_buf(),
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.robot_qpos.len()
    }

    /// Whether the trajectory has no frame.
    pub fn is_empty(&self) -> bool {
        self.robot_qpos.is_empty()
    }

    /// Writes the trajectory in the same npz format.
    pub fn save(&self, path: &Path) -> Result<()> {
        let t = self.len();
        let dof = self.robot_qpos.first().map(Vec::len).unwrap_or(0);
        let k = self.robot_jpos.first().map(Vec::len).unwrap_or(0);
        let mut a = BTreeMap::new();
        let num = |dtype: &str, shape: Vec<usize>, data: Vec<f64>| NpyArray::Numeric { dtype: dtype.into(), shape, data };
        a.insert("object_name".into(), NpyArray::Str(self.object_name.clone()));
        a.insert("SIM_SUBSTEPS".into(), num("<i8", vec![], vec![10.0]));
        a.insert("DATA_SUBSTEPS".into(), num("<i8", vec![], vec![1.0]));
        a.insert("length".into(), num("<i8", vec![], vec![t as f64]));
        a.insert("pregrasp_step".into(), num("<i8", vec![], vec![self.pregrasp_step as f64]));
        a.insert("robot_qpos".into(), num("<f4", vec![t, dof], self.robot_qpos.iter().flatten().copied().collect()));
        a.insert(
            "robot_jpos".into(),
            num("<f8", vec![t, k, 3], self.robot_jpos.iter().flatten().flat_map(|p| [p.x, p.y, p.z]).collect()),
        );
        a.insert(
            "object_translation".into(),
            num("<f8", vec![t, 3], self.object_translation.iter().flat_map(|p| [p.x, p.y, p.z]).collect()),
        );
        a.insert(
            "object_orientation".into(),
            num("<f8", vec![t, 4], self.object_orientation.iter().flat_map(|q| [q.w, q.i, q.j, q.k]).collect()),
        );
        write_npz(path, &a)
    }
}

/// A trajectory split and canonicalised: the object starts the manipulation at xy = (0, 0).
#[derive(Clone, Debug)]
pub struct Reference {
    pub object_name: String,
    /// Pre-grasp part, frames `0..=pregrasp_step`.
    pub pre_qpos: Vec<Vec<f64>>,
    pub pre_jpos: Vec<Vec<Vector3<f64>>>,
    /// Manipulation part, frames `pregrasp_step..`.
    pub qpos: Vec<Vec<f64>>,
    pub jpos: Vec<Vec<Vector3<f64>>>,
    pub object_pos: Vec<Vector3<f64>>,
    pub object_quat: Vec<UnitQuaternion<f64>>,
    /// First pre-grasp frame whose ARTz (qpos[2]) is positive (rewards.py: start of the window).
    pub start_step: usize,
    pub source: PathBuf,
}

impl Reference {
    /// Splits at `pregrasp_step` and subtracts the first manipulation-frame object xy from every
    /// object and hand position. The Adroit root joints move with it: upstream uses ARTx = world -x
    /// and ARTz = world +y (`qpos[0] += x0`, `qpos[2] -= y0`); with `root` given the shift is mapped
    /// through the forearm's exact frame instead (its MJCF euler `-1.57 0 3.14` is 1.6 mrad off
    /// those axes, which leaves the upstream hand keypoints up to 0.2 mm off the shifted joints).
    pub fn from_trajectory(t: &Trajectory, root: Option<&RootFrame>) -> Self {
        let p = t.pregrasp_step;
        let x0 = t.object_translation[p].x;
        let y0 = t.object_translation[p].y;
        let shift = Vector3::new(x0, y0, 0.0);
        let canon_q = |q: &Vec<f64>| {
            let mut q = q.clone();
            match root {
                Some(r) if q.len() >= 6 => r.translate(&mut q, &(-shift)),
                _ if q.len() >= 3 => {
                    q[0] += x0;
                    q[2] -= y0;
                }
                _ => {}
            }
            q
        };
        let canon_j = |j: &Vec<Vector3<f64>>| j.iter().map(|x| x - shift).collect::<Vec<_>>();
        let pre_qpos: Vec<Vec<f64>> = t.robot_qpos[..=p].iter().map(canon_q).collect();
        let start_step = pre_qpos.iter().position(|q| q.len() > 2 && q[2] > 0.0).unwrap_or(0).min(p);
        Reference {
            object_name: t.object_name.clone(),
            pre_jpos: t.robot_jpos[..=p].iter().map(canon_j).collect(),
            pre_qpos,
            qpos: t.robot_qpos[p..].iter().map(canon_q).collect(),
            jpos: t.robot_jpos[p..].iter().map(canon_j).collect(),
            object_pos: t.object_translation[p..].iter().map(|x| x - shift).collect(),
            object_quat: t.object_orientation[p..].to_vec(),
            start_step,
            source: t.source.clone(),
        }
    }

    /// Slows the pre-grasp window (frames `start_step..=pregrasp_step`, n of them) by the factor
    /// `k >= 1`: its joint targets and hand points are resampled by linear interpolation over the
    /// frame index to `round((n - 1) k) + 1` frames, with the first and the last (the grasp) kept;
    /// the frames before the window and the manipulation part are unchanged. Returns the number
    /// of steps added (the task's horizon grows by as many). Ours: the human's approach moves the
    /// palm 5-6 cm per 50 ms step on some Protocol #2 references, faster than the arm follows, and
    /// the lagging hand knocks the object (docs/allegro.md, "Session 14").
    pub fn slow_approach(&mut self, k: f64) -> usize {
        let s = self.start_step;
        let n = self.pre_qpos.len() - 1 - s;
        let m = ((n as f64) * k).round() as usize;
        if n == 0 || m <= n {
            return 0;
        }
        let lerp_q = |a: &[f64], b: &[f64], f: f64| a.iter().zip(b).map(|(x, y)| x + (y - x) * f).collect::<Vec<_>>();
        let lerp_j = |a: &[Vector3<f64>], b: &[Vector3<f64>], f: f64| a.iter().zip(b).map(|(x, y)| x + (y - x) * f).collect::<Vec<_>>();
        let (mut q, mut j) = (Vec::with_capacity(m + 1), Vec::with_capacity(m + 1));
        for i in 0..=m {
            let u = i as f64 * n as f64 / m as f64;
            let a = (u.floor() as usize).min(n - 1);
            let f = u - a as f64;
            q.push(lerp_q(&self.pre_qpos[s + a], &self.pre_qpos[s + a + 1], f));
            j.push(lerp_j(&self.pre_jpos[s + a], &self.pre_jpos[s + a + 1], f));
        }
        self.pre_qpos.truncate(s);
        self.pre_qpos.extend(q);
        self.pre_jpos.truncate(s);
        self.pre_jpos.extend(j);
        m - n
    }

    /// Number of pre-grasp reward steps: `pregrasp_step - start_step + 1`.
    pub fn pregrasp_steps(&self) -> usize {
        self.pre_qpos.len() - self.start_step
    }

    /// Manipulation length.
    pub fn manipulation_len(&self) -> usize {
        self.qpos.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(pre: usize, start: usize) -> Reference {
        Reference {
            object_name: "o".into(),
            pre_qpos: (0..pre).map(|i| vec![i as f64, 2.0 * i as f64]).collect(),
            pre_jpos: (0..pre).map(|i| vec![Vector3::new(0.0, 0.0, i as f64)]).collect(),
            qpos: vec![vec![9.0, 9.0]],
            jpos: vec![vec![Vector3::zeros()]],
            object_pos: vec![Vector3::zeros()],
            object_quat: vec![UnitQuaternion::identity()],
            start_step: start,
            source: PathBuf::new(),
        }
    }

    #[test]
    fn slow_approach_resamples_only_the_window_and_keeps_its_ends() {
        // 10 pre-grasp frames, window = the last 7 (frames 3..=9, 6 intervals), slowed 2x -> 13 frames.
        let mut r = reference(10, 3);
        assert_eq!(r.slow_approach(2.0), 6);
        assert_eq!(r.start_step, 3);
        assert_eq!(r.pregrasp_steps(), 13);
        assert_eq!(r.pre_qpos.len(), 3 + 13);
        assert_eq!(r.pre_qpos[..4], (0..4).map(|i| vec![i as f64, 2.0 * i as f64]).collect::<Vec<_>>()[..]);
        assert_eq!(r.pre_qpos.last().unwrap(), &vec![9.0, 18.0]);
        assert_eq!(r.pre_jpos.last().unwrap()[0].z, 9.0);
        // Half a frame per step: every step moves half as far as the human's.
        for w in r.pre_qpos[3..].windows(2) {
            assert!((w[1][0] - w[0][0] - 0.5).abs() < 1e-12);
            assert!((w[1][1] - w[0][1] - 1.0).abs() < 1e-12);
        }
        assert_eq!(r.qpos, vec![vec![9.0, 9.0]]);
        // k = 1 and a one-frame window leave the reference as it was.
        let mut r = reference(10, 3);
        assert_eq!(r.slow_approach(1.0), 0);
        assert_eq!(r.pre_qpos.len(), 10);
        let mut r = reference(10, 9);
        assert_eq!(r.slow_approach(3.0), 0);
        assert_eq!(r.pre_qpos.len(), 10);
    }
}
