//! The per-frame optimiser of the paper's Eq. 1:
//!
//! ```text
//! q_t = argmin_q  sum_j || x_j(q) - psi_j,t ||^2  +  alpha || q - q_{t-1} ||^2,   lo <= q <= hi,
//! ```
//!
//! with `x_j` the world positions of the chosen robot bodies (forward kinematics), `psi_j,t` the
//! targets, `q_{-1}` = the mean of the joint limits, and each frame warm-started from the previous
//! solution. The solver is a projected Levenberg-Marquardt (Gauss-Newton with Marquardt damping):
//! analytic Jacobians ([`crate::model::jacobian`]), variables at a bound whose gradient pushes out
//! are frozen for the step (active set), the step is projected onto the box and accepted only if it
//! lowers the cost. Joint couplings (`q_follower = coeff q_leader`, the Adroit `T_*J1c` tendons,
//! which the simulator enforces too) are respected exactly by optimising the leaders only; a
//! follower's limits become limits on its leader.

use crate::error::{Result, VividexError};
use crate::model::jacobian::{ancestor_joints, joint_frames, point_jacobian};
use crate::model::robot::Robot;
use rapier3d::na::{DMatrix, DVector, Vector3};

/// Weight of the temporal term of Eq. 1 (ViViDex paper, Sec. III-A: alpha = 4e-3).
pub const ALPHA: f64 = 4e-3;
/// Iteration cap of the first frame (cold start from the mean of the limits).
pub const FIRST_FRAME_ITERS: usize = 300;
/// Iteration cap of later frames (warm start).
pub const FRAME_ITERS: usize = 60;
/// Stop when no variable moves more than this (rad or m) in an accepted step.
const STEP_TOL: f64 = 1e-9;
/// Stop when an accepted step lowers the cost by less than this fraction.
const COST_TOL: f64 = 1e-12;

/// Solver settings.
#[derive(Clone, Debug)]
pub struct RetargetConfig {
    /// Temporal weight `alpha` of Eq. 1.
    pub alpha: f64,
    pub first_frame_iters: usize,
    pub frame_iters: usize,
}

impl Default for RetargetConfig {
    fn default() -> Self {
        Self { alpha: ALPHA, first_frame_iters: FIRST_FRAME_ITERS, frame_iters: FRAME_ITERS }
    }
}

/// Result of a sequence.
#[derive(Clone, Debug)]
pub struct RetargetOutput {
    /// (T, dof) joint positions (qpos order), within the limits, couplings exact.
    pub qpos: Vec<Vec<f64>>,
    /// (T,) mean over the K keypoints of || x_j(q_t) - psi_j,t || (m).
    pub keypoint_error: Vec<f64>,
    /// (T,) accepted LM iterations per frame.
    pub iterations: Vec<usize>,
}

/// Joints held at given values by [`Retargeter::solve_joints`].
struct Keep<'q> {
    q: &'q [f64],
    /// Per qpos index: held at `q`.
    kept: &'q [bool],
}

/// A retargeting problem for one robot and one list of bodies.
pub struct Retargeter<'a> {
    robot: &'a Robot,
    config: RetargetConfig,
    /// Body index of each keypoint.
    bodies: Vec<usize>,
    /// Joints moving each keypoint body.
    body_joints: Vec<Vec<usize>>,
    /// Per qpos index: (variable, coefficient) with q[i] = coeff * z[var].
    var_of: Vec<(usize, f64)>,
    /// Box of each variable.
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Number of variables.
    n: usize,
}

impl<'a> Retargeter<'a> {
    /// Sets up the problem for the bodies `links` of `robot`.
    pub fn new(robot: &'a Robot, links: &[String], config: RetargetConfig) -> Result<Self> {
        if links.is_empty() {
            return Err(VividexError::Value("link_names must name at least one robot body".into()));
        }
        if !(config.alpha >= 0.0 && config.alpha.is_finite()) {
            return Err(VividexError::Value(format!("alpha must be finite and >= 0, got {}", config.alpha)));
        }
        let mut bodies = Vec::with_capacity(links.len());
        for l in links {
            let b = robot.body_index(l).ok_or_else(|| VividexError::UnknownName {
                kind: format!("body of robot '{}'", robot.name),
                name: l.clone(),
                known: robot.bodies.iter().map(|b| b.name.as_str()).collect::<Vec<_>>().join(", "),
            })?;
            bodies.push(b);
        }
        let anc = ancestor_joints(robot);
        let body_joints = bodies.iter().map(|&b| anc[b].clone()).collect();
        let dof = robot.dof();
        // Resolve couplings (chains allowed) to their root leader.
        let mut leader: Vec<(usize, f64)> = (0..dof).map(|i| (i, 1.0)).collect();
        for _ in 0..dof {
            let mut changed = false;
            for c in &robot.couplings {
                let (l, k) = leader[c.leader];
                let want = (l, k * c.coeff);
                if leader[c.follower] != want {
                    leader[c.follower] = want;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let mut var_index = vec![usize::MAX; dof];
        let mut n = 0;
        for i in 0..dof {
            if leader[i].0 == i {
                var_index[i] = n;
                n += 1;
            }
        }
        let var_of: Vec<(usize, f64)> = leader.iter().map(|&(l, k)| (var_index[l], k)).collect();
        let limits = robot.joint_limits();
        let mut lo = vec![f64::NEG_INFINITY; n];
        let mut hi = vec![f64::INFINITY; n];
        for (i, &(v, k)) in var_of.iter().enumerate() {
            let (a, b) = limits[i];
            if k == 0.0 {
                continue;
            }
            let (a, b) = if k > 0.0 { (a / k, b / k) } else { (b / k, a / k) };
            lo[v] = lo[v].max(a);
            hi[v] = hi[v].min(b);
        }
        if let Some(v) = (0..n).find(|&v| lo[v] > hi[v]) {
            return Err(VividexError::Value(format!(
                "robot '{}': coupled joint limits leave no feasible value for variable {v}",
                robot.name
            )));
        }
        Ok(Self { robot, config, bodies, body_joints, var_of, lo, hi, n })
    }

    /// Number of keypoints K.
    pub fn keypoints(&self) -> usize {
        self.bodies.len()
    }

    /// The joint positions of variables `z`.
    fn q_of(&self, z: &[f64]) -> Vec<f64> {
        self.var_of.iter().map(|&(v, k)| k * z[v]).collect()
    }

    /// Variables (projected into the box) closest to joint positions `q` (leaders' values).
    fn z_of(&self, q: &[f64]) -> Vec<f64> {
        let mut z = vec![0.0; self.n];
        let mut set = vec![false; self.n];
        for (i, &(v, k)) in self.var_of.iter().enumerate() {
            if k == 1.0 && !set[v] {
                z[v] = q[i];
                set[v] = true;
            }
        }
        for (v, zv) in z.iter_mut().enumerate() {
            *zv = clamp_finite(*zv, self.lo[v], self.hi[v]);
        }
        z
    }

    /// q_0 of Eq. 1: the mean of the joint limits (0 for unlimited joints), couplings applied.
    pub fn initial_qpos(&self) -> Vec<f64> {
        let mid: Vec<f64> = self
            .robot
            .joint_limits()
            .iter()
            .map(|&(a, b)| if a.is_finite() && b.is_finite() { 0.5 * (a + b) } else { 0.0 })
            .collect();
        self.q_of(&self.z_of(&mid))
    }

    /// The joint positions of variables `z`, the joints `keep` keeps taken from it.
    fn q_kept(&self, z: &[f64], keep: Option<&Keep>) -> Vec<f64> {
        let mut q = self.q_of(z);
        if let Some(k) = keep {
            for (i, qi) in q.iter_mut().enumerate() {
                if k.kept[i] {
                    *qi = k.q[i];
                }
            }
        }
        q
    }

    /// The Eq. 1 cost of variables `z` for one frame.
    fn cost(&self, z: &[f64], targets: &[Vector3<f64>], q_prev: &[f64], keep: Option<&Keep>) -> f64 {
        let q = self.q_kept(z, keep);
        let poses = self.robot.forward_kinematics(&q);
        let fit: f64 = self.bodies.iter().zip(targets).map(|(&b, t)| (poses[b].translation.vector - t).norm_squared()).sum();
        let reg: f64 = q.iter().zip(q_prev).map(|(a, b)| (a - b) * (a - b)).sum();
        fit + self.config.alpha * reg
    }

    /// Re-solves one frame for the joints `free` (qpos indices of uncoupled joints) only, within
    /// their limits: the other joints keep their values in `q` exactly (even where they break a
    /// coupling or a limit), and the free ones start from them (clipped into the limits).
    /// `q_prev` anchors the temporal term. Returns the joint positions and the mean keypoint
    /// error (m).
    pub fn solve_joints(&self, q: &[f64], free: &[usize], targets: &[Vector3<f64>], q_prev: &[f64], max_iters: usize) -> (Vec<f64>, f64) {
        let mut z = self.z_of(q);
        let mut kept = vec![true; q.len()];
        let (mut lo, mut hi) = (z.clone(), z.clone());
        for &i in free {
            let v = self.var_of[i].0;
            kept[i] = false;
            lo[v] = self.lo[v];
            hi[v] = self.hi[v];
        }
        let keep = Keep { q, kept: &kept };
        self.solve_frame(&mut z, targets, q_prev, max_iters, &lo, &hi, Some(&keep));
        let q = self.q_kept(&z, Some(&keep));
        let poses = self.robot.forward_kinematics(&q);
        let err = self.bodies.iter().zip(targets).map(|(&b, p)| (poses[b].translation.vector - p).norm()).sum::<f64>() / self.bodies.len() as f64;
        (q, err)
    }

    /// Solves one frame from the warm start `z` within the box `lo..=hi`; returns accepted iterations.
    /// `keep`: joints held at given values whatever `z` (their variables must be fixed by the box).
    #[allow(clippy::too_many_arguments)]
    fn solve_frame(&self, z: &mut Vec<f64>, targets: &[Vector3<f64>], q_prev: &[f64], max_iters: usize, lo: &[f64], hi: &[f64], keep: Option<&Keep>) -> usize {
        let dof = self.robot.dof();
        let (n, k) = (self.n, self.bodies.len());
        let alpha = self.config.alpha;
        let mut jrow = vec![0.0; 3 * dof];
        let mut jz = DMatrix::<f64>::zeros(3 * k, n);
        let mut r = DVector::<f64>::zeros(3 * k);
        let mut reg_diag = vec![0.0; n];
        for &(v, c) in &self.var_of {
            reg_diag[v] += alpha * c * c;
        }
        let mut cost = self.cost(z, targets, q_prev, keep);
        let mut mu = 1e-4;
        let mut accepted = 0;
        for _ in 0..max_iters {
            let q = self.q_kept(z, keep);
            let frames = joint_frames(self.robot, &q);
            jz.fill(0.0);
            for (j, (&b, t)) in self.bodies.iter().zip(targets).enumerate() {
                let x = frames.poses[b].translation.vector;
                let e = x - t;
                r[3 * j] = e.x;
                r[3 * j + 1] = e.y;
                r[3 * j + 2] = e.z;
                point_jacobian(self.robot, &frames, &self.body_joints[j], &x, &mut jrow);
                for &i in &self.body_joints[j] {
                    let (v, c) = self.var_of[i];
                    for row in 0..3 {
                        jz[(3 * j + row, v)] += c * jrow[row * dof + i];
                    }
                }
            }
            let mut g = jz.transpose() * &r;
            for (i, &(v, c)) in self.var_of.iter().enumerate() {
                g[v] += alpha * c * (q[i] - q_prev[i]);
            }
            let mut h = jz.transpose() * &jz;
            for v in 0..n {
                h[(v, v)] += reg_diag[v];
            }
            // Active set: variables on a bound whose descent direction leaves the box.
            let free: Vec<usize> = (0..n)
                .filter(|&v| !((z[v] <= lo[v] && g[v] > 0.0) || (z[v] >= hi[v] && g[v] < 0.0) || lo[v] == hi[v]))
                .collect();
            if free.is_empty() {
                break;
            }
            let m = free.len();
            let mut improved = false;
            let mut converged = false;
            while mu < 1e10 {
                let mut a = DMatrix::<f64>::zeros(m, m);
                let mut b = DVector::<f64>::zeros(m);
                for (ia, &va) in free.iter().enumerate() {
                    for (ib, &vb) in free.iter().enumerate() {
                        a[(ia, ib)] = h[(va, vb)];
                    }
                    a[(ia, ia)] += mu * h[(va, va)] + 1e-12;
                    b[ia] = -g[va];
                }
                let Some(step) = a.cholesky().map(|c| c.solve(&b)) else {
                    mu *= 4.0;
                    continue;
                };
                let mut zn = z.clone();
                let mut moved: f64 = 0.0;
                for (ia, &v) in free.iter().enumerate() {
                    let nv = clamp_finite(z[v] + step[ia], lo[v], hi[v]);
                    moved = moved.max((nv - z[v]).abs());
                    zn[v] = nv;
                }
                if moved < STEP_TOL {
                    converged = true;
                    break;
                }
                let cn = self.cost(&zn, targets, q_prev, keep);
                if cn < cost {
                    let gain = cost - cn;
                    *z = zn;
                    cost = cn;
                    mu = (mu / 3.0).max(1e-9);
                    improved = true;
                    accepted += 1;
                    if gain < COST_TOL * (1.0 + cost) {
                        converged = true;
                    }
                    break;
                }
                mu *= 4.0;
            }
            if converged || !improved {
                break;
            }
        }
        accepted
    }

    /// Retargets a sequence of targets (T frames of K world positions, K = number of links).
    /// `q_init` (dof,) replaces q_0 (the mean of the limits) as the first frame's warm start and
    /// temporal anchor.
    pub fn retarget(&self, targets: &[Vec<Vector3<f64>>], q_init: Option<&[f64]>) -> Result<RetargetOutput> {
        let k = self.bodies.len();
        let dof = self.robot.dof();
        if targets.is_empty() {
            return Err(VividexError::Value("targets must have at least one frame (shape (T, K, 3) with T >= 1)".into()));
        }
        for (t, f) in targets.iter().enumerate() {
            if f.len() != k {
                return Err(VividexError::Value(format!(
                    "targets frame {t} has {} keypoints, expected K = {k} (one per link name)",
                    f.len()
                )));
            }
            if let Some(j) = f.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
                return Err(VividexError::Value(format!("targets[{t}, {j}] is not finite ({:?})", f[j].as_slice())));
            }
        }
        let q0 = match q_init {
            Some(q) => {
                if q.len() != dof {
                    return Err(VividexError::Value(format!("q_init must have shape ({dof},), got ({},)", q.len())));
                }
                if let Some(i) = q.iter().position(|x| !x.is_finite()) {
                    return Err(VividexError::Value(format!("q_init[{i}] is not finite ({})", q[i])));
                }
                q.to_vec()
            }
            None => self.initial_qpos(),
        };
        let mut z = self.z_of(&q0);
        let mut q_prev = q0;
        let mut out = RetargetOutput { qpos: vec![], keypoint_error: vec![], iterations: vec![] };
        for (t, f) in targets.iter().enumerate() {
            let iters = if t == 0 { self.config.first_frame_iters } else { self.config.frame_iters };
            let it = self.solve_frame(&mut z, f, &q_prev, iters, &self.lo, &self.hi, None);
            let q = self.q_of(&z);
            let poses = self.robot.forward_kinematics(&q);
            let err = self.bodies.iter().zip(f).map(|(&b, p)| (poses[b].translation.vector - p).norm()).sum::<f64>() / k as f64;
            out.keypoint_error.push(err);
            out.iterations.push(it);
            q_prev = q.clone();
            out.qpos.push(q);
        }
        Ok(out)
    }
}

fn clamp_finite(x: f64, lo: f64, hi: f64) -> f64 {
    x.max(lo).min(hi)
}
