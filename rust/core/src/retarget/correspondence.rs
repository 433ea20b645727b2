//! Human-to-robot keypoint correspondence, one table per hand.
//!
//! Human keypoints are in the MANO 21-joint order that DexYCB's `joint_3d` uses:
//!
//! | index | joint | index | joint | index | joint | index | joint | index | joint |
//! |---|---|---|---|---|---|---|---|---|---|
//! | 0 | wrist | 1 | thumb CMC | 5 | index MCP | 9 | middle MCP | 13 | ring MCP |
//! |   |       | 2 | thumb MCP | 6 | index PIP | 10 | middle PIP | 14 | ring PIP |
//! |   |       | 3 | thumb IP  | 7 | index DIP | 11 | middle DIP | 15 | ring DIP |
//! |   |       | 4 | thumb tip | 8 | index tip | 12 | middle tip | 16 | ring tip |
//!
//! and 17..20 little MCP, PIP, DIP, tip. The paper's Eq. 1 uses the wrist, the five fingertips and
//! the middle phalanges. A robot "middle" keypoint is the origin of its middle phalanx body (the
//! PIP joint), so it pairs with the human PIP; the thumb's middle body (Adroit `thmiddle`, whose
//! origin is the thumb MCP) pairs with the human thumb MCP.
//!
//! **Adroit** (`adroit`, 11 keypoints): the `*_point` bodies of upstream `base.xml`.
//!
//! | MANO | Adroit body | MANO | Adroit body |
//! |---|---|---|---|
//! | 0 wrist | `wrist_point` (palm origin) | | |
//! | 4 thumb tip | `thdistal_point` | 2 thumb MCP | `thmiddle_point` |
//! | 8 index tip | `ffdistal_point` | 6 index PIP | `ffmiddle_point` |
//! | 12 middle tip | `mfdistal_point` | 10 middle PIP | `mfmiddle_point` |
//! | 16 ring tip | `rfdistal_point` | 14 ring PIP | `rfmiddle_point` |
//! | 20 little tip | `lfdistal_point` | 18 little PIP | `lfmiddle_point` |
//!
//! **Allegro on UR5** (`ur5_allegro`, 9 keypoints; four fingers, the human little finger is
//! dropped; Allegro finger order index 0-3, middle 4-7, ring 8-11, thumb 12-15; link names of
//! `ur5_allegro.urdf`):
//!
//! | MANO | Allegro link | MANO | Allegro link |
//! |---|---|---|---|
//! | 0 wrist | `right_gripper_palm_link` | | |
//! | 4 thumb tip | `right_gripper_link_15_tip` | 2 thumb MCP | `right_gripper_link_14` |
//! | 8 index tip | `right_gripper_link_03_tip` | 6 index PIP | `right_gripper_link_02` |
//! | 12 middle tip | `right_gripper_link_07_tip` | 10 middle PIP | `right_gripper_link_06` |
//! | 16 ring tip | `right_gripper_link_11_tip` | 14 ring PIP | `right_gripper_link_10` |

use super::robots::ROBOT_NAMES;
use crate::error::{Result, VividexError};

/// Number of MANO / DexYCB hand joints.
pub const MANO_JOINTS: usize = 21;

/// `(MANO index, robot body)` pairs of the Adroit hand.
pub const ADROIT: [(usize, &str); 11] = [
    (0, "wrist_point"),
    (4, "thdistal_point"),
    (8, "ffdistal_point"),
    (12, "mfdistal_point"),
    (16, "rfdistal_point"),
    (20, "lfdistal_point"),
    (2, "thmiddle_point"),
    (6, "ffmiddle_point"),
    (10, "mfmiddle_point"),
    (14, "rfmiddle_point"),
    (18, "lfmiddle_point"),
];

/// `(MANO index, robot link)` pairs of the Allegro hand on the UR5 arm.
pub const UR5_ALLEGRO: [(usize, &str); 9] = [
    (0, "right_gripper_palm_link"),
    (4, "right_gripper_link_15_tip"),
    (8, "right_gripper_link_03_tip"),
    (12, "right_gripper_link_07_tip"),
    (16, "right_gripper_link_11_tip"),
    (2, "right_gripper_link_14"),
    (6, "right_gripper_link_02"),
    (10, "right_gripper_link_06"),
    (14, "right_gripper_link_10"),
];

/// The correspondence table of robot `name`.
pub fn hand_table(name: &str) -> Result<&'static [(usize, &'static str)]> {
    match name {
        "adroit" => Ok(&ADROIT),
        "ur5_allegro" => Ok(&UR5_ALLEGRO),
        other => Err(VividexError::unknown("robot", other, &ROBOT_NAMES)),
    }
}
