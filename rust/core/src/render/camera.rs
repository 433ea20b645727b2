//! Pinhole cameras in MuJoCo's convention (the camera looks along its local -z axis, +y is up,
//! +x is right; image rows grow downwards), the three upstream depth cameras ([MJ]) and the
//! camera of the SAPIEN scene ([`sapien_cameras`]).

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
        // The columns are orthonormal: take the rotation as it is. (`UnitQuaternion::from_matrix`
        // iterates from the identity and stays there for a half turn about z, e.g. a camera on
        // the +y side looking straight toward -y: that camera saw nothing.)
        let rot = UnitQuaternion::from_rotation_matrix(&rapier3d::na::Rotation3::from_matrix_unchecked(m));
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

/// The named camera: an upstream one ([MJ]: `front`, `left`, `right`) or the SAPIEN scene's
/// (`sapien_front`).
pub fn upstream_camera(name: &str) -> Result<Camera> {
    upstream_cameras()
        .into_iter()
        .chain(sapien_cameras())
        .find(|c| c.name == name)
        .ok_or_else(|| VividexError::unknown("camera", name, &["front", "left", "right", "sapien_front"]))
}

/// Image size of the SAPIEN version's camera (width, height). [SP] spec section 5: 640 x 360.
pub const SAPIEN_RESOLUTION: (usize, usize) = (640, 360);
/// Vertical field of view of the SAPIEN version's camera (degrees). [SP] spec section 5: 42.5.
pub const SAPIEN_FOVY_DEG: f64 = 42.5;
/// Position and look-at target of the SAPIEN scene's camera (m). Ours: the spec gives [SP]'s
/// camera size, field of view and crop box but not its pose. 35 cm beyond the table's x = 0 edge,
/// 0.8 m up, looking down at (0.4, 0.15, 0.1) over the workspace. In image coordinates (fractions
/// of the half width / height from the centre): the [SP] object starts U(0.3, 0.4)^2 and the pour
/// mug (0.40, 0.35) within (-0.41..-0.18, -0.41..-0.21), the banana (0.55, 0.20) at (-0.10,
/// 0.07), the big mug's rim at (-0.05, -0.06), lifts 0.35 m up at most 0.58 high; the UR5 base
/// (0.765, -0.09) at the far end of the table, out of view.
pub const SAPIEN_CAMERA_POS: [f64; 3] = [-0.35, 0.3, 0.8];
pub const SAPIEN_CAMERA_TARGET: [f64; 3] = [0.4, 0.15, 0.1];
/// Crop box of the SAPIEN version's point clouds (min, max corners, m). [SP] spec section 5: x
/// (0, 1.125), y (-0.5, 0.5), z (0.005, 1.0).
pub const SAPIEN_CROP_BOX: ([f64; 3], [f64; 3]) = ([0.0, -0.5, 0.005], [1.125, 0.5, 1.0]);

/// The SAPIEN scene's depth camera ([SP]: one camera, 640 x 360, fovy 42.5 deg; pose ours,
/// [`SAPIEN_CAMERA_POS`]), named `sapien_front`.
pub fn sapien_cameras() -> Vec<Camera> {
    let (w, h) = SAPIEN_RESOLUTION;
    vec![Camera::look_at("sapien_front", SAPIEN_CAMERA_POS, SAPIEN_CAMERA_TARGET, w, h, SAPIEN_FOVY_DEG).unwrap()]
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
    fn look_at_toward_minus_y_is_a_half_turn_not_the_identity() {
        // Regression: `UnitQuaternion::from_matrix` returned the identity for this camera.
        let c = Camera::look_at("x", [0.35, 1.0, 0.6], [0.35, 0.25, 0.05], 64, 36, 42.5).unwrap();
        let f = c.pose.rotation * -Vector3::z();
        let d = (Vector3::new(0.0, -0.75, -0.55)).normalize();
        assert!((f - d).norm() < 1e-9, "{f}");
        assert!((c.pose.rotation * Vector3::y()).z > 0.5);
    }

    #[test]
    fn sapien_camera_sees_the_workspace() {
        let c = &sapien_cameras()[0];
        assert_eq!((c.width, c.height), SAPIEN_RESOLUTION);
        let f = c.pose.rotation * -Vector3::z();
        let eye = c.pose.translation.vector;
        // The SAPIEN tasks' start positions, the big mug's rim and 35 cm lifts project inside the
        // image, 10 % of its size from the edges.
        for p in [[0.3, 0.3, 0.0], [0.4, 0.45, 0.0], [0.40, 0.45, 0.04], [0.55, 0.20, 0.02], [0.33, 0.20, 0.14], [0.45, 0.3, 0.35], [0.4, 0.2, 0.35]] {
            let local = c.pose.inverse() * Point3::from(p);
            assert!(local.z < 0.0, "{p:?} behind the camera");
            let (u, v) = (c.focal_px() * local.x / -local.z, c.focal_px() * local.y / -local.z);
            assert!(u.abs() < 0.4 * c.width as f64 && v.abs() < 0.4 * c.height as f64, "{p:?} at ({u}, {v}) px");
        }
        assert!(f.z < -0.5 && eye.z > 0.5);
    }

    #[test]
    fn bad_cameras_are_rejected() {
        assert!(Camera::from_pos_quat("a", [0.0; 3], [0.0; 4], 10, 10, 45.0).is_err());
        assert!(Camera::from_pos_quat("a", [0.0; 3], [1.0, 0.0, 0.0, 0.0], 0, 10, 45.0).is_err());
        assert!(Camera::from_pos_quat("a", [0.0; 3], [1.0, 0.0, 0.0, 0.0], 10, 10, 200.0).is_err());
    }
}
