//! Helpers shared by the integration tests (each test file is its own crate and includes this
//! module with `mod common;`).

use std::path::PathBuf;

/// The real data directory: `$VIVIDEX_DATA`, else `../shared/vividex-data` beside the checkout;
/// `None` when it is not there (the tests that need it then skip).
pub fn data_dir() -> Option<PathBuf> {
    let p = std::env::var("VIVIDEX_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/vividex-data")));
    p.is_dir().then_some(p)
}

/// Lowest world z over the robot's arm hulls (`GeomShape::Convex`) and the link it belongs to,
/// for body world poses `poses` (forward kinematics or a scene's); the fixed base, which stands on
/// the table, is left out.
#[allow(dead_code)]
pub fn lowest_arm_hull_point(
    robot: &vividex_core::model::robot::Robot,
    poses: &[rapier3d::na::Isometry3<f64>],
) -> (f64, String) {
    use rapier3d::na::{Isometry3, Translation3};
    use vividex_core::model::mjcf::GeomShape;
    let mut lowest = (f64::INFINITY, String::new());
    for (bi, b) in robot.bodies.iter().enumerate().filter(|(_, b)| b.name != "right_base_link_inertia") {
        for g in &b.geoms {
            if let GeomShape::Convex { points, .. } = &g.shape {
                let iso = poses[bi] * Isometry3::from_parts(Translation3::from(g.pos), g.quat);
                for p in points.iter() {
                    let z = (iso * p).z;
                    if z < lowest.0 {
                        lowest = (z, b.name.clone());
                    }
                }
            }
        }
    }
    lowest
}
