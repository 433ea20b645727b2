//! Pinhole cameras in MuJoCo's convention (the camera looks along its local -z axis, +y is up,
//! +x is right; image rows grow downwards) and the three upstream depth cameras.

use crate::error::{Result, VividexError};
use rapier3d::na::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// A camera: pose in the world (camera-to-world), image size and vertical field of view.
#[derive(Clone, Debug)]
pub struct Camera {
    pub name: String,
    /// Camera-to-world transform, MuJoCo convention (looks along local -z, y up).
    pub pose: Isometry3<f64>,
    pub width: usize,
    pub height: usize,
    /// Vertical field of view (degrees). Upstream: 45.
    pub fovy_deg: f64,
}

/// Upstream depth-image size ([MJ], spec section 5): 256 x 256.
pub const UPSTREAM_RESOLUTION: usize = 256;
/// Upstream vertical field of view (degrees; spec section 5; MuJoCo's default camera fovy).
pub const UPSTREAM_FOVY_DEG: f64 = 45.0;

impl Camera {
    /// A camera at `pos` with orientation `quat` (w, x, y, z), as MJCF `<camera pos quat>`.
    pub fn from_pos_quat(name: &str, pos: [f64; 3], quat_wxyz: [f64; 4], width: usize, height: usize, fovy_deg: f64) -> Result<Self> {
        let q = Quaternion::new(quat_wxyz[0], quat_wxyz[1], quat_wxyz[2], quat_wxyz[3]);
        if !(q.norm() > 1e-9) || !pos.iter().chain(quat_wxyz.iter()).all(|x| x.is_finite()) {
            return Err(VividexError::Value(format!("camera '{name}': pose must be finite with a non-zero quaternion, got pos {pos:?} quat {quat_wxyz:?}")));
        }
        let cam = Camera {
            name: name.to_string(),
            pose: Isometry3::from_parts(Translation3::new(pos[0], pos[1], pos[2]), UnitQuaternion::from_quaternion(q)),
            width,
            height,
            fovy_deg,
        };
        cam.validate()?;
        Ok(cam)
    }

    /// A camera at `eye` looking at `target` with world +z as the up hint.
    pub fn look_at(name: &str, eye: [f64; 3], target: [f64; 3], width: usize, height: usize, fovy_deg: f64) -> Result<Self> {
        let e = Point3::from(eye);
        let t = Point3::from(target);
        let back = e - t; // camera +z points away from the target
        if back.norm() < 1e-9 {
            return Err(VividexError::Value(format!("camera '{name}': eye and target coincide at {eye:?}")));
        }
        let z = back.normalize();
        let up_hint = if z.cross(&Vector3::z()).norm() < 1e-6 { Vector3::y() } else { Vector3::z() };
        let x = up_hint.cross(&z).normalize();
        let y = z.cross(&x);
        let m = rapier3d::na::Matrix3::from_columns(&[x, y, z]);
        let rot = UnitQuaternion::from_matrix(&m);
        let cam = Camera { name: name.to_string(), pose: Isometry3::from_parts(Translation3::from(e.coords), rot), width, height, fovy_deg };
        cam.validate()?;
        Ok(cam)
    }

    /// Checks size and field of view.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 || self.width > 4096 || self.height > 4096 {
            return Err(VividexError::Value(format!(
                "camera '{}': resolution must be between 1 and 4096 pixels per side, got {}x{}",
                self.name, self.width, self.height
            )));
        }
        if !(self.fovy_deg > 1.0 && self.fovy_deg < 170.0) {
            return Err(VividexError::Value(format!("camera '{}': fovy must lie in (1, 170) degrees, got {}", self.name, self.fovy_deg)));
        }
        Ok(())
    }

    /// Focal length in pixels: `(height / 2) / tan(fovy / 2)` (MuJoCo; 309.0 for 256 px at 45 deg).
    pub fn focal_px(&self) -> f64 {
        0.5 * self.height as f64 / (0.5 * self.fovy_deg.to_radians()).tan()
    }

    /// Principal point (pixels; pixel centres at integer coordinates): `((w - 1) / 2, (h - 1) / 2)`.
    pub fn principal_point(&self) -> (f64, f64) {
        (0.5 * (self.width as f64 - 1.0), 0.5 * (self.height as f64 - 1.0))
    }

    /// The same camera with another resolution (focal length follows the height).
    pub fn with_resolution(&self, width: usize, height: usize) -> Self {
        Camera { width, height, ..self.clone() }
    }
}

/// The three upstream depth cameras ([MJ], spec section 5): front at (0, -0.8, 0.8) with euler
/// (0.785, 0, 0); left at (-0.8, 0.1, 0.8) and right at (0.8, 0.1, 0.8) with the quaternions given
/// there; 256 x 256, fovy 45 degrees.
pub fn upstream_cameras() -> Vec<Camera> {
    let front = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.785).quaternion().coords;
    let r = UPSTREAM_RESOLUTION;
    let f = UPSTREAM_FOVY_DEG;
    vec![
        Camera::from_pos_quat("front", [0.0, -0.8, 0.8], [front.w, front.x, front.y, front.z], r, r, f).unwrap(),
        Camera::from_pos_quat("left", [-0.8, 0.1, 0.8], [0.653, 0.271, -0.271, -0.653], r, r, f).unwrap(),
        Camera::from_pos_quat("right", [0.8, 0.1, 0.8], [0.653, 0.271, 0.271, 0.653], r, r, f).unwrap(),
    ]
}

/// The upstream camera called `name` (`front`, `left`, `right`).
pub fn upstream_camera(name: &str) -> Result<Camera> {
    upstream_cameras()
        .into_iter()
        .find(|c| c.name == name)
        .ok_or_else(|| VividexError::unknown("camera", name, &["front", "left", "right"]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upstream_intrinsics_match_the_spec() {
        let c = &upstream_cameras()[0];
        assert!((c.focal_px() - 309.0).abs() < 0.1, "{}", c.focal_px());
        assert_eq!(c.principal_point(), (127.5, 127.5));
    }

    #[test]
    fn upstream_cameras_look_at_the_workspace() {
        for c in upstream_cameras() {
            let eye = c.pose.translation.vector;
            let forward = c.pose.rotation * -Vector3::z();
            // distance of the table centre from the optical axis
            let to_origin = -eye;
            let along = to_origin.dot(&forward);
            let off = (to_origin - forward * along).norm();
            assert!(along > 0.5, "{} looks away ({along})", c.name);
            assert!(off < 0.25, "{} misses the table centre by {off} m", c.name);
            // image up is world up-ish
            assert!((c.pose.rotation * Vector3::y()).z > 0.3, "{} is upside down", c.name);
        }
    }

    #[test]
    fn look_at_points_its_axis_at_the_target() {
        let c = Camera::look_at("x", [0.5, -0.5, 0.6], [0.0, 0.0, 0.1], 64, 48, 50.0).unwrap();
        let f = c.pose.rotation * -Vector3::z();
        let d = (Vector3::new(0.0, 0.0, 0.1) - Vector3::new(0.5, -0.5, 0.6)).normalize();
        assert!((f - d).norm() < 1e-9);
    }

    #[test]
    fn bad_cameras_are_rejected() {
        assert!(Camera::from_pos_quat("a", [0.0; 3], [0.0; 4], 10, 10, 45.0).is_err());
        assert!(Camera::from_pos_quat("a", [0.0; 3], [1.0, 0.0, 0.0, 0.0], 0, 10, 45.0).is_err());
        assert!(Camera::from_pos_quat("a", [0.0; 3], [1.0, 0.0, 0.0, 0.0], 10, 10, 200.0).is_err());
    }
}
