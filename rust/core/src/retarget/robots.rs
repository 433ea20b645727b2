//! The robots retargeting knows, by name. **This is the one place a new robot is registered**:
//! add an arm to [`load`] (its loader), to [`jpos_bodies`] (what its trajectories store in
//! `robot_jpos`) and a table to [`super::correspondence::hand_table`].

use crate::error::{Result, VividexError};
use crate::model::adroit;
use crate::model::robot::Robot;
use crate::tasks::builder::load_robot;
use std::path::Path;

/// Robot names accepted by the retargeting and kinematics APIs.
pub const ROBOT_NAMES: [&str; 2] = ["adroit", "ur5_allegro"];

/// Bodies of the UR5 + Allegro robot stored in its trajectories' `robot_jpos` (palm + 4
/// fingertips, thumb first as for Adroit); names from `robots/ur5_allegro/ur5_allegro.urdf`.
pub const UR5_ALLEGRO_JPOS_BODIES: [&str; 5] = [
    "right_gripper_palm_link",
    "right_gripper_link_15_tip",
    "right_gripper_link_03_tip",
    "right_gripper_link_07_tip",
    "right_gripper_link_11_tip",
];

/// Loads the robot called `name`.
///
/// * `"adroit"`: the upstream hand from `data_dir`, else gymnasium-robotics' `adroit_relocate.xml`
///   (`gym_adroit_xml`) patched (the same loader as the environments).
/// * `"ur5_allegro"`: [`crate::model::ur5_allegro::load`] (`<data_dir>/robots/ur5_allegro/ur5_allegro.urdf`,
///   the data dir is needed: without it this is a `FileNotFoundError`).
pub fn load(name: &str, data_dir: Option<&Path>, gym_adroit_xml: Option<&Path>) -> Result<Robot> {
    match name {
        "adroit" => load_robot(data_dir, gym_adroit_xml),
        "ur5_allegro" => crate::model::ur5_allegro::load(data_dir),
        other => Err(VividexError::unknown("robot", other, &ROBOT_NAMES)),
    }
}

/// Bodies whose world positions a trajectory of robot `name` stores in `robot_jpos`, in order.
pub fn jpos_bodies(name: &str) -> Result<Vec<String>> {
    let names: &[&str] = match name {
        "adroit" => &adroit::JPOS_BODIES,
        "ur5_allegro" => &UR5_ALLEGRO_JPOS_BODIES,
        other => return Err(VividexError::unknown("robot", other, &ROBOT_NAMES)),
    };
    Ok(names.iter().map(|s| s.to_string()).collect())
}
