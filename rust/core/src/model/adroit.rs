//! The Adroit hand (30 DoF: ARTx/y/z slides, ARRx/y/z hinges, 24 hand joints).
//!
//! Two sources:
//! * upstream (`<data>/robots/adroit/base.xml` + `actuators.xml`): the hand the ViViDex reference
//!   trajectories were retargeted for;
//! * gymnasium-robotics' `adroit_relocate.xml` with the differences of spec section 9 applied
//!   ([`UPSTREAM_PATCH`]), which yields the upstream hand without the data directory.

use super::mjcf::{self, BodySpec, GeomShape, GeomSpec, MjcfModel};
use super::robot::Robot;
use crate::error::{Result, VividexError};
use rapier3d::na::{UnitQuaternion, Vector3};
use std::path::Path;

/// Root body of the hand in both MJCF copies.
pub const ROOT_BODY: &str = "forearm";

/// Bodies whose world positions the trajectories store in `robot_jpos` (spec section 1).
pub const JPOS_BODIES: [&str; 6] =
    ["palm", "thdistal_point", "ffdistal_point", "mfdistal_point", "rfdistal_point", "lfdistal_point"];

/// The five fingertip bodies (thumb first, as in `robot_jpos[1..]`).
pub const FINGERTIP_BODIES: [&str; 5] =
    ["thdistal_point", "ffdistal_point", "mfdistal_point", "rfdistal_point", "lfdistal_point"];

/// The distal collision capsules whose contacts count as finger contacts (rewards.py).
pub const DISTAL_GEOMS: [&str; 5] = ["C_thdistal", "C_ffdistal", "C_mfdistal", "C_rfdistal", "C_lfdistal"];

/// The 16 `*_point` bodies upstream adds (parent body, point name, offset along z, sphere radius).
/// Source: `robots/adroit/base.xml` of object_sim; absent from gymnasium-robotics' copy.
pub const POINT_BODIES: [(&str, &str, f64, f64); 16] = [
    ("palm", "wrist_point", 0.0, 0.018),
    ("ffknuckle", "ffknuckle_point", 0.0, 0.013),
    ("ffmiddle", "ffmiddle_point", 0.0, 0.01),
    ("ffdistal", "ffdistal_point", 0.024, 0.01),
    ("mfknuckle", "mfknuckle_point", 0.0, 0.013),
    ("mfmiddle", "mfmiddle_point", 0.0, 0.01),
    ("mfdistal", "mfdistal_point", 0.024, 0.01),
    ("rfknuckle", "rfknuckle_point", 0.0, 0.013),
    ("rfmiddle", "rfmiddle_point", 0.0, 0.01),
    ("rfdistal", "rfdistal_point", 0.024, 0.01),
    ("lfknuckle", "lfknuckle_point", 0.0, 0.013),
    ("lfmiddle", "lfmiddle_point", 0.0, 0.01),
    ("lfdistal", "lfdistal_point", 0.024, 0.01),
    ("thbase", "thknuckle_point", 0.0, 0.017),
    ("thmiddle", "thmiddle_point", 0.0, 0.012),
    ("thdistal", "thdistal_point", 0.024, 0.0115),
];

/// Upstream joint ranges and root servos that differ from gymnasium-robotics (spec section 9):
/// `(joint, range, kp)`; gym's `general` arm actuators (gain 500, bias -200) become position servos.
pub const UPSTREAM_PATCH: [(&str, (f64, f64), f64); 8] = [
    ("ARTx", (-0.25, 0.25), 175.0),
    ("ARTy", (-0.2, 0.2), 175.0),
    ("ARTz", (-0.3, 0.5), 175.0),
    ("ARRx", (-1.75, 1.75), 150.0),
    ("ARRy", (-1.75, 1.75), 150.0),
    ("ARRz", (-2.5, 2.5), 150.0),
    ("WRJ1", (-0.524, 0.175), 5.0),
    ("WRJ0", (-0.785, 0.611), 5.0),
];

/// Upstream wrist actuator control ranges (`actuators.xml`).
const WRIST_CTRLRANGE: [(&str, (f64, f64)); 2] = [("WRJ1", (-0.524, 0.175)), ("WRJ0", (-0.79, 0.61))];

/// Loads the upstream hand from a data directory in the object_sim layout.
pub fn load_upstream(data_dir: &Path) -> Result<Robot> {
    let dir = data_dir.join("robots").join("adroit");
    if !dir.is_dir() {
        return Err(VividexError::io(&dir, "Adroit robot directory not found in the data directory".into()));
    }
    let mut model = mjcf::load(&dir.join("base.xml"))?;
    let act = mjcf::load(&dir.join("actuators.xml"))?;
    model.actuators = act.actuators;
    check_hand(&model)?;
    Robot::from_mjcf("adroit", &model, ROOT_BODY)
}

/// Loads gymnasium-robotics' `adroit_relocate.xml` and applies [`UPSTREAM_PATCH`] and
/// [`POINT_BODIES`], giving the upstream hand.
pub fn load_from_gymnasium_robotics(xml: &Path) -> Result<Robot> {
    let mut model = mjcf::load(xml)?;
    check_hand(&model)?;
    apply_upstream_patch(&mut model)?;
    Robot::from_mjcf("adroit", &model, ROOT_BODY)
}

fn check_hand(model: &MjcfModel) -> Result<()> {
    for b in JPOS_BODIES.iter().filter(|b| !b.ends_with("_point")) {
        if model.body_index(b).is_none() {
            return Err(VividexError::format(&model.source, format!("Adroit body '{b}' missing")));
        }
    }
    if model.body_index(ROOT_BODY).is_none() {
        return Err(VividexError::format(&model.source, format!("Adroit root body '{ROOT_BODY}' missing")));
    }
    Ok(())
}

/// Applies the upstream differences to gymnasium-robotics' model (idempotent for point bodies).
pub fn apply_upstream_patch(model: &mut MjcfModel) -> Result<()> {
    for (joint, range, kp) in UPSTREAM_PATCH {
        let mut found = false;
        for b in model.bodies.iter_mut() {
            for j in b.joints.iter_mut().filter(|j| j.name == joint) {
                j.range = Some(range);
                found = true;
            }
        }
        if !found {
            return Err(VividexError::format(&model.source, format!("joint '{joint}' missing")));
        }
        let ctrlrange = WRIST_CTRLRANGE.iter().find(|(n, _)| *n == joint).map(|(_, r)| *r).unwrap_or(range);
        let name = format!("A_{joint}");
        match model.actuators.iter_mut().find(|a| a.joint == joint) {
            Some(a) => {
                a.law = mjcf::ActuatorLaw::Position { kp };
                a.ctrlrange = ctrlrange;
            }
            None => model.actuators.push(mjcf::ActuatorSpec {
                name,
                joint: joint.to_string(),
                ctrlrange,
                law: mjcf::ActuatorLaw::Position { kp },
            }),
        }
    }
    // Remaining `general` finger servos (gain 1, bias -1) are kp 1 position servos already.
    // Sort actuators into joint order, as upstream's actuators.xml lists them.
    let order: Vec<String> = model.joints().iter().map(|(_, j)| j.name.clone()).collect();
    model.actuators.sort_by_key(|a| order.iter().position(|n| *n == a.joint).unwrap_or(usize::MAX));
    for (parent, name, z, radius) in POINT_BODIES {
        if model.body_index(name).is_some() {
            continue;
        }
        let p = model
            .body_index(parent)
            .ok_or_else(|| VividexError::format(&model.source, format!("body '{parent}' missing")))?;
        let body = BodySpec {
            name: name.to_string(),
            parent: Some(p),
            pos: Vector3::new(0.0, 0.0, z),
            quat: UnitQuaternion::identity(),
            joints: vec![],
            inertial: None,
            geoms: vec![point_geom(name, radius)],
            sites: vec![],
        };
        // Insert right after the last descendant-free position that keeps parents first: append.
        model.bodies.push(body);
    }
    // Re-establish tree order (children after parents) by a stable topological sort.
    sort_tree(model);
    Ok(())
}

fn point_geom(name: &str, radius: f64) -> GeomSpec {
    GeomSpec {
        name: name.to_string(),
        class: "main".into(),
        shape: GeomShape::Sphere { radius },
        pos: Vector3::zeros(),
        quat: UnitQuaternion::identity(),
        contype: 0,
        conaffinity: 0,
        friction: 1.0,
        density: 1250.0,
        mass: None,
        group: 0,
        rgba: [1.0, 0.0, 0.0, 0.0],
    }
}

/// Orders bodies depth-first (children right after their parent, in their original order), as an
/// MJCF file would list them.
fn sort_tree(model: &mut MjcfModel) {
    let n = model.bodies.len();
    let mut children: Vec<Vec<usize>> = vec![vec![]; n];
    let mut roots = vec![];
    for (i, b) in model.bodies.iter().enumerate() {
        match b.parent {
            Some(p) => children[p].push(i),
            None => roots.push(i),
        }
    }
    // Upstream places each point body first among its parent's children.
    for c in children.iter_mut() {
        c.sort_by_key(|&i| (!model.bodies[i].name.ends_with("_point"), i));
    }
    let mut order = Vec::with_capacity(n);
    fn visit(i: usize, children: &[Vec<usize>], order: &mut Vec<usize>) {
        order.push(i);
        for &c in &children[i] {
            visit(c, children, order);
        }
    }
    for r in roots {
        visit(r, &children, &mut order);
    }
    let mut new_index = vec![0; n];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new;
    }
    let old = std::mem::take(&mut model.bodies);
    model.bodies = order
        .iter()
        .map(|&i| {
            let mut b = old[i].clone();
            b.parent = b.parent.map(|p| new_index[p]);
            b
        })
        .collect();
}
