//! ViViDex-Pour: the 025_mug starts with particles in it; a free water tank is the container;
//! success is the fraction of particles inside the tank (spec sections 2 and 6).
//!
//! [MJ] = zerchen/vividex_mujoco and the object_sim assets `objects/common/water.xml`,
//! `water_tank.xml`, as summarised in `shared/spec/vividex-reference.md`.

use crate::error::{Result, VividexError};
use crate::model::objects::{ObjectSpec, Piece, YCB_FRICTION};
use crate::sim::Scene;
use rapier3d::na::{Isometry3, Point3, Vector3};

/// Default number of particles. [MJ] `water.xml`: composite particle count 2 x 2 x 3 = 12.
pub const DEFAULT_PARTICLE_COUNT: usize = 12;
/// Default particle radius (m). [MJ] `water.xml`: geom size 0.01.
pub const DEFAULT_PARTICLE_RADIUS: f64 = 0.01;
/// Particle density (kg/m^3): water, ~4.2 g for r = 1 cm as [MJ] (spec section 6).
pub const PARTICLE_DENSITY: f64 = 1000.0;
/// Damping of the particle joints (N s/m). [MJ] `water.xml`: joint damping 0.01; applied as
/// rapier linear damping 0.01 / mass.
pub const PARTICLE_JOINT_DAMPING: f64 = 0.01;
/// Particle friction. [MJ] `common.xml` default friction 1.
pub const PARTICLE_FRICTION: f64 = YCB_FRICTION;
/// Allowed particle radii (m) and counts. Ours: below 2 mm rapier needs smaller time steps.
pub const PARTICLE_RADIUS_RANGE: (f64, f64) = (0.002, 0.02);
pub const MAX_PARTICLES: usize = 2000;
/// Gap between particles, and to the mug, in the reset layout (m). Ours.
const LAYOUT_GAP: f64 = 0.0005;

/// Tank centre on the table (m). [MJ] spec section 6: free tank at (-0.08, -0.1).
pub const TANK_XY: (f64, f64) = (-0.08, -0.1);
/// Tank mass (kg). [MJ] `water_tank.xml`: 5 contact boxes of 0.5 kg.
pub const TANK_MASS: f64 = 2.5;
/// Tank outer half width (m), wall thickness, floor thickness, wall height above the table.
/// [MJ] `water_tank.xml` visual geoms: 0.15 x 0.15 outer, walls 0.012 thick and 0.06 high,
/// floor 0.012. (Upstream's contact boxes are 4x thicker; we collide with the visual shape.)
pub const TANK_HALF: f64 = 0.075;
pub const TANK_WALL: f64 = 0.012;
pub const TANK_FLOOR: f64 = 0.012;
pub const TANK_HEIGHT: f64 = 0.06;
/// Success volume in the tank frame (origin at the centre of its bottom): |x|, |y| < 0.075 and
/// 0 < z < 0.08. [MJ] spec section 2: x in (-0.155, -0.005), y in (-0.175, -0.025), 0 < z < 0.08
/// in the world for the resting tank; ours moves with the (free) tank.
pub const SUCCESS_HALF: f64 = 0.075;
pub const SUCCESS_HEIGHT: f64 = 0.08;

/// User options of the pour task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PourOptions {
    pub particle_count: usize,
    pub particle_radius: f64,
}

impl Default for PourOptions {
    fn default() -> Self {
        Self { particle_count: DEFAULT_PARTICLE_COUNT, particle_radius: DEFAULT_PARTICLE_RADIUS }
    }
}

impl PourOptions {
    /// Validates the options.
    pub fn check(&self) -> Result<()> {
        let (lo, hi) = PARTICLE_RADIUS_RANGE;
        if !(self.particle_radius >= lo && self.particle_radius <= hi) {
            return Err(VividexError::Value(format!(
                "particle_radius must lie in [{lo}, {hi}] m, got {}",
                self.particle_radius
            )));
        }
        if self.particle_count == 0 || self.particle_count > MAX_PARTICLES {
            return Err(VividexError::Value(format!(
                "particle_count must lie in [1, {MAX_PARTICLES}], got {}",
                self.particle_count
            )));
        }
        Ok(())
    }
}

/// The inside of a mug in its body frame: axis along z through the origin.
#[derive(Clone, Copy, Debug)]
pub struct MugInterior {
    /// Inner wall radius (m).
    pub radius: f64,
    /// Height of the inner floor and of the rim (m).
    pub floor_z: f64,
    pub rim_z: f64,
}

/// The interior of the pour mug. The YCB 025_mug's contact pieces (`ycb/025_mug/contact*.stl`):
/// 16 wall pieces with inner faces at 36 mm, floor top at z = -28.5 mm, rim at 41.5 mm. The
/// built-in stand-in (`objects::builtin`): staves at 37 mm, 3 mm thick, base top at -33 mm, rim
/// at 41 mm.
pub fn mug_interior(spec: &ObjectSpec) -> Result<MugInterior> {
    match (spec.id.as_str(), spec.builtin) {
        ("025_mug", false) => Ok(MugInterior { radius: 0.036, floor_z: -0.0285, rim_z: 0.0415 }),
        ("025_mug", true) => Ok(MugInterior { radius: 0.034, floor_z: -0.033, rim_z: 0.041 }),
        (other, _) => Err(VividexError::Value(format!(
            "the pour task pours from a mug: object must be 025_mug, got '{other}'"
        ))),
    }
}

/// Reset positions (mug frame) of `count` particles of `radius`: hexagonal layers stacked from
/// the floor, innermost places first. Fails when they do not fit below the rim.
pub fn particle_layout(interior: &MugInterior, count: usize, radius: f64) -> Result<Vec<Vector3<f64>>> {
    let d = 2.0 * radius + LAYOUT_GAP;
    let r_max = interior.radius - radius - LAYOUT_GAP;
    if r_max < 0.0 {
        return Err(VividexError::Value(format!(
            "particles of radius {radius} m do not fit in the mug (inner radius {} m)",
            interior.radius
        )));
    }
    let n = (r_max / d).ceil() as i64 + 1;
    let mut layer: Vec<(f64, f64)> = vec![];
    for j in -n..=n {
        let y = j as f64 * d * 3f64.sqrt() / 2.0;
        let off = if j.rem_euclid(2) == 1 { 0.5 * d } else { 0.0 };
        for i in -n..=n {
            let x = i as f64 * d + off;
            if x * x + y * y <= r_max * r_max + 1e-12 {
                layer.push((x, y));
            }
        }
    }
    layer.sort_by(|a, b| (a.0.hypot(a.1)).partial_cmp(&b.0.hypot(b.1)).unwrap().then(a.partial_cmp(b).unwrap()));
    let per_layer = layer.len();
    let layers = count.div_ceil(per_layer);
    let top = interior.floor_z + LAYOUT_GAP + radius + (layers - 1) as f64 * d + radius;
    if top > interior.rim_z {
        return Err(VividexError::Value(format!(
            "{count} particles of radius {radius} m do not fit in the mug: {layers} layers of {per_layer} reach \
             {top:.4} m, the rim is at {:.4} m (use fewer or smaller particles)",
            interior.rim_z
        )));
    }
    Ok((0..count)
        .map(|k| {
            let (x, y) = layer[k % per_layer];
            let z = interior.floor_z + LAYOUT_GAP + radius + (k / per_layer) as f64 * d;
            Vector3::new(x, y, z)
        })
        .collect())
}

/// Number of staves and thickness (m) of the mug's particle-only lining. Ours.
pub const LINING_STAVES: usize = 16;
pub const LINING_THICKNESS: f64 = 0.006;

/// The particle-only lining of a mug (see `Scene::line_object_for_particles`): a floor disc
/// whose top is the inner floor and staves whose inner faces are the inner wall, up to the rim.
pub fn mug_lining(interior: &MugInterior) -> Vec<Piece> {
    let t = LINING_THICKNESS;
    let r = interior.radius;
    let h = interior.rim_z - (interior.floor_z - t);
    let zc = 0.5 * (interior.rim_z + interior.floor_z - t);
    let width = 2.0 * (r + t) * (std::f64::consts::PI / LINING_STAVES as f64).tan();
    let mut p: Vec<Piece> = (0..LINING_STAVES)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / LINING_STAVES as f64;
            let pose = Isometry3::from_parts(
                rapier3d::na::Translation3::new((r + 0.5 * t) * a.cos(), (r + 0.5 * t) * a.sin(), zc),
                rapier3d::na::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a),
            );
            Piece::Cuboid { half: Vector3::new(0.5 * t, 0.5 * width, 0.5 * h), pose }
        })
        .collect();
    p.push(Piece::Cylinder {
        radius: r + t,
        half_height: 0.5 * t,
        pose: Isometry3::translation(0.0, 0.0, interior.floor_z - 0.5 * t),
    });
    p
}

/// The tank's pieces in its frame (origin at the centre of its bottom).
pub fn tank_pieces() -> Vec<Piece> {
    let h = TANK_HALF;
    let wall_half = Vector3::new(0.5 * TANK_WALL, h, 0.5 * TANK_HEIGHT);
    let at = |x: f64, y: f64, z: f64| Isometry3::translation(x, y, z);
    let rot = |x: f64, y: f64, z: f64| {
        Isometry3::from_parts(
            rapier3d::na::Translation3::new(x, y, z),
            rapier3d::na::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        )
    };
    let zc = 0.5 * TANK_HEIGHT;
    let c = h - 0.5 * TANK_WALL;
    vec![
        Piece::Cuboid { half: Vector3::new(h, h, 0.5 * TANK_FLOOR), pose: at(0.0, 0.0, 0.5 * TANK_FLOOR) },
        Piece::Cuboid { half: wall_half, pose: at(c, 0.0, zc) },
        Piece::Cuboid { half: wall_half, pose: at(-c, 0.0, zc) },
        Piece::Cuboid { half: wall_half, pose: rot(0.0, c, zc) },
        Piece::Cuboid { half: wall_half, pose: rot(0.0, -c, zc) },
    ]
}

/// Runtime state of the pour scene: tank and particle bodies in the scene's extras.
#[derive(Clone, Debug)]
pub struct PourScene {
    pub options: PourOptions,
    pub interior: MugInterior,
    pub tank: usize,
    pub tank_init: Isometry3<f64>,
    pub particles: Vec<usize>,
    /// Particle positions at reset, in the mug frame.
    pub layout: Vec<Vector3<f64>>,
}

impl PourScene {
    /// Adds the tank (centre at `tank_xy` on the table) and the particles to `scene` (whose
    /// object is the mug).
    pub fn build(scene: &mut Scene, options: PourOptions, tank_xy: (f64, f64)) -> Result<Self> {
        options.check()?;
        let spec = scene.object.as_ref().map(|o| o.spec.clone()).ok_or_else(|| VividexError::Value("pour needs a mug".into()))?;
        let interior = mug_interior(&spec)?;
        let layout = particle_layout(&interior, options.particle_count, options.particle_radius)?;
        scene.line_object_for_particles(&mug_lining(&interior))?;
        let tank_init = Isometry3::translation(tank_xy.0, tank_xy.1, 0.0);
        let tank = scene.add_body("water_tank", &tank_pieces(), TANK_MASS, YCB_FRICTION, &tank_init)?;
        let r = options.particle_radius;
        let mass = PARTICLE_DENSITY * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        let mug = scene.object_pose().unwrap();
        let particles = layout
            .iter()
            .map(|p| scene.add_ball(r, mass, PARTICLE_FRICTION, PARTICLE_JOINT_DAMPING / mass, &(mug * Point3::from(*p)).coords))
            .collect();
        Ok(PourScene { options, interior, tank, tank_init, particles, layout })
    }

    /// Puts the tank back and the particles into the mug at `mug` (its episode start pose).
    pub fn reset(&self, scene: &mut Scene, mug: &Isometry3<f64>) {
        scene.set_extra_pose(self.tank, &self.tank_init);
        for (&i, p) in self.particles.iter().zip(&self.layout) {
            let w = mug * Point3::from(*p);
            scene.set_extra_pose(i, &Isometry3::translation(w.x, w.y, w.z));
        }
    }

    /// World positions of the particles.
    pub fn particle_positions(&self, scene: &Scene) -> Vec<Vector3<f64>> {
        self.particles.iter().map(|&i| scene.extra_pose(i).translation.vector).collect()
    }

    /// Fraction of particles inside the tank's success volume (spec section 2).
    pub fn success(&self, scene: &Scene) -> f64 {
        let inv = scene.extra_pose(self.tank).inverse();
        let inside = self
            .particle_positions(scene)
            .iter()
            .filter(|p| {
                let l = inv * Point3::from(**p);
                l.x.abs() < SUCCESS_HALF && l.y.abs() < SUCCESS_HALF && l.z > 0.0 && l.z < SUCCESS_HEIGHT
            })
            .count();
        inside as f64 / self.particles.len() as f64
    }

    /// Number of particles inside the mug's interior (below the rim).
    pub fn particles_in_mug(&self, scene: &Scene) -> usize {
        let Some(mug) = scene.object_pose() else { return 0 };
        let inv = mug.inverse();
        self.particle_positions(scene)
            .iter()
            .filter(|p| {
                let l = inv * Point3::from(**p);
                l.x.hypot(l.y) < self.interior.radius && l.z > self.interior.floor_z && l.z < self.interior.rim_z
            })
            .count()
    }
}
