//! Point-cloud observations (spec section 5): depth views of the object and the hand from
//! several cameras, unprojected and fused in the world frame, cropped, sampled to a fixed number
//! of points, and expressed in the frames the visual policy uses.
//!
//! Pipeline of [`PointCloudObserver::observe`]:
//! 1. Rasterise the object and hand meshes ([`super::geometry`]) into each camera's depth buffer.
//!    The table is not drawn: every point it could hide lies below z = 0 and is cropped anyway
//!    (a straight ray from a camera above the table to a point above the table never passes
//!    below z = 0), and its own points are cropped upstream. The goal marker is never drawn.
//! 2. Optional Gaussian depth noise (seeded), unprojection of every covered pixel to the world.
//! 3. Crop: keep z > 0.0012 m (upstream's table crop) inside an optional world box.
//! 4. Sample `num_points`: uniformly at random without replacement (upstream) or by farthest-point
//!    sampling (DP3). Padding rule (upstream): when fewer points are visible, all of them are
//!    kept and the rest are (1, 1, 1) m in the world frame, placed last.
//! 5. Features per point: [`FrameFeatures`].
//!
//! Determinism: the observer's generator is seeded with the episode seed (mixed with a constant
//! so that it is independent of the task's augmentation stream) and drawn in a fixed order.

use super::camera::{sapien_cameras, upstream_cameras, Camera, SAPIEN_CROP_BOX};
use super::geometry::{HandGeometry, Label, SceneGeometry};
use super::raster::{Frame, Rasterizer, NO_TRIANGLE};
use crate::error::{Result, VividexError};
use crate::model::{adroit, ur5_allegro};
use crate::model::robot::Robot;
use crate::sim::Scene;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use rand_chacha::ChaCha8Rng;
use rapier3d::na::{Isometry3, Point3, Vector3};
use std::sync::Arc;

/// Upstream table crop ([MJ], spec section 5): keep points with z > 0.0012 m.
pub const UPSTREAM_CROP_Z: f64 = 0.0012;
/// Upstream number of points ([MJ] BC policy, spec section 5); DP3 uses 512.
pub const UPSTREAM_NUM_POINTS: usize = 2048;
/// Padding point (world frame, m) when fewer points are visible (upstream).
pub const PAD_POINT: [f32; 3] = [1.0, 1.0, 1.0];
/// Mixed into the episode seed for the observer's generator.
const SEED_SALT: u64 = 0x5EED_C10D_0000_0001;

/// How `num_points` are chosen from the fused cloud.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sampling {
    /// Uniformly at random without replacement (upstream [MJ]).
    Uniform,
    /// Farthest-point sampling from a random first point (DP3 [SP]).
    Farthest,
}

impl Sampling {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "uniform" => Ok(Self::Uniform),
            "fps" | "farthest" => Ok(Self::Farthest),
            other => Err(VividexError::unknown("point sampling", other, &["uniform", "fps"])),
        }
    }
}

/// Per-point channels (spec section 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameFeatures {
    /// `p` in the world frame (3).
    World,
    /// `[p, p - goal]` (6).
    Target,
    /// `[p, R_k^T (p - t_k)]` for the palm and the fingertip frames: Adroit the five
    /// `*distal_point` bodies (21), Allegro the four `link_*_tip` bodies (18).
    Hand,
    /// `[p, p - goal, R_k^T (p - t_k) per hand frame]` (Adroit 24, Allegro 21).
    All,
}

impl FrameFeatures {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "world" => Ok(Self::World),
            "target" => Ok(Self::Target),
            "hand" => Ok(Self::Hand),
            "all" => Ok(Self::All),
            other => Err(VividexError::unknown("point-cloud frame", other, &["world", "target", "hand", "all"])),
        }
    }

    /// Channels per point with `hand_frames` hand frames (Adroit 6: palm + 5 tips; Allegro 5).
    pub fn channels(self, hand_frames: usize) -> usize {
        match self {
            Self::World => 3,
            Self::Target => 6,
            Self::Hand => 3 + 3 * hand_frames,
            Self::All => 6 + 3 * hand_frames,
        }
    }
}

/// Point-cloud settings. Defaults: upstream (three 256 x 256 cameras, 2048 uniform points,
/// world frame, no noise, z > 0.0012 m).
#[derive(Clone, Debug)]
pub struct PointCloudConfig {
    pub cameras: Vec<Camera>,
    pub num_points: usize,
    pub sampling: Sampling,
    pub features: FrameFeatures,
    /// Standard deviation of additive Gaussian noise on each pixel's depth (m).
    pub depth_noise_std: f64,
    /// Points with z <= crop_z_min (m) are dropped.
    pub crop_z_min: f64,
    /// Optional world box (min, max) that points must lie in.
    pub crop_box: Option<([f64; 3], [f64; 3])>,
    pub hand: HandGeometry,
    /// Grid cell (m) of a vertex clustering applied to the hand meshes before the decimation
    /// (0: none, the default since the decimation below is both coarser and more accurate).
    pub hand_mesh_cell: f64,
    /// Surface deviation (m) within which the object's visual mesh and the hand meshes are
    /// decimated for the depth cameras ([`TriMesh::decimated`](super::mesh::TriMesh::decimated);
    /// 0: exact). Default 0.5 mm, a seventh of a pixel's footprint 1.1 m away.
    pub mesh_error: f64,
    /// Render the cameras in parallel (rayon). Off by default: a vector env already steps its
    /// envs in parallel, and on a loaded machine the extra threads only wait for cores.
    pub parallel_cameras: bool,
}

/// Default hand mesh simplification of the depth cameras (m).
pub const HAND_MESH_CELL: f64 = 0.0;
/// Default decimation tolerance of the depth cameras' meshes (m).
pub const MESH_ERROR: f64 = 0.0005;

impl Default for PointCloudConfig {
    fn default() -> Self {
        Self {
            cameras: upstream_cameras(),
            num_points: UPSTREAM_NUM_POINTS,
            sampling: Sampling::Uniform,
            features: FrameFeatures::World,
            depth_noise_std: 0.0,
            crop_z_min: UPSTREAM_CROP_Z,
            crop_box: None,
            hand: HandGeometry::Visual,
            hand_mesh_cell: HAND_MESH_CELL,
            mesh_error: MESH_ERROR,
            parallel_cameras: false,
        }
    }
}

impl PointCloudConfig {
    /// The SAPIEN scene's defaults (UR5 + Allegro): its one camera ([`sapien_cameras`]: [SP]
    /// 640 x 360, fovy 42.5 deg, pose ours) and [SP]'s crop box x (0, 1.125), y (-0.5, 0.5),
    /// z (0.005, 1.0) (spec section 5); the rest as [`Default`].
    pub fn sapien() -> Self {
        Self { cameras: sapien_cameras(), crop_z_min: SAPIEN_CROP_BOX.0[2], crop_box: Some(SAPIEN_CROP_BOX), ..Self::default() }
    }

    pub fn validate(&self) -> Result<()> {
        if self.cameras.is_empty() {
            return Err(VividexError::Value("point cloud needs at least one camera".into()));
        }
        for c in &self.cameras {
            c.validate()?;
        }
        if self.num_points == 0 || self.num_points > 1 << 20 {
            return Err(VividexError::Value(format!("num_points must lie in [1, 1048576], got {}", self.num_points)));
        }
        if !(self.depth_noise_std >= 0.0 && self.depth_noise_std.is_finite()) {
            return Err(VividexError::Value(format!("depth_noise must be finite and >= 0, got {}", self.depth_noise_std)));
        }
        if !(self.hand_mesh_cell >= 0.0 && self.hand_mesh_cell <= 0.02) {
            return Err(VividexError::Value(format!("hand_mesh_cell must lie in [0, 0.02] m, got {}", self.hand_mesh_cell)));
        }
        if !(self.mesh_error >= 0.0 && self.mesh_error <= 0.01) {
            return Err(VividexError::Value(format!("mesh_error must lie in [0, 0.01] m, got {}", self.mesh_error)));
        }
        if !self.crop_z_min.is_finite() {
            return Err(VividexError::Value(format!("crop_z_min must be finite, got {}", self.crop_z_min)));
        }
        Ok(())
    }
}

/// Which scene entity a fused point came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointSource {
    Object,
    Hand,
}

/// Renders point clouds of one scene; owns its scratch buffers and its seeded generator.
#[derive(Clone, Debug)]
pub struct PointCloudObserver {
    pub config: PointCloudConfig,
    pub geometry: Arc<SceneGeometry>,
    frame_bodies: Vec<usize>,
    /// One rasteriser, frame and list of unprojected points per camera (the cameras may render
    /// in parallel, `parallel_cameras`; inside a vector env's pool the work stays on its threads).
    rasters: Vec<Rasterizer>,
    frames: Vec<Frame>,
    camera_points: Vec<(Vec<Point3<f32>>, Vec<PointSource>)>,
    rng: ChaCha8Rng,
    fused: Vec<Point3<f32>>,
    sources: Vec<PointSource>,
    chosen: Vec<usize>,
    valid: usize,
}

impl PointCloudObserver {
    /// An observer for `scene`'s geometry (build the geometry once and share it between copies
    /// of the same task with [`Self::with_geometry`]).
    pub fn new(config: PointCloudConfig, scene: &Scene, seed: u64) -> Result<Self> {
        let geometry = Arc::new(SceneGeometry::from_scene(scene, config.hand, config.hand_mesh_cell, config.mesh_error)?);
        Self::with_geometry(config, geometry, scene, seed)
    }

    pub fn with_geometry(config: PointCloudConfig, geometry: Arc<SceneGeometry>, scene: &Scene, seed: u64) -> Result<Self> {
        config.validate()?;
        let frame_bodies = hand_frame_bodies(&scene.robot)?;
        let frames = config.cameras.iter().map(|_| Frame::default()).collect();
        let rasters = config.cameras.iter().map(|_| Rasterizer::default()).collect();
        let camera_points = config.cameras.iter().map(|_| (vec![], vec![])).collect();
        Ok(PointCloudObserver {
            config,
            geometry,
            frame_bodies,
            rasters,
            camera_points,
            frames,
            rng: ChaCha8Rng::seed_from_u64(seed ^ SEED_SALT),
            fused: vec![],
            sources: vec![],
            chosen: vec![],
            valid: 0,
        })
    }

    /// Re-seeds the sampling and noise generator (call with the episode seed on reset).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ SEED_SALT);
    }

    /// Channels per point ([`FrameFeatures::channels`] with this robot's hand frames).
    pub fn channels(&self) -> usize {
        self.config.features.channels(self.frame_bodies.len())
    }

    /// Floats per observation: `num_points * channels`.
    pub fn observation_len(&self) -> usize {
        self.config.num_points * self.channels()
    }

    /// Number of real (not padded) points in the last observation.
    pub fn valid_points(&self) -> usize {
        self.valid
    }

    /// Renders every camera and fuses the cropped world points (before sampling), in camera
    /// order (in parallel with `parallel_cameras`); the result does not depend on the number of
    /// threads (depth noise uses one generator per camera, seeded from the observer's).
    pub fn fuse(&mut self, scene: &Scene) -> (&[Point3<f32>], &[PointSource]) {
        let poses = self.geometry.poses(scene);
        let noise = self.config.depth_noise_std as f32;
        let noise_seeds: Vec<u64> = self.config.cameras.iter().map(|_| if noise > 0.0 { self.rng.gen() } else { 0 }).collect();
        let z_min = self.config.crop_z_min as f32;
        let crop_box = self.config.crop_box.map(|(lo, hi)| (Point3::from(lo).cast::<f32>(), Point3::from(hi).cast::<f32>()));
        let geometry = &*self.geometry;
        let object_triangles = geometry.object_triangles();
        let cameras = &self.config.cameras;
        let render_camera = |ci: usize, frame: &mut Frame, raster: &mut Rasterizer, points: &mut Vec<Point3<f32>>, sources: &mut Vec<PointSource>| {
            let cam = &cameras[ci];
            points.clear();
            sources.clear();
            frame.clear(cam.width, cam.height);
            raster.draw(cam, geometry, &poses, |p| matches!(p.label, Label::Object | Label::Hand), frame);
            let Some((x0, x1, y0, y1)) = frame.dirty else { return };
            // p = origin + d * (dir0 + u du + v dv): `raster::unproject` and the camera pose
            // folded into one ray direction per pixel (a camera looks along its -z, +y up).
            let to_world: Isometry3<f32> = cam.pose.cast();
            let rot = to_world.rotation.to_rotation_matrix();
            let (ex, ey, ez) = (rot.matrix().column(0).into_owned(), rot.matrix().column(1).into_owned(), rot.matrix().column(2).into_owned());
            let inv_f = 1.0 / cam.focal_px() as f32;
            let (cx, cy) = cam.principal_point();
            let (cx, cy) = (cx as f32, cy as f32);
            let du = ex * inv_f;
            let dv = -ey * inv_f;
            let dir0 = -ez - du * cx - dv * cy;
            let origin = to_world.translation.vector;
            let mut rng = ChaCha8Rng::seed_from_u64(noise_seeds[ci]);
            for v in y0 as usize..=y1 as usize {
                let row_dir = dir0 + dv * v as f32;
                let row = v * cam.width;
                for u in x0 as usize..=x1 as usize {
                    let i = row + u;
                    let t = frame.triangle[i];
                    if t == NO_TRIANGLE {
                        continue;
                    }
                    let mut d = 1.0 / frame.inv_depth[i];
                    if noise > 0.0 {
                        d += noise * standard_normal(&mut rng);
                    }
                    let p = Point3::from(origin + (row_dir + du * u as f32) * d);
                    if p.z <= z_min {
                        continue;
                    }
                    if let Some((lo, hi)) = &crop_box {
                        if p.x < lo.x || p.y < lo.y || p.z < lo.z || p.x > hi.x || p.y > hi.y || p.z > hi.z {
                            continue;
                        }
                    }
                    points.push(p);
                    // Object parts come first in the geometry, then the hand's.
                    sources.push(if t < object_triangles { PointSource::Object } else { PointSource::Hand });
                }
            }
        };
        if self.config.parallel_cameras {
            self.frames
                .par_iter_mut()
                .zip(self.rasters.par_iter_mut())
                .zip(self.camera_points.par_iter_mut())
                .enumerate()
                .for_each(|(ci, ((frame, raster), (points, sources)))| render_camera(ci, frame, raster, points, sources));
        } else {
            for (ci, ((frame, raster), (points, sources))) in self.frames.iter_mut().zip(self.rasters.iter_mut()).zip(self.camera_points.iter_mut()).enumerate() {
                render_camera(ci, frame, raster, points, sources);
            }
        }
        self.fused.clear();
        self.sources.clear();
        for (points, sources) in &self.camera_points {
            self.fused.extend_from_slice(points);
            self.sources.extend_from_slice(sources);
        }
        (&self.fused, &self.sources)
    }

    /// Depth images (m along each camera's optical axis, 0 where nothing is seen) of the object
    /// and the hand, row-major `height x width` per camera.
    pub fn depth_images(&mut self, scene: &Scene) -> Vec<Vec<f32>> {
        let poses = self.geometry.poses(scene);
        let mut out = vec![];
        for (ci, cam) in self.config.cameras.iter().enumerate() {
            let frame = &mut self.frames[ci];
            frame.clear(cam.width, cam.height);
            self.rasters[ci].draw(cam, &self.geometry, &poses, |p| matches!(p.label, Label::Object | Label::Hand), frame);
            out.push(frame.inv_depth.iter().map(|&z| if z > 0.0 { 1.0 / z } else { 0.0 }).collect());
        }
        out
    }

    /// The meshes the depth cameras see (object and hand), in world coordinates:
    /// (part name, source, vertices, triangles). For peers and exporters.
    pub fn posed_meshes(&self, scene: &Scene) -> Vec<(String, PointSource, Vec<Point3<f32>>, Vec<[u32; 3]>)> {
        let poses = self.geometry.poses(scene);
        self.geometry
            .parts
            .iter()
            .zip(&poses)
            .filter(|(p, _)| matches!(p.label, Label::Object | Label::Hand))
            .map(|(p, pose)| {
                let src = if p.label == Label::Object { PointSource::Object } else { PointSource::Hand };
                (p.name.clone(), src, p.mesh.vertices.iter().map(|v| pose * v).collect(), p.mesh.triangles.clone())
            })
            .collect()
    }

    /// Sampled world points of the last [`Self::fuse`] (padded), in a fresh vector.
    fn sample(&mut self) -> Vec<Point3<f32>> {
        let n = self.config.num_points;
        let m = self.fused.len();
        self.chosen.clear();
        if m <= n {
            self.chosen.extend(0..m);
        } else {
            match self.config.sampling {
                Sampling::Uniform => {
                    // Partial Fisher-Yates over the indices.
                    let mut idx: Vec<usize> = (0..m).collect();
                    for k in 0..n {
                        let j = self.rng.gen_range(k..m);
                        idx.swap(k, j);
                    }
                    self.chosen.extend_from_slice(&idx[..n]);
                }
                Sampling::Farthest => {
                    let first = self.rng.gen_range(0..m);
                    farthest_point_sampling(&self.fused, n, first, &mut self.chosen);
                }
            }
        }
        self.valid = self.chosen.len();
        let mut pts: Vec<Point3<f32>> = self.chosen.iter().map(|&i| self.fused[i]).collect();
        pts.resize(n, Point3::from(PAD_POINT));
        pts
    }

    /// The sampled points of the last [`Self::observe`] came from these sources (padding excluded).
    pub fn sampled_sources(&self) -> Vec<PointSource> {
        self.chosen.iter().map(|&i| self.sources[i]).collect()
    }

    /// One observation: `num_points x channels` floats, row-major.
    pub fn observe(&mut self, scene: &Scene, goal: &Vector3<f64>) -> Vec<f32> {
        self.fuse(scene);
        let pts = self.sample();
        let frames: Vec<Isometry3<f32>> = self.frame_bodies.iter().map(|&b| scene.body_pose(b).inverse().cast()).collect();
        features(&pts, self.config.features, &goal.cast(), &frames)
    }
}

/// The hand frames of `robot`'s point-cloud features: the bodies of `robot_jpos`, palm first
/// (Adroit: palm + 5 `*distal_point`; UR5 + Allegro: palm + 4 `link_*_tip`).
pub fn hand_frame_bodies(robot: &Robot) -> Result<Vec<usize>> {
    let find = |names: &[&str]| names.iter().map(|n| robot.body_index(n)).collect::<Option<Vec<usize>>>();
    find(&adroit::JPOS_BODIES).or_else(|| find(&ur5_allegro::JPOS_BODIES)).ok_or_else(|| {
        VividexError::Value(format!(
            "robot {} has neither the Adroit hand frames ({}) nor the Allegro ones ({})",
            robot.name,
            adroit::JPOS_BODIES.join(", "),
            ur5_allegro::JPOS_BODIES.join(", ")
        ))
    })
}

/// Per-point channels for `pts` (world frame). `to_hand_frames` are the world-to-frame transforms
/// of the palm and the fingertip frames ([`hand_frame_bodies`]).
pub fn features(pts: &[Point3<f32>], kind: FrameFeatures, goal: &Vector3<f32>, to_hand_frames: &[Isometry3<f32>]) -> Vec<f32> {
    let c = kind.channels(to_hand_frames.len());
    let mut out = Vec::with_capacity(pts.len() * c);
    for p in pts {
        out.extend_from_slice(&[p.x, p.y, p.z]);
        if matches!(kind, FrameFeatures::Target | FrameFeatures::All) {
            let d = p.coords - goal;
            out.extend_from_slice(&[d.x, d.y, d.z]);
        }
        if matches!(kind, FrameFeatures::Hand | FrameFeatures::All) {
            for f in to_hand_frames {
                let q = f * p;
                out.extend_from_slice(&[q.x, q.y, q.z]);
            }
        }
    }
    out
}

/// Farthest-point sampling of `n` of `pts` starting at `first`; indices appended to `out`.
/// O(n m); the distance update runs over separate coordinate arrays so that it vectorises.
pub fn farthest_point_sampling(pts: &[Point3<f32>], n: usize, first: usize, out: &mut Vec<usize>) {
    let m = pts.len();
    let xs: Vec<f32> = pts.iter().map(|p| p.x).collect();
    let ys: Vec<f32> = pts.iter().map(|p| p.y).collect();
    let zs: Vec<f32> = pts.iter().map(|p| p.z).collect();
    let mut dist = vec![f32::INFINITY; m];
    let mut cur = first;
    for _ in 0..n.min(m) {
        out.push(cur);
        let (cx, cy, cz) = (xs[cur], ys[cur], zs[cur]);
        // Update and arg-max in blocks: the update vectorises, the per-block maxima are few.
        let mut best = 0;
        let mut best_d = -1.0f32;
        for (b, chunk) in dist.chunks_mut(64).enumerate() {
            let o = b * 64;
            let mut block_max = -1.0f32;
            for (k, d) in chunk.iter_mut().enumerate() {
                let j = o + k;
                let (dx, dy, dz) = (xs[j] - cx, ys[j] - cy, zs[j] - cz);
                *d = d.min(dx * dx + dy * dy + dz * dz);
                block_max = block_max.max(*d);
            }
            if block_max > best_d {
                best_d = block_max;
                best = o + chunk.iter().position(|&d| d == block_max).unwrap_or(0);
            }
        }
        cur = best;
    }
}

fn standard_normal(rng: &mut ChaCha8Rng) -> f32 {
    // Box-Muller (one of the pair).
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen();
    ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()) as f32
}

/// Which observations a task returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObsMode {
    /// The upstream state vector only.
    State,
    /// `agent_pos` (proprioception) and `point_cloud`.
    PointCloud,
    /// Both.
    StatePointCloud,
}

impl ObsMode {
    /// The user-facing names, in the order of the variants.
    pub const NAMES: [&'static str; 3] = ["state", "pointcloud", "state+pointcloud"];

    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "state" => Ok(Self::State),
            "pointcloud" => Ok(Self::PointCloud),
            "state+pointcloud" => Ok(Self::StatePointCloud),
            other => Err(VividexError::unknown("obs_mode", other, &Self::NAMES)),
        }
    }

    /// The name [`ObsMode::parse`] accepts for this mode.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    pub fn has_state(self) -> bool {
        !matches!(self, Self::PointCloud)
    }

    pub fn has_point_cloud(self) -> bool {
        !matches!(self, Self::State)
    }
}
