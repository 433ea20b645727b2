//! Small rotation helpers shared by the model, the tasks and the references (f64, nalgebra).

use rapier3d::na::{Quaternion, UnitQuaternion, Vector3};

/// A unit quaternion from MuJoCo's `w x y z` order (normalised).
pub fn quat_wxyz(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

/// `w x y z` components of a unit quaternion.
pub fn to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// MuJoCo's default `eulerseq="xyz"`: intrinsic rotations, `R = Rx(a) Ry(b) Rz(c)`.
pub fn euler_xyz_intrinsic(a: f64, b: f64, c: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), c)
}

/// Angle between two orientations, in `[0, pi]`.
pub fn rotation_angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

/// A yaw rotation about world z.
pub fn rot_z(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}
