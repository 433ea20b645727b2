//! Colour images of the scene: the same rasteriser, Lambert shading with a key light and a
//! headlight, the goal marker blended on top as a translucent sphere.

use super::camera::Camera;
use super::geometry::{HandGeometry, Label, SceneGeometry};
use super::raster::{Frame, Rasterizer, NO_TRIANGLE};
use crate::error::Result;
use crate::sim::Scene;
use rapier3d::na::{Isometry3, Vector3};
use std::sync::Arc;

/// Background colour (linear RGB).
pub const BACKGROUND: [f32; 3] = [0.86, 0.88, 0.91];
/// Ambient light share.
pub const AMBIENT: f32 = 0.30;
/// Key light (world direction towards the light) share.
pub const KEY: f32 = 0.50;
/// Headlight (from the camera) share.
pub const HEADLIGHT: f32 = 0.20;
/// Opacity of the goal marker in images (upstream alpha 0.125 is hard to see in a video).
pub const MARKER_OPACITY: f32 = 0.45;

/// Renders RGB images; reuses its buffers between calls.
#[derive(Clone, Debug)]
pub struct RgbRenderer {
    pub geometry: Arc<SceneGeometry>,
    raster: Rasterizer,
    frame: Frame,
    marker: Frame,
}

impl RgbRenderer {
    pub fn new(scene: &Scene, hand: HandGeometry) -> Result<Self> {
        Ok(Self::with_geometry(Arc::new(SceneGeometry::from_scene(scene, hand, 0.0, 0.0)?)))
    }

    pub fn with_geometry(geometry: Arc<SceneGeometry>) -> Self {
        RgbRenderer { geometry, raster: Rasterizer::default(), frame: Frame::default(), marker: Frame::default() }
    }

    /// An `height x width x 3` image, row-major, 8-bit sRGB-ish (gamma 2.2).
    pub fn render(&mut self, scene: &Scene, camera: &Camera, show_marker: bool) -> Vec<u8> {
        let g = self.geometry.clone();
        let poses = g.poses(scene);
        self.frame.clear(camera.width, camera.height);
        self.raster.draw(camera, &g, &poses, |p| p.label != Label::Marker, &mut self.frame);
        if show_marker {
            self.marker.clear(camera.width, camera.height);
            self.raster.draw(camera, &g, &poses, |p| p.label == Label::Marker, &mut self.marker);
        }
        let key = Vector3::new(0.3f32, -0.5, 1.0).normalize();
        let view: Vector3<f32> = (camera.pose.rotation * Vector3::z()).cast();
        let mut img = vec![0u8; camera.width * camera.height * 3];
        let rot: Vec<_> = poses.iter().map(|p: &Isometry3<f32>| p.rotation).collect();
        for i in 0..camera.width * camera.height {
            let t = self.frame.triangle[i];
            let mut c = if t == NO_TRIANGLE {
                BACKGROUND
            } else {
                let pi = g.part_of_triangle(t);
                let part = &g.parts[pi];
                let tri = part.mesh.triangles[(t - g.tri_offset[pi]) as usize];
                let a = part.mesh.vertices[tri[0] as usize];
                let b = part.mesh.vertices[tri[1] as usize];
                let cc = part.mesh.vertices[tri[2] as usize];
                let n = rot[pi] * (b - a).cross(&(cc - a));
                let n = n.try_normalize(1e-20).unwrap_or(Vector3::z());
                // Two-sided for open meshes.
                let n = if n.dot(&view) < 0.0 && !part.mesh.closed { -n } else { n };
                let s = AMBIENT + KEY * n.dot(&key).max(0.0) + HEADLIGHT * n.dot(&view).max(0.0);
                [part.colour[0] * s, part.colour[1] * s, part.colour[2] * s]
            };
            if show_marker && self.marker.inv_depth[i] > self.frame.inv_depth[i] {
                let m = g.parts.iter().find(|p| p.label == Label::Marker).map(|p| p.colour).unwrap_or([0.0, 1.0, 0.0]);
                for k in 0..3 {
                    c[k] = c[k] * (1.0 - MARKER_OPACITY) + m[k] * MARKER_OPACITY;
                }
            }
            for k in 0..3 {
                img[3 * i + k] = (c[k].clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0 + 0.5) as u8;
            }
        }
        img
    }
}
