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
/// * `"ur5_allegro"`: `<data_dir>/robots/ur5_allegro/ur5_allegro.urdf`. Its URDF loader lands from
///   branch `allegro`; until then this reports it as unavailable. To register it, replace the
///   `"ur5_allegro"` arm by the loader's call, `crate::model::ur5_allegro::load(data_dir)` on that
///   branch (it returns a `Robot` named `"ur5_allegro"`; checked in a trial merge of its commit
///   4abab54: the ur5_allegro test of tests/test_retarget.py then passes).
pub fn load(name: &str, data_dir: Option<&Path>, gym_adroit_xml: Option<&Path>) -> Result<Robot> {
    match name {
        "adroit" => load_robot(data_dir, gym_adroit_xml),
        "ur5_allegro" => Err(VividexError::Value(
            "robot 'ur5_allegro' has no loader in this build yet (URDF loader from branch 'allegro'); \
             register it in vividex_core::retarget::robots::load"
                .into(),
        )),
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
