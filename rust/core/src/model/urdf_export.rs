//! A kinematics-only URDF of a [`Robot`] (links, joints, limits; no geometry or inertia), for
//! tools that read URDF (the retargeting benchmark runs dex-retargeting / pinocchio on it).
//!
//! Multi-joint MJCF bodies become a chain of links `"<body>__<joint>"`, one joint each; a hinge
//! whose axis passes through `pos` (in the body frame) is written as a joint placed at `pos`
//! followed by a fixed offset `-pos`, so the URDF's forward kinematics equals
//! [`Robot::forward_kinematics`] for the same joint values in the same (qpos) order. Couplings
//! are not written (URDF `mimic` support varies); callers add them their own way.

use super::mjcf::JointKind;
use super::robot::{body_local, Robot};
use rapier3d::na::{Isometry3, Translation3, UnitQuaternion};
use std::fmt::Write;

fn origin(iso: &Isometry3<f64>) -> String {
    let t = iso.translation.vector;
    let (r, p, y) = iso.rotation.euler_angles();
    format!("<origin xyz=\"{:.17e} {:.17e} {:.17e}\" rpy=\"{:.17e} {:.17e} {:.17e}\"/>", t.x, t.y, t.z, r, p, y)
}

/// The URDF text of `robot` (root link `world`).
pub fn kinematic_urdf(robot: &Robot) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\"?>\n<robot name=\"{}\">\n  <link name=\"world\"/>", robot.name);
    for (bi, b) in robot.bodies.iter().enumerate() {
        let mut parent = match b.parent {
            Some(p) => robot.bodies[p].name.clone(),
            None => "world".to_string(),
        };
        let mut pending = if b.parent.is_none() { robot.base * body_local(b) } else { body_local(b) };
        for j in &b.joints {
            let link = format!("{}__{}", b.name, j.name);
            let _ = writeln!(s, "  <link name=\"{link}\"/>");
            let (kind, at, after) = match j.kind {
                JointKind::Hinge => (
                    "revolute",
                    pending * Translation3::from(j.pos),
                    Isometry3::from_parts(Translation3::from(-j.pos), UnitQuaternion::identity()),
                ),
                JointKind::Slide => ("prismatic", pending, Isometry3::identity()),
            };
            let (lo, hi) = j.range.unwrap_or((-1e3, 1e3));
            let a = j.axis.normalize();
            let _ = writeln!(
                s,
                "  <joint name=\"{}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{link}\"/>{}\
                 <axis xyz=\"{:.17e} {:.17e} {:.17e}\"/><limit lower=\"{lo:.17e}\" upper=\"{hi:.17e}\" effort=\"100\" velocity=\"10\"/></joint>",
                j.name,
                origin(&at),
                a.x,
                a.y,
                a.z
            );
            parent = link;
            pending = after;
        }
        let _ = writeln!(s, "  <link name=\"{}\"/>", b.name);
        let _ = writeln!(
            s,
            "  <joint name=\"{}__fixed{bi}\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"{}\"/>{}</joint>",
            b.name,
            b.name,
            origin(&pending)
        );
    }
    s.push_str("</robot>\n");
    s
}
