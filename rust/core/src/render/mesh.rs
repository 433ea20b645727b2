//! Triangle meshes for rendering: Wavefront OBJ and STL loading, tessellation of primitive shapes
//! (capsules, boxes, spheres, cylinders, convex hulls), and winding normalisation.

use crate::error::{Result, VividexError};
use crate::model::mjcf::GeomShape;
use crate::model::objects::Piece;
use rapier3d::na::{Isometry3, Point3, UnitQuaternion, Vector3};
use rapier3d::parry::shape::{Ball, Capsule, ConvexPolyhedron, Cuboid, Cylinder};
use std::collections::HashMap;
use std::path::Path;

/// Tessellation of curved primitives: subdivisions around the axis (capsules, balls, cylinders).
pub const CURVED_SUBDIVISIONS: u32 = 24;
/// Tessellation of the hemispheres of capsules and balls along the meridian.
pub const MERIDIAN_SUBDIVISIONS: u32 = 8;

/// An indexed triangle mesh in its own frame (f32, metres).
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    pub vertices: Vec<Point3<f32>>,
    pub triangles: Vec<[u32; 3]>,
    /// Every edge is shared by exactly two triangles (after welding equal vertices).
    pub closed: bool,
    /// The triangles wind consistently (fewer than 1 % of directed edges occur twice: scanned
    /// meshes such as YCB's have a few non-manifold spots), so back faces may be culled.
    pub oriented: bool,
}

impl TriMesh {
    /// Builds a mesh: welds vertices with equal positions (OBJ files duplicate them along
    /// texture seams), drops degenerate triangles, orients a closed mesh outward.
    pub fn new(vertices: Vec<Point3<f32>>, triangles: Vec<[u32; 3]>) -> Self {
        let mut index: HashMap<[u32; 3], u32> = HashMap::with_capacity(vertices.len());
        let mut welded = Vec::with_capacity(vertices.len());
        let remap: Vec<u32> = vertices
            .iter()
            .map(|v| {
                let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
                *index.entry(key).or_insert_with(|| {
                    welded.push(*v);
                    (welded.len() - 1) as u32
                })
            })
            .collect();
        let n = vertices.len();
        let triangles: Vec<[u32; 3]> = triangles
            .into_iter()
            .filter(|t| t.iter().all(|&i| (i as usize) < n))
            .map(|t| [remap[t[0] as usize], remap[t[1] as usize], remap[t[2] as usize]])
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        let mut m = TriMesh { vertices: welded, triangles, closed: false, oriented: false };
        m.update_topology();
        // Outward winding: exact for closed meshes, a heuristic for open but oriented ones.
        if m.oriented && m.signed_volume() < 0.0 {
            for t in &mut m.triangles {
                t.swap(1, 2);
            }
        }
        m.sort_by_normal();
        m
    }

    /// Orders the triangles by the direction of their normals (8 x 8 octahedral bins), so that
    /// the rasteriser's back-face test gives long runs of the same answer (a predictable branch).
    fn sort_by_normal(&mut self) {
        let bin = |t: &[u32; 3]| -> u32 {
            let a = self.vertices[t[0] as usize].coords;
            let n = (self.vertices[t[1] as usize].coords - a).cross(&(self.vertices[t[2] as usize].coords - a));
            let l1 = n.x.abs() + n.y.abs() + n.z.abs();
            if !(l1 > 0.0) {
                return 0;
            }
            let (mut u, mut v) = (n.x / l1, n.y / l1);
            if n.z < 0.0 {
                let (uu, vv) = (u, v);
                u = (1.0 - vv.abs()) * uu.signum();
                v = (1.0 - uu.abs()) * vv.signum();
            }
            let q = |x: f32| (((x + 1.0) * 4.0) as u32).min(7);
            q(u) * 8 + q(v)
        };
        let mut keyed: Vec<(u32, [u32; 3])> = self.triangles.iter().map(|t| (bin(t), *t)).collect();
        keyed.sort_by_key(|(k, _)| *k);
        self.triangles = keyed.into_iter().map(|(_, t)| t).collect();
    }

    fn update_topology(&mut self) {
        let mut undirected: HashMap<(u32, u32), i32> = HashMap::with_capacity(self.triangles.len() * 3);
        let mut directed: HashMap<(u32, u32), i32> = HashMap::with_capacity(self.triangles.len() * 3);
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *undirected.entry((a.min(b), a.max(b))).or_insert(0) += 1;
                *directed.entry((a, b)).or_insert(0) += 1;
            }
        }
        self.closed = !self.triangles.is_empty() && undirected.values().all(|&c| c == 2);
        let defects = directed.values().filter(|&&c| c > 1).count();
        self.oriented = !self.triangles.is_empty() && defects * 100 < directed.len();
    }

    /// Vertex-clustering simplification: vertices in the same `cell`-sized grid cube merge into
    /// their mean; triangles that collapse are dropped. Each vertex moves by less than
    /// `cell * sqrt(3)`; `cell <= 0` returns the mesh unchanged. Winding (and so culling) is kept.
    pub fn simplified(&self, cell: f64) -> TriMesh {
        if !(cell > 0.0) {
            return self.clone();
        }
        let cell = cell as f32;
        let mut cluster: HashMap<[i32; 3], u32> = HashMap::new();
        let mut sums: Vec<(rapier3d::na::Vector3<f32>, f32)> = vec![];
        let remap: Vec<u32> = self
            .vertices
            .iter()
            .map(|v| {
                let key = [(v.x / cell).floor() as i32, (v.y / cell).floor() as i32, (v.z / cell).floor() as i32];
                let id = *cluster.entry(key).or_insert_with(|| {
                    sums.push((rapier3d::na::Vector3::zeros(), 0.0));
                    (sums.len() - 1) as u32
                });
                sums[id as usize].0 += v.coords;
                sums[id as usize].1 += 1.0;
                id
            })
            .collect();
        let vertices: Vec<Point3<f32>> = sums.iter().map(|(s, n)| Point3::from(s / *n)).collect();
        let mut seen = std::collections::HashSet::new();
        let triangles: Vec<[u32; 3]> = self
            .triangles
            .iter()
            .map(|t| [remap[t[0] as usize], remap[t[1] as usize], remap[t[2] as usize]])
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .filter(|t| {
                let mut k = *t;
                k.sort();
                seen.insert(k)
            })
            .collect();
        let mut m = TriMesh { vertices, triangles, closed: false, oriented: false };
        m.update_topology();
        // Clustering can pinch a surface; culling stays right when the source wound consistently.
        m.oriented = self.oriented;
        m.sort_by_normal();
        m
    }

    /// Quadric-error decimation (meshoptimizer's `simplify`, absolute error): collapses edges
    /// while the surface moves by at most about `max_error` (m), keeping the topology and the
    /// winding. The YCB scans are tessellated far finer than a depth pixel (16 382 triangles for
    /// the mustard bottle, ~2 mm edges, against a 3.6 mm pixel footprint 1.1 m away), so a
    /// sub-millimetre tolerance removes most of their triangles. `max_error <= 0` returns the
    /// mesh unchanged. Returns the mesh and meshoptimizer's estimate of the error it reached (m).
    pub fn decimated(&self, max_error: f64) -> (TriMesh, f64) {
        if !(max_error > 0.0) || self.triangles.len() < 64 {
            return (self.clone(), 0.0);
        }
        let indices: Vec<u32> = self.triangles.iter().flatten().copied().collect();
        let positions: Vec<[f32; 3]> = self.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
        let bytes = meshopt::typed_to_bytes(&positions);
        let Ok(adapter) =
            meshopt::VertexDataAdapter::new(bytes, std::mem::size_of::<[f32; 3]>(), 0)
        else {
            return (self.clone(), 0.0);
        };
        let mut reached = 0.0f32;
        let kept = meshopt::simplify(
            &indices,
            &adapter,
            0,
            max_error as f32,
            meshopt::SimplifyOptions::ErrorAbsolute,
            Some(&mut reached),
        );
        // Compact the vertex buffer to the vertices still referenced.
        let mut remap = vec![u32::MAX; self.vertices.len()];
        let mut vertices = vec![];
        let triangles: Vec<[u32; 3]> = kept
            .chunks_exact(3)
            .map(|t| {
                let mut out = [0u32; 3];
                for k in 0..3 {
                    let i = t[k] as usize;
                    if remap[i] == u32::MAX {
                        remap[i] = vertices.len() as u32;
                        vertices.push(self.vertices[i]);
                    }
                    out[k] = remap[i];
                }
                out
            })
            .collect();
        let mut m = TriMesh {
            vertices,
            triangles,
            closed: false,
            oriented: false,
        };
        m.update_topology();
        m.oriented = self.oriented;
        m.sort_by_normal();
        (m, reached as f64)
    }

    /// Signed enclosed volume (positive when triangles wind counter-clockwise seen from outside).
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let a = self.vertices[t[0] as usize].coords.cast::<f64>();
                let b = self.vertices[t[1] as usize].coords.cast::<f64>();
                let c = self.vertices[t[2] as usize].coords.cast::<f64>();
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// The mesh with every vertex transformed by `iso`.
    pub fn transformed(mut self, iso: &Isometry3<f64>) -> Self {
        let iso: Isometry3<f32> = iso.cast();
        for v in &mut self.vertices {
            *v = iso * *v;
        }
        self
    }

    /// Appends another mesh (in the same frame).
    pub fn append(&mut self, other: &TriMesh) {
        let off = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(other.triangles.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
        self.closed = self.closed && other.closed;
        self.oriented = self.oriented && other.oriented;
    }

    /// Axis-aligned bounds (min, max) of the vertices.
    pub fn bounds(&self) -> (Point3<f32>, Point3<f32>) {
        let mut lo = Point3::new(f32::MAX, f32::MAX, f32::MAX);
        let mut hi = Point3::new(f32::MIN, f32::MIN, f32::MIN);
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }
}

fn from_parry(vtx: Vec<rapier3d::prelude::Vector>, idx: Vec<[u32; 3]>) -> TriMesh {
    TriMesh::new(vtx.into_iter().map(|v| Point3::new(v.x, v.y, v.z)).collect(), idx)
}

/// Reads a Wavefront OBJ (vertices `v` and faces `f`, polygons fanned into triangles; texture and
/// normal indices ignored; negative indices supported).
pub fn read_obj(path: &Path) -> Result<TriMesh> {
    let text = std::fs::read_to_string(path).map_err(|e| VividexError::io(path, format!("cannot read mesh: {e}")))?;
    let mut vertices = vec![];
    let mut triangles = vec![];
    for (line_no, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(|s| s.parse::<f32>()).collect::<std::result::Result<_, _>>().map_err(|e| {
                    VividexError::format(path, format!("line {}: bad vertex: {e}", line_no + 1))
                })?;
                if c.len() != 3 || !c.iter().all(|x| x.is_finite()) {
                    return Err(VividexError::format(path, format!("line {}: a vertex needs 3 finite coordinates", line_no + 1)));
                }
                vertices.push(Point3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let mut idx = vec![];
                for tok in it {
                    let first = tok.split('/').next().unwrap_or("");
                    let i: i64 = first
                        .parse()
                        .map_err(|e| VividexError::format(path, format!("line {}: bad face index {tok:?}: {e}", line_no + 1)))?;
                    let i = if i < 0 { vertices.len() as i64 + i } else { i - 1 };
                    if i < 0 || i as usize >= vertices.len() {
                        return Err(VividexError::format(path, format!("line {}: face index {tok} out of range", line_no + 1)));
                    }
                    idx.push(i as u32);
                }
                for k in 1..idx.len().saturating_sub(1) {
                    triangles.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if triangles.is_empty() {
        return Err(VividexError::format(path, "OBJ mesh has no faces".into()));
    }
    Ok(TriMesh::new(vertices, triangles))
}

/// Reads an STL mesh (binary or ASCII) with a per-axis scale.
pub fn read_stl(path: &Path, scale: Vector3<f64>) -> Result<TriMesh> {
    let mut file = std::fs::File::open(path).map_err(|e| VividexError::io(path, format!("cannot open mesh: {e}")))?;
    let mesh = stl_io::read_stl(&mut file).map_err(|e| VividexError::format(path, format!("malformed STL: {e}")))?;
    let s = scale.cast::<f32>();
    let vertices: Vec<Point3<f32>> = mesh.vertices.iter().map(|v| Point3::new(v[0] * s.x, v[1] * s.y, v[2] * s.z)).collect();
    if vertices.iter().any(|v| !v.coords.iter().all(|c| c.is_finite())) {
        return Err(VividexError::format(path, "STL mesh has non-finite vertices".into()));
    }
    let tris = mesh.faces.iter().map(|f| [f.vertices[0] as u32, f.vertices[1] as u32, f.vertices[2] as u32]).collect();
    Ok(TriMesh::new(vertices, tris))
}

/// Reads a mesh file by extension (`.obj` or `.stl`).
pub fn read_mesh(path: &Path, scale: Vector3<f64>) -> Result<TriMesh> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "obj" => Ok(read_obj(path)?.scaled(scale)),
        "stl" => read_stl(path, scale),
        other => Err(VividexError::format(path, format!("unsupported mesh format '.{other}' (expected .obj or .stl)"))),
    }
}

impl TriMesh {
    fn scaled(mut self, s: Vector3<f64>) -> Self {
        if s != Vector3::new(1.0, 1.0, 1.0) {
            let s = s.cast::<f32>();
            for v in &mut self.vertices {
                *v = Point3::new(v.x * s.x, v.y * s.y, v.z * s.z);
            }
        }
        self
    }
}

/// Triangle mesh of an MJCF primitive geom in the geom frame (`None` for planes; meshes are loaded
/// from their files).
pub fn tessellate_geom(shape: &GeomShape) -> Result<Option<TriMesh>> {
    Ok(Some(match shape {
        GeomShape::Sphere { radius } => {
            let (v, i) = Ball::new(*radius as f32).to_trimesh(CURVED_SUBDIVISIONS, MERIDIAN_SUBDIVISIONS);
            from_parry(v, i)
        }
        GeomShape::Capsule { radius, half_length } => {
            let (v, i) = Capsule::new_z(*half_length as f32, *radius as f32).to_trimesh(CURVED_SUBDIVISIONS, MERIDIAN_SUBDIVISIONS);
            from_parry(v, i)
        }
        GeomShape::Box { half_extents } => {
            let h = half_extents.cast::<f32>();
            let (v, i) = Cuboid::new(rapier3d::prelude::Vector::new(h.x, h.y, h.z)).to_trimesh();
            from_parry(v, i)
        }
        GeomShape::Cylinder { radius, half_length } => {
            // parry cylinders are along y; MJCF along z.
            let (v, i) = Cylinder::new(*half_length as f32, *radius as f32).to_trimesh(CURVED_SUBDIVISIONS);
            from_parry(v, i).transformed(&Isometry3::from_parts(
                Default::default(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ))
        }
        GeomShape::Mesh { file, scale, .. } => read_mesh(file, *scale)?,
        GeomShape::Convex { points, .. } => {
            let pts: Vec<rapier3d::prelude::Vector> =
                points.iter().map(|p| rapier3d::prelude::Vector::new(p.x as f32, p.y as f32, p.z as f32)).collect();
            let Some(hull) = rapier3d::prelude::SharedShape::convex_hull(&pts) else { return Ok(None) };
            let Some(poly) = hull.as_convex_polyhedron() else { return Ok(None) };
            let (v, i) = poly.to_trimesh();
            from_parry(v, i)
        }
        GeomShape::Plane => return Ok(None),
    }))
}

/// Triangle mesh of an object collision piece in the object body frame.
pub fn tessellate_piece(piece: &Piece) -> Result<TriMesh> {
    Ok(match piece {
        Piece::Convex { points } => {
            let pts: Vec<rapier3d::prelude::Vector> =
                points.iter().map(|p| rapier3d::prelude::Vector::new(p.x as f32, p.y as f32, p.z as f32)).collect();
            let hull = ConvexPolyhedron::from_convex_hull(&pts)
                .ok_or_else(|| VividexError::Value("object piece has a degenerate convex hull".into()))?;
            let (v, i) = hull.to_trimesh();
            from_parry(v, i)
        }
        Piece::Cuboid { half, pose } => tessellate_geom(&GeomShape::Box { half_extents: *half })?.unwrap().transformed(pose),
        Piece::Cylinder { radius, half_height, pose } => {
            tessellate_geom(&GeomShape::Cylinder { radius: *radius, half_length: *half_height })?.unwrap().transformed(pose)
        }
        Piece::Capsule { radius, half_height, pose } => {
            tessellate_geom(&GeomShape::Capsule { radius: *radius, half_length: *half_height })?.unwrap().transformed(pose)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_closed_and_outward() {
        for shape in [
            GeomShape::Sphere { radius: 0.02 },
            GeomShape::Capsule { radius: 0.01, half_length: 0.02 },
            GeomShape::Box { half_extents: Vector3::new(0.01, 0.02, 0.03) },
            GeomShape::Cylinder { radius: 0.03, half_length: 0.05 },
        ] {
            let m = tessellate_geom(&shape).unwrap().unwrap();
            assert!(m.signed_volume() > 0.0, "{shape:?}");
        }
        let b = tessellate_geom(&GeomShape::Box { half_extents: Vector3::new(0.01, 0.02, 0.03) }).unwrap().unwrap();
        assert!(b.closed);
        assert!((b.signed_volume() - 8.0 * 0.01 * 0.02 * 0.03).abs() < 1e-9);
    }

    #[test]
    fn obj_faces_are_fanned_and_checked() {
        let dir = std::env::temp_dir().join(format!("vividex_obj_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("quad.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1/1 2/2/2 3/3/3 4/4/4\n").unwrap();
        let m = read_obj(&p).unwrap();
        assert_eq!(m.triangles.len(), 2);
        std::fs::write(&p, "v 0 0 0\nf 1 2 3\n").unwrap();
        let e = read_obj(&p).unwrap_err().to_string();
        assert!(e.contains("quad.obj") && e.contains("out of range"), "{e}");
    }

    #[test]
    fn decimation_stays_within_its_error_and_keeps_the_winding() {
        // A finely tessellated sphere (r = 5 cm): 96 x 48 quads.
        let (r, nu, nv) = (0.05f32, 96u32, 48u32);
        let mut v = vec![Point3::new(0.0, 0.0, r), Point3::new(0.0, 0.0, -r)];
        for j in 1..nv {
            let th = std::f32::consts::PI * j as f32 / nv as f32;
            for i in 0..nu {
                let ph = 2.0 * std::f32::consts::PI * i as f32 / nu as f32;
                v.push(Point3::new(
                    r * th.sin() * ph.cos(),
                    r * th.sin() * ph.sin(),
                    r * th.cos(),
                ));
            }
        }
        let ring = |j: u32, i: u32| 2 + (j - 1) * nu + (i % nu);
        let mut t = vec![];
        for i in 0..nu {
            t.push([0, ring(1, i), ring(1, i + 1)]);
            t.push([1, ring(nv - 1, i + 1), ring(nv - 1, i)]);
            for j in 1..nv - 1 {
                t.push([ring(j, i), ring(j + 1, i), ring(j + 1, i + 1)]);
                t.push([ring(j, i), ring(j + 1, i + 1), ring(j, i + 1)]);
            }
        }
        let m = TriMesh::new(v, t);
        assert!(m.closed && m.oriented);
        let (d, reached) = m.decimated(0.0005);
        assert!(
            d.triangles.len() * 4 < m.triangles.len(),
            "{} -> {}",
            m.triangles.len(),
            d.triangles.len()
        );
        assert!(reached <= 0.0005 + 1e-6, "{reached}");
        // Every kept vertex is an original one (on the sphere); the faces' centroids stay close.
        for tri in &d.triangles {
            let c = (d.vertices[tri[0] as usize].coords
                + d.vertices[tri[1] as usize].coords
                + d.vertices[tri[2] as usize].coords)
                / 3.0;
            assert!(
                (r - c.norm()) < 0.0015,
                "centroid {} mm inside",
                (r - c.norm()) * 1e3
            );
        }
        let (v0, v1) = (m.signed_volume(), d.signed_volume());
        assert!(
            v1 > 0.0 && (v0 - v1).abs() / v0 < 0.03,
            "volume {v0} -> {v1}"
        );
        assert_eq!(m.decimated(0.0).0.triangles.len(), m.triangles.len());
    }
}
