//! Manipulated objects: YCB objects from a data directory (convex `contact*.stl` pieces, density
//! 1250, friction 1, body origin from `objects/ycb/<id>.xml`) and the project's own procedural
//! stand-ins with the real objects' dimensions and masses.

use super::mjcf::{self, GeomShape};
use crate::error::{Result, VividexError};
use rapier3d::na::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};

/// Object density upstream (`common.xml`, class `object_contact`), kg/m^3.
pub const YCB_DENSITY: f64 = 1250.0;
/// Sliding friction of objects and hand upstream (`common.xml`: friction 1 0.5 0.01).
pub const YCB_FRICTION: f64 = 1.0;

/// One collision piece of an object, in the object body frame.
#[derive(Clone, Debug)]
pub enum Piece {
    /// Convex hull of points.
    Convex { points: Vec<Point3<f64>> },
    Cuboid { half: Vector3<f64>, pose: Isometry3<f64> },
    Cylinder { radius: f64, half_height: f64, pose: Isometry3<f64> },
    Capsule { radius: f64, half_height: f64, pose: Isometry3<f64> },
}

/// A manipulated object.
#[derive(Clone, Debug)]
pub struct ObjectSpec {
    /// Upstream id, e.g. `006_mustard_bottle`.
    pub id: String,
    pub pieces: Vec<Piece>,
    /// Mass of each piece when given explicitly (kg); `None` means `density * volume`.
    pub piece_masses: Option<Vec<f64>>,
    pub density: f64,
    pub friction: f64,
    /// Height of the body origin above the table when the object stands upright (m).
    pub origin_height: f64,
    /// Visual mesh (for rendering), when the object comes from the data directory.
    pub visual_mesh: Option<PathBuf>,
    /// Whether this is a built-in stand-in.
    pub builtin: bool,
}

/// The objects the project ships stand-ins for: (id, short name).
pub const BUILTIN_OBJECTS: [(&str, &str); 6] = [
    ("006_mustard_bottle", "mustard_bottle"),
    ("005_tomato_soup_can", "tomato_soup_can"),
    ("004_sugar_box", "sugar_box"),
    ("052_extra_large_clamp", "large_clamp"),
    ("025_mug", "mug"),
    ("011_banana", "banana"),
];

/// Resolves a short name (`mustard_bottle`, `large_clamp`) or an id to the upstream id.
pub fn resolve_object_id(name: &str, data_dir: Option<&Path>) -> Result<String> {
    for (id, short) in BUILTIN_OBJECTS {
        if name == id || name == short {
            return Ok(id.to_string());
        }
    }
    if let Some(dir) = data_dir {
        let known = data_objects(dir);
        for id in &known {
            if id == name || id.splitn(2, '_').nth(1) == Some(name) {
                return Ok(id.clone());
            }
        }
        let mut all: Vec<&str> = known.iter().map(String::as_str).collect();
        all.sort();
        return Err(VividexError::unknown("object", name, &all));
    }
    let all: Vec<&str> = BUILTIN_OBJECTS.iter().flat_map(|(a, b)| [*a, *b]).collect();
    Err(VividexError::unknown("object", name, &all))
}

/// Object ids present in a data directory (`ycb/<id>/`).
pub fn data_objects(data_dir: &Path) -> Vec<String> {
    let mut ids: Vec<String> = std::fs::read_dir(data_dir.join("ycb"))
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| e.path().is_dir())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    ids.sort();
    ids
}

/// Reads the vertices of an STL file (binary or ASCII), scaled.
pub fn read_stl_points(path: &Path, scale: Vector3<f64>) -> Result<Vec<Point3<f64>>> {
    let mut file = std::fs::File::open(path).map_err(|e| VividexError::io(path, format!("cannot open mesh: {e}")))?;
    let mesh = stl_io::read_stl(&mut file).map_err(|e| VividexError::format(path, format!("malformed STL: {e}")))?;
    if mesh.vertices.is_empty() {
        return Err(VividexError::format(path, "STL mesh has no vertices".into()));
    }
    let pts: Vec<Point3<f64>> = mesh
        .vertices
        .iter()
        .map(|v| Point3::new(v[0] as f64 * scale.x, v[1] as f64 * scale.y, v[2] as f64 * scale.z))
        .collect();
    if pts.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return Err(VividexError::format(path, "STL mesh has non-finite vertices".into()));
    }
    Ok(pts)
}

/// Loads a YCB object (`objects/ycb/<id>.xml` or `objects/common/<id>.xml`) from a data directory.
pub fn load_from_data(data_dir: &Path, id: &str) -> Result<ObjectSpec> {
    let mut xml = data_dir.join("objects").join("ycb").join(format!("{id}.xml"));
    if !xml.exists() {
        xml = data_dir.join("objects").join("common").join(format!("{id}.xml"));
    }
    if !xml.exists() {
        let known = data_objects(data_dir);
        let known: Vec<&str> = known.iter().map(String::as_str).collect();
        return Err(VividexError::unknown("object", id, &known));
    }
    let model = mjcf::load(&xml)?;
    let body = model
        .bodies
        .iter()
        .find(|b| b.name == "object_entity")
        .ok_or_else(|| VividexError::format(&xml, "no body 'object_entity'".into()))?;
    let mut pieces = vec![];
    let mut masses = vec![];
    let mut visual = None;
    for g in &body.geoms {
        let pose = Isometry3::from_parts(Translation3::from(g.pos), g.quat);
        if !g.collides() {
            if let GeomShape::Mesh { file, .. } = &g.shape {
                visual = Some(file.clone());
            }
            continue;
        }
        let piece = match &g.shape {
            GeomShape::Mesh { file, scale, .. } => {
                let pts = read_stl_points(file, *scale)?;
                Piece::Convex { points: pts.iter().map(|p| pose * p).collect() }
            }
            GeomShape::Convex { points, .. } => Piece::Convex { points: points.iter().map(|p| pose * p).collect() },
            GeomShape::Box { half_extents } => Piece::Cuboid { half: *half_extents, pose },
            GeomShape::Cylinder { radius, half_length } => {
                Piece::Cylinder { radius: *radius, half_height: *half_length, pose }
            }
            GeomShape::Capsule { radius, half_length } => {
                Piece::Capsule { radius: *radius, half_height: *half_length, pose }
            }
            GeomShape::Sphere { radius } => Piece::Capsule { radius: *radius, half_height: 0.0, pose },
            GeomShape::Plane => continue,
        };
        masses.push(g.mass);
        pieces.push(piece);
    }
    if pieces.is_empty() {
        return Err(VividexError::format(&xml, "object has no collision geoms".into()));
    }
    let piece_masses = if masses.iter().all(Option::is_some) {
        Some(masses.into_iter().map(Option::unwrap).collect())
    } else {
        None
    };
    Ok(ObjectSpec {
        id: id.to_string(),
        pieces,
        piece_masses,
        density: YCB_DENSITY,
        friction: YCB_FRICTION,
        origin_height: body.pos.z,
        visual_mesh: visual,
        builtin: false,
    })
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

fn rounded_prism(hx: f64, hy: f64, z0: f64, z1: f64, r: f64) -> Vec<Point3<f64>> {
    // Points of a box whose vertical edges are rounded (8 samples per corner).
    let mut pts = vec![];
    for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
        let cx = sx * (hx - r);
        let cy = sy * (hy - r);
        for k in 0..8 {
            let base = match (sx > 0.0, sy > 0.0) {
                (true, true) => 0.0,
                (false, true) => 0.5,
                (false, false) => 1.0,
                (true, false) => 1.5,
            };
            let a = std::f64::consts::PI * (base + 0.5 * k as f64 / 7.0);
            for z in [z0, z1] {
                pts.push(Point3::new(cx + r * a.cos(), cy + r * a.sin(), z));
            }
        }
    }
    pts
}

/// The project's procedural stand-in for `id` (origin at the geometric centre of the upright
/// object; dimensions and masses of the real YCB objects: Calli et al., "The YCB object and model set").
pub fn builtin(id: &str) -> Result<ObjectSpec> {
    let (pieces, mass, origin_height): (Vec<Piece>, f64, f64) = match id {
        // 58 x 95 x 190 mm, 603 g: a rounded body and a narrower cap.
        "006_mustard_bottle" => (
            vec![
                Piece::Convex { points: rounded_prism(0.029, 0.0475, -0.095, 0.055, 0.02) },
                Piece::Convex { points: rounded_prism(0.02, 0.03, 0.055, 0.095, 0.012) },
            ],
            0.603,
            0.095,
        ),
        // diameter 67.6 mm, height 101.8 mm, 349 g.
        "005_tomato_soup_can" => (
            vec![Piece::Cylinder { radius: 0.0338, half_height: 0.0509, pose: Isometry3::identity() }],
            0.349,
            0.0509,
        ),
        // 38 x 89 x 175 mm, 514 g.
        "004_sugar_box" => (
            vec![Piece::Cuboid { half: Vector3::new(0.019, 0.0445, 0.0875), pose: Isometry3::identity() }],
            0.514,
            0.0875,
        ),
        // 165 x 213 x 37 mm, 202 g: a bar and a jaw, lying flat.
        "052_extra_large_clamp" => (
            vec![
                Piece::Cuboid { half: Vector3::new(0.02, 0.1065, 0.0185), pose: at(-0.0625, 0.0, 0.0) },
                Piece::Cuboid { half: Vector3::new(0.0625, 0.02, 0.0185), pose: at(0.0, 0.0865, 0.0) },
                Piece::Cuboid { half: Vector3::new(0.0625, 0.015, 0.012), pose: at(0.0, -0.05, 0.0) },
            ],
            0.202,
            0.0185,
        ),
        // outer diameter 80 mm, height 82 mm, 118 g: 12 wall staves, a base and a handle.
        "025_mug" => {
            let mut p = vec![];
            let r = 0.037;
            for k in 0..12 {
                let a = 2.0 * std::f64::consts::PI * k as f64 / 12.0;
                let pose = Isometry3::from_parts(
                    Translation3::new(r * a.cos(), r * a.sin(), 0.004),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a),
                );
                p.push(Piece::Cuboid { half: Vector3::new(0.003, 0.0105, 0.037), pose });
            }
            p.push(Piece::Cylinder { radius: 0.037, half_height: 0.004, pose: at(0.0, 0.0, -0.037) });
            p.push(Piece::Cuboid { half: Vector3::new(0.015, 0.005, 0.025), pose: at(0.052, 0.0, 0.004) });
            (p, 0.118, 0.041)
        }
        // 36 x 190 x 29 mm, 66 g: four capsules along an arc.
        "011_banana" => {
            let mut p = vec![];
            for k in 0..4 {
                let t = -0.75 + 0.5 * k as f64;
                let a = 0.35 * t;
                let pose = Isometry3::from_parts(
                    Translation3::new(0.03 * (1.0 - (2.0 * t / 1.5).powi(2)) - 0.015, 0.0475 * t * 1.33, 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
                        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a),
                );
                p.push(Piece::Capsule { radius: 0.0145, half_height: 0.018, pose });
            }
            (p, 0.066, 0.0145)
        }
        other => {
            let known: Vec<&str> = BUILTIN_OBJECTS.iter().map(|(a, _)| *a).collect();
            return Err(VividexError::unknown("built-in object", other, &known));
        }
    };
    Ok(ObjectSpec {
        id: id.to_string(),
        pieces,
        piece_masses: None,
        density: 0.0, // set by `with_target_mass`
        friction: YCB_FRICTION,
        origin_height,
        visual_mesh: None,
        builtin: true,
    }
    .with_target_mass(mass))
}

impl ObjectSpec {
    fn with_target_mass(mut self, mass: f64) -> Self {
        let volume: f64 = self.pieces.iter().map(piece_volume).sum();
        self.density = mass / volume;
        self
    }
}

/// Volume of a piece (convex hull volume for point clouds).
pub fn piece_volume(p: &Piece) -> f64 {
    use rapier3d::prelude::*;
    match p {
        Piece::Cuboid { half, .. } => 8.0 * half.x * half.y * half.z,
        Piece::Cylinder { radius, half_height, .. } => std::f64::consts::PI * radius * radius * 2.0 * half_height,
        Piece::Capsule { radius, half_height, .. } => {
            std::f64::consts::PI * radius * radius * (2.0 * half_height + 4.0 / 3.0 * radius)
        }
        Piece::Convex { points } => {
            let pts: Vec<Vector> = points.iter().map(|p| Vector::new(p.x as Real, p.y as Real, p.z as Real)).collect();
            SharedShape::convex_hull(&pts).map(|s| s.mass_properties(1.0).mass() as f64).unwrap_or(0.0)
        }
    }
}
