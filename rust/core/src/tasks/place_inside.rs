//! ViViDex-PlaceInside: put the 011_banana into a large mug (upstream `big_mug`); success is the
//! fraction of the banana's volume inside the mug's inner cylinder (spec sections 2 and 6).
//!
//! [MJ] = zerchen/vividex_mujoco and the object_sim asset `objects/common/big_mug.xml`, as
//! summarised in `shared/spec/vividex-reference.md`.

use crate::error::{Result, VividexError};
use crate::model::objects::{Piece, YCB_FRICTION};
use crate::sim::scene::{piece_aabb, pieces_containment};
use crate::sim::Scene;
use rapier3d::na::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Number of wall boxes of the big mug. [MJ] `big_mug.xml`: 12.
pub const MUG_WALLS: usize = 12;
/// Semi-axes (m) of the ellipse through the wall-box centres. [MJ] `big_mug.xml`: the boxes sit
/// at 0.081 m along x and 0.0756 m along y from the ring centre (x = -0.0108 in the body frame).
pub const MUG_RING_AXES: (f64, f64) = (0.081, 0.0756);
/// Half extents of a wall box (m). [MJ]: size 0.0252 0.0045 0.072.
pub const MUG_WALL_HALF: [f64; 3] = [0.0252, 0.0045, 0.072];
/// Base plate: cylinder radius and half height (m), centre 0.9 mm + half height above the wall
/// bottoms. [MJ]: size 0.0765 0.009 at z = -0.0594 (walls from -0.0693).
pub const MUG_BASE: (f64, f64) = (0.0765, 0.009);
pub const MUG_BASE_LIFT: f64 = 0.0009;
/// Mass (kg). [MJ] spec section 6: 13 geoms of 0.5 kg = 6.5 kg.
pub const MUG_MASS: f64 = 6.5;
/// Ring centre on the table (m). [MJ] spec section 6: body at (0.01, 0), ring centre 10.8 mm
/// toward -x of it.
pub const MUG_XY: (f64, f64) = (0.01 - 0.0108, 0.0);
/// Success cylinder in the mug frame (origin at the ring centre, wall bottoms at z = 0): radius
/// and height (m). [MJ] spec section 2: r 0.081, h 0.144.
pub const SUCCESS_RADIUS: f64 = 0.081;
pub const SUCCESS_HEIGHT: f64 = 0.144;
/// Spacing of the grid of points that samples the object's volume (m). Ours: 4 mm gives 3861
/// points for the YCB banana's collision pieces.
pub const VOLUME_GRID: f64 = 0.004;

/// The big mug's pieces (origin at the ring centre, bottom of the walls at z = 0).
pub fn mug_pieces() -> Vec<Piece> {
    let [hx, hy, hz] = MUG_WALL_HALF;
    let mut p: Vec<Piece> = (0..MUG_WALLS)
        .map(|k| {
            let a = -std::f64::consts::FRAC_PI_2 + 2.0 * std::f64::consts::PI * k as f64 / MUG_WALLS as f64;
            let pose = Isometry3::from_parts(
                Translation3::new(MUG_RING_AXES.0 * a.cos(), MUG_RING_AXES.1 * a.sin(), hz),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a + std::f64::consts::FRAC_PI_2),
            );
            Piece::Cuboid { half: Vector3::new(hx, hy, hz), pose }
        })
        .collect();
    p.push(Piece::Cylinder {
        radius: MUG_BASE.0,
        half_height: MUG_BASE.1,
        pose: Isometry3::translation(0.0, 0.0, MUG_BASE_LIFT + MUG_BASE.1),
    });
    p
}

/// Points on a regular grid inside `pieces` (body frame), sampling their union's volume.
pub fn volume_points(pieces: &[Piece], spacing: f64) -> Result<Vec<Point3<f64>>> {
    let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
    for (k, piece) in pieces.iter().enumerate() {
        let (a, b) = piece_aabb(piece, k)?;
        for i in 0..3 {
            lo[i] = lo[i].min(a[i]);
            hi[i] = hi[i].max(b[i]);
        }
    }
    let n: Vec<usize> = (0..3).map(|i| ((hi[i] - lo[i]) / spacing).ceil() as usize).collect();
    let inside = pieces_containment(pieces)?;
    let mut out = vec![];
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let p = Point3::from(lo + Vector3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * spacing);
                if inside(&p) {
                    out.push(p);
                }
            }
        }
    }
    if out.is_empty() {
        return Err(VividexError::Value("object has no volume to place inside the mug".into()));
    }
    Ok(out)
}

/// Runtime state of the place-inside scene: the mug in the scene's extras, the object's volume
/// samples.
#[derive(Clone, Debug)]
pub struct PlaceScene {
    pub mug: usize,
    pub mug_init: Isometry3<f64>,
    /// Volume samples of the manipulated object, in its body frame.
    pub points: Vec<Point3<f64>>,
}

impl PlaceScene {
    /// Adds the big mug (ring centre at `mug_xy` on the table) to `scene` and samples the
    /// object's volume.
    pub fn build(scene: &mut Scene, mug_xy: (f64, f64)) -> Result<Self> {
        let spec = scene.object.as_ref().map(|o| o.spec.clone()).ok_or_else(|| VividexError::Value("place inside needs an object".into()))?;
        let points = volume_points(&spec.pieces, VOLUME_GRID)?;
        let mug_init = Isometry3::translation(mug_xy.0, mug_xy.1, 0.0);
        let mug = scene.add_body("big_mug", &mug_pieces(), MUG_MASS, YCB_FRICTION, &mug_init)?;
        Ok(PlaceScene { mug, mug_init, points })
    }

    /// Puts the mug back at its start.
    pub fn reset(&self, scene: &mut Scene) {
        scene.set_extra_pose(self.mug, &self.mug_init);
    }

    /// Fraction of the object's volume inside the mug's inner cylinder (spec section 2).
    pub fn success(&self, scene: &Scene) -> f64 {
        let Some(obj) = scene.object_pose() else { return 0.0 };
        let to_mug = scene.extra_pose(self.mug).inverse() * obj;
        let inside = self
            .points
            .iter()
            .filter(|p| {
                let l = to_mug * *p;
                l.x.hypot(l.y) < SUCCESS_RADIUS && l.z > 0.0 && l.z < SUCCESS_HEIGHT
            })
            .count();
        inside as f64 / self.points.len() as f64
    }
}
