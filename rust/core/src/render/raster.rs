//! A software z-buffer rasteriser: triangles of [`SceneGeometry`] parts into an inverse-depth
//! buffer and a triangle-id buffer, one camera at a time.
//!
//! Why rasterise rather than ray-cast: a 256 x 256 view is 65 536 rays, and three views cost
//! tens of milliseconds through a BVH query; rasterising the ~20 000 triangles that the object
//! and hand are made of costs well under a millisecond (benchmarks/pointcloud_throughput.py).
//! Depth is exact at pixel centres: `1/d` is interpolated linearly in screen space, which is
//! perspective-correct, so an unprojected pixel lies on its triangle's plane.
//!
//! Conventions: pixel centres at integer coordinates, `(u, v) = (cx + f x / d, cy - f y / d)`
//! with `d = -z` in the camera frame (MuJoCo: the camera looks along -z). Triangles with a vertex
//! closer than [`NEAR_PLANE`] are skipped (the cameras are ~1 m from the workspace).

use super::camera::Camera;
use super::geometry::{Part, SceneGeometry};
use rapier3d::na::{Isometry3, Point3};

/// Triangles with a vertex nearer than this (m) to the camera plane are not drawn.
pub const NEAR_PLANE: f32 = 0.05;
/// Marks an empty pixel in [`Frame::triangle`].
pub const NO_TRIANGLE: u32 = u32::MAX;

/// One rendered view: inverse depth (1/m, 0 = nothing) and global triangle index per pixel.
#[derive(Clone, Debug, Default)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub inv_depth: Vec<f32>,
    pub triangle: Vec<u32>,
    /// Pixel rectangle (min_x, max_x, min_y, max_y), inclusive, that holds every drawn pixel.
    pub dirty: Option<(i32, i32, i32, i32)>,
}

impl Frame {
    /// Clears to `width x height` empty pixels.
    pub fn clear(&mut self, width: usize, height: usize) {
        if self.width == width && self.height == height && self.inv_depth.len() == width * height {
            // Only the drawn rectangle needs clearing.
            if let Some((x0, x1, y0, y1)) = self.dirty.take() {
                for y in y0 as usize..=y1 as usize {
                    let r = y * width + x0 as usize..=y * width + x1 as usize;
                    self.inv_depth[r.clone()].fill(0.0);
                    self.triangle[r].fill(NO_TRIANGLE);
                }
            }
            return;
        }
        self.width = width;
        self.height = height;
        self.inv_depth.clear();
        self.inv_depth.resize(width * height, 0.0);
        self.triangle.clear();
        self.triangle.resize(width * height, NO_TRIANGLE);
        self.dirty = None;
    }

    #[inline]
    fn grow_dirty(&mut self, x0: i32, x1: i32, y0: i32, y1: i32) {
        self.dirty = Some(match self.dirty {
            None => (x0, x1, y0, y1),
            Some((a, b, c, d)) => (a.min(x0), b.max(x1), c.min(y0), d.max(y1)),
        });
    }

    /// Depth (m along the optical axis) of pixel `i`, `None` when empty.
    pub fn depth(&self, i: usize) -> Option<f32> {
        let z = self.inv_depth[i];
        (z > 0.0).then(|| 1.0 / z)
    }
}

/// Reusable scratch space.
#[derive(Clone, Debug, Default)]
pub struct Rasterizer {
    projected: Vec<[f32; 3]>,
}

impl Rasterizer {
    /// Draws the parts accepted by `include` into `frame` (which must be cleared to the camera's
    /// size), keeping the nearest surface per pixel.
    pub fn draw(
        &mut self,
        camera: &Camera,
        geometry: &SceneGeometry,
        poses: &[Isometry3<f32>],
        include: impl Fn(&Part) -> bool,
        frame: &mut Frame,
    ) {
        let f = camera.focal_px() as f32;
        let (cx, cy) = camera.principal_point();
        let (cx, cy) = (cx as f32, cy as f32);
        let world_to_camera: Isometry3<f32> = camera.pose.inverse().cast();
        let (w, h) = (frame.width as i32, frame.height as i32);
        for (pi, part) in geometry.parts.iter().enumerate() {
            if !include(part) {
                continue;
            }
            let m = world_to_camera * poses[pi];
            self.projected.clear();
            self.projected.extend(part.mesh.vertices.iter().map(|v| {
                let p: Point3<f32> = m * v;
                let d = -p.z;
                if d > NEAR_PLANE {
                    let iz = 1.0 / d;
                    [cx + f * p.x * iz, cy - f * p.y * iz, iz]
                } else {
                    [f32::NAN, f32::NAN, 0.0]
                }
            }));
            let cull = part.mesh.oriented;
            let base = geometry.tri_offset[pi];
            for (ti, t) in part.mesh.triangles.iter().enumerate() {
                let a = self.projected[t[0] as usize];
                let mut b = self.projected[t[1] as usize];
                let mut c = self.projected[t[2] as usize];
                if a[2] == 0.0 || b[2] == 0.0 || c[2] == 0.0 {
                    continue;
                }
                // Signed area in screen space (rows grow downwards): < 0 for faces that wind
                // counter-clockwise seen from the camera, i.e. front faces of outward meshes.
                let mut area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
                if area >= 0.0 {
                    if cull || area == 0.0 {
                        continue;
                    }
                    std::mem::swap(&mut b, &mut c);
                    area = -area;
                }
                let min_x = ceil_i32(a[0].min(b[0]).min(c[0]).max(-1.0));
                let max_x = floor_i32(a[0].max(b[0]).max(c[0]).min(w as f32));
                if min_x > max_x {
                    continue;
                }
                let min_y = ceil_i32(a[1].min(b[1]).min(c[1]).max(-1.0));
                let max_y = floor_i32(a[1].max(b[1]).max(c[1]).min(h as f32));
                let (min_x, max_x) = (min_x.max(0), max_x.min(w - 1));
                let (min_y, max_y) = (min_y.max(0), max_y.min(h - 1));
                if min_x > max_x || min_y > max_y {
                    continue;
                }
                frame.grow_dirty(min_x, max_x, min_y, max_y);
                let inv_area = -1.0 / area;
                // Edge functions e(p) = (q - p0) x (p1 - p0) style, each >= 0 inside.
                let edge = |p0: [f32; 3], p1: [f32; 3]| -> (f32, f32, f32) {
                    // value at (x, y): A x + B y + C
                    let ea = p1[1] - p0[1];
                    let eb = -(p1[0] - p0[0]);
                    (ea, eb, -(ea * p0[0] + eb * p0[1]))
                };
                let e0 = edge(b, c); // weight of a
                let e1 = edge(c, a); // weight of b
                let e2 = edge(a, b); // weight of c
                let tri_id = base + ti as u32;
                for y in min_y..=max_y {
                    let fy = y as f32;
                    let fx = min_x as f32;
                    let mut w0 = e0.0 * fx + e0.1 * fy + e0.2;
                    let mut w1 = e1.0 * fx + e1.1 * fy + e1.2;
                    let mut w2 = e2.0 * fx + e2.1 * fy + e2.2;
                    let row = y as usize * frame.width;
                    for x in min_x..=max_x {
                        if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
                            let iz = (w0 * a[2] + w1 * b[2] + w2 * c[2]) * inv_area;
                            let i = row + x as usize;
                            if iz > frame.inv_depth[i] {
                                frame.inv_depth[i] = iz;
                                frame.triangle[i] = tri_id;
                            }
                        }
                        w0 += e0.0;
                        w1 += e1.0;
                        w2 += e2.0;
                    }
                }
            }
        }
    }
}

/// `ceil` for |x| < 2^31 without a libm call (x86-64 baseline has no SSE4.1 rounding).
#[inline(always)]
fn ceil_i32(x: f32) -> i32 {
    let i = x as i32; // truncates toward zero
    i + ((i as f32) < x) as i32
}

#[inline(always)]
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i - ((i as f32) > x) as i32
}

/// Camera-frame direction scale: pixel `(u, v)` at depth `d` unprojects to
/// `((u - cx) d / f, -(v - cy) d / f, -d)`.
pub fn unproject(camera: &Camera, u: usize, v: usize, depth: f32) -> Point3<f32> {
    let f = camera.focal_px() as f32;
    let (cx, cy) = camera.principal_point();
    Point3::new((u as f32 - cx as f32) * depth / f, -(v as f32 - cy as f32) * depth / f, -depth)
}
