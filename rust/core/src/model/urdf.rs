//! A URDF reader producing the same body / joint / geom structures as the MJCF reader
//! ([`MjcfModel`]), so that [`Robot::from_mjcf`](super::robot::Robot::from_mjcf) builds robots
//! from either format.
//!
//! Mapping (URDF spec, <http://wiki.ros.org/urdf/XML>):
//! * every `<link>` becomes a body; its pose in the parent body is the `<origin>` of the joint
//!   whose child it is (URDF's joint frame is the child link frame);
//! * `revolute` / `continuous` joints become hinges, `prismatic` joints slides, with the axis in
//!   the child frame through its origin; `fixed` joints give a body without joints (the scene
//!   welds it into its parent link);
//! * `<collision>` elements become geoms (box `size` is full extents, cylinder `length` full
//!   length, meshes keep their file relative to the URDF and their `scale`); `<visual>` is ignored;
//! * `<inertial>` is diagonalised into principal axes (MuJoCo's `diaginertia` + frame).
//!
//! Bodies are emitted depth first from the root link, children in joint declaration order, which
//! is the joint order SAPIEN and pinocchio use for a serial arm + hand tree.

use super::mjcf::{BodySpec, GeomShape, GeomSpec, Inertial, JointKind, JointSpec, MjcfModel};
use crate::error::{Result, VividexError};
use rapier3d::na::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// URDF `rpy` (fixed axes x, y, z = `Rz(y) Ry(p) Rx(r)`).
pub fn rpy_to_quat(r: f64, p: f64, y: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), y)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), p)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r)
}

struct RawJoint {
    name: String,
    kind: Option<JointKind>,
    parent: String,
    child: String,
    pos: Vector3<f64>,
    quat: UnitQuaternion<f64>,
    axis: Vector3<f64>,
    range: Option<(f64, f64)>,
    damping: f64,
}

fn numbers(path: &Path, what: &str, s: &str, n: usize) -> Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|t| t.parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| VividexError::format(path, format!("{what}: '{s}' is not a list of numbers")))?;
    if v.len() != n {
        return Err(VividexError::format(path, format!("{what}: needs {n} numbers, got '{s}'")));
    }
    Ok(v)
}

fn origin(path: &Path, what: &str, node: Option<roxmltree::Node>) -> Result<(Vector3<f64>, UnitQuaternion<f64>)> {
    let Some(o) = node else { return Ok((Vector3::zeros(), UnitQuaternion::identity())) };
    let xyz = match o.attribute("xyz") {
        Some(s) => numbers(path, &format!("{what} origin xyz"), s, 3)?,
        None => vec![0.0; 3],
    };
    let rpy = match o.attribute("rpy") {
        Some(s) => numbers(path, &format!("{what} origin rpy"), s, 3)?,
        None => vec![0.0; 3],
    };
    Ok((Vector3::new(xyz[0], xyz[1], xyz[2]), rpy_to_quat(rpy[0], rpy[1], rpy[2])))
}

fn child<'a>(node: roxmltree::Node<'a, 'a>, tag: &str) -> Option<roxmltree::Node<'a, 'a>> {
    node.children().find(|c| c.is_element() && c.tag_name().name() == tag)
}

fn scalar(path: &Path, what: &str, node: roxmltree::Node, key: &str) -> Result<f64> {
    let s = node
        .attribute(key)
        .ok_or_else(|| VividexError::format(path, format!("{what}: missing attribute '{key}'")))?;
    s.trim().parse::<f64>().map_err(|_| VividexError::format(path, format!("{what}: {key}='{s}' is not a number")))
}

/// Principal inertia and frame of a symmetric inertia matrix (rotation made proper).
fn principal(m: Matrix3<f64>) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let eig = m.symmetric_eigen();
    let mut r = eig.eigenvectors;
    if r.determinant() < 0.0 {
        r.column_mut(2).neg_mut();
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    (eig.eigenvalues.map(|x| x.max(0.0)), rot)
}

fn parse_link(path: &Path, dir: &Path, link: roxmltree::Node) -> Result<BodySpec> {
    let name = link.attribute("name").unwrap_or_default().to_string();
    let mut geoms = vec![];
    for (k, c) in link.children().filter(|c| c.is_element() && c.tag_name().name() == "collision").enumerate() {
        let what = format!("link {name} collision {k}");
        let (pos, quat) = origin(path, &what, child(c, "origin"))?;
        let g = child(c, "geometry")
            .and_then(|g| g.children().find(|e| e.is_element()))
            .ok_or_else(|| VividexError::format(path, format!("{what}: no geometry")))?;
        let shape = match g.tag_name().name() {
            "box" => {
                let s = numbers(path, &format!("{what} box size"), g.attribute("size").unwrap_or(""), 3)?;
                GeomShape::Box { half_extents: Vector3::new(s[0], s[1], s[2]) * 0.5 }
            }
            "sphere" => GeomShape::Sphere { radius: scalar(path, &what, g, "radius")? },
            "cylinder" => GeomShape::Cylinder {
                radius: scalar(path, &what, g, "radius")?,
                half_length: 0.5 * scalar(path, &what, g, "length")?,
            },
            "mesh" => {
                let file = g
                    .attribute("filename")
                    .ok_or_else(|| VividexError::format(path, format!("{what}: mesh without filename")))?;
                let file = file.strip_prefix("package://").unwrap_or(file);
                let scale = match g.attribute("scale") {
                    Some(s) => {
                        let v = numbers(path, &format!("{what} mesh scale"), s, 3)?;
                        Vector3::new(v[0], v[1], v[2])
                    }
                    None => Vector3::new(1.0, 1.0, 1.0),
                };
                GeomShape::Mesh { name: file.to_string(), file: dir.join(file), scale }
            }
            other => return Err(VividexError::format(path, format!("{what}: unsupported geometry <{other}>"))),
        };
        geoms.push(GeomSpec {
            name: format!("{name}_collision_{k}"),
            class: String::new(),
            shape,
            pos,
            quat,
            contype: 1,
            conaffinity: 1,
            friction: 1.0,
            density: 1000.0,
            mass: None,
            group: 3,
            rgba: [0.5, 0.5, 0.5, 1.0],
        });
    }
    let inertial = match child(link, "inertial") {
        None => None,
        Some(i) => {
            let what = format!("link {name} inertial");
            let (pos, quat) = origin(path, &what, child(i, "origin"))?;
            let mass = match child(i, "mass") {
                Some(m) => scalar(path, &what, m, "value")?,
                None => 0.0,
            };
            let m = match child(i, "inertia") {
                Some(t) => {
                    let g = |k: &str| -> Result<f64> {
                        if t.attribute(k).is_some() {
                            scalar(path, &what, t, k)
                        } else {
                            Ok(0.0)
                        }
                    };
                    let (xx, xy, xz, yy, yz, zz) = (g("ixx")?, g("ixy")?, g("ixz")?, g("iyy")?, g("iyz")?, g("izz")?);
                    Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
                }
                None => Matrix3::zeros(),
            };
            let (diag, frame) = principal(m);
            Some(Inertial { pos, quat: quat * frame, mass, diaginertia: diag })
        }
    };
    Ok(BodySpec {
        name,
        parent: None,
        pos: Vector3::zeros(),
        quat: UnitQuaternion::identity(),
        joints: vec![],
        inertial,
        geoms,
        sites: vec![],
    })
}

/// Reads a URDF file into the MJCF structures (bodies in depth-first order from the root link).
pub fn load(path: &Path) -> Result<MjcfModel> {
    let text = std::fs::read_to_string(path).map_err(|e| VividexError::io(path, format!("cannot read URDF file: {e}")))?;
    let doc =
        roxmltree::Document::parse(&text).map_err(|e| VividexError::format(path, format!("malformed XML: {e}")))?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(VividexError::format(path, format!("root element is <{}>, expected <robot>", robot.tag_name().name())));
    }
    let dir: PathBuf = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut links: HashMap<String, BodySpec> = HashMap::new();
    let mut link_order: Vec<String> = vec![];
    let mut joints: Vec<RawJoint> = vec![];
    for node in robot.children().filter(|c| c.is_element()) {
        match node.tag_name().name() {
            "link" => {
                let b = parse_link(path, &dir, node)?;
                link_order.push(b.name.clone());
                links.insert(b.name.clone(), b);
            }
            "joint" => {
                let name = node.attribute("name").unwrap_or_default().to_string();
                let what = format!("joint {name}");
                let ty = node.attribute("type").unwrap_or("");
                let kind = match ty {
                    "revolute" | "continuous" => Some(JointKind::Hinge),
                    "prismatic" => Some(JointKind::Slide),
                    "fixed" => None,
                    other => return Err(VividexError::format(path, format!("{what}: unsupported type '{other}'"))),
                };
                let link_of = |tag: &str| -> Result<String> {
                    child(node, tag)
                        .and_then(|c| c.attribute("link"))
                        .map(str::to_string)
                        .ok_or_else(|| VividexError::format(path, format!("{what}: missing <{tag} link=...>")))
                };
                let (pos, quat) = origin(path, &what, child(node, "origin"))?;
                let axis = match child(node, "axis").and_then(|a| a.attribute("xyz")) {
                    Some(s) => {
                        let v = numbers(path, &format!("{what} axis"), s, 3)?;
                        let a = Vector3::new(v[0], v[1], v[2]);
                        if a.norm() < 1e-12 {
                            return Err(VividexError::format(path, format!("{what}: zero axis")));
                        }
                        a.normalize()
                    }
                    None => Vector3::x(),
                };
                let range = match (ty, child(node, "limit")) {
                    ("revolute" | "prismatic", Some(l)) => Some((scalar(path, &what, l, "lower")?, scalar(path, &what, l, "upper")?)),
                    ("revolute" | "prismatic", None) => {
                        return Err(VividexError::format(path, format!("{what}: {ty} joint without <limit>")))
                    }
                    _ => None,
                };
                let damping = match child(node, "dynamics") {
                    Some(d) if d.attribute("damping").is_some() => scalar(path, &what, d, "damping")?,
                    _ => 0.0,
                };
                joints.push(RawJoint {
                    name,
                    kind,
                    parent: link_of("parent")?,
                    child: link_of("child")?,
                    pos,
                    quat,
                    axis,
                    range,
                    damping,
                });
            }
            _ => {}
        }
    }
    for j in &joints {
        for l in [&j.parent, &j.child] {
            if !links.contains_key(l) {
                return Err(VividexError::format(path, format!("joint {} refers to unknown link '{l}'", j.name)));
            }
        }
    }
    let is_child: std::collections::HashSet<&str> = joints.iter().map(|j| j.child.as_str()).collect();
    let roots: Vec<&String> = link_order.iter().filter(|l| !is_child.contains(l.as_str())).collect();
    if roots.len() != 1 {
        return Err(VividexError::format(path, format!("expected one root link, found {:?}", roots)));
    }
    let mut model = MjcfModel { source: path.to_path_buf(), ..Default::default() };
    // Depth first, children in joint declaration order.
    let mut stack: Vec<(String, Option<usize>, Option<usize>)> = vec![(roots[0].clone(), None, None)];
    while let Some((link, parent, joint)) = stack.pop() {
        let mut body = links.remove(&link).ok_or_else(|| {
            VividexError::format(path, format!("link '{link}' is reached twice (the joints do not form a tree)"))
        })?;
        body.parent = parent;
        if let Some(ji) = joint {
            let j = &joints[ji];
            body.pos = j.pos;
            body.quat = j.quat;
            if let Some(kind) = j.kind {
                body.joints.push(JointSpec {
                    name: j.name.clone(),
                    kind,
                    axis: j.axis,
                    pos: Vector3::zeros(),
                    range: j.range,
                    damping: j.damping,
                    armature: 0.0,
                    frictionloss: 0.0,
                });
            }
        }
        let index = model.bodies.len();
        model.bodies.push(body);
        let kids: Vec<usize> = joints.iter().enumerate().filter(|(_, j)| j.parent == link).map(|(i, _)| i).collect();
        for &ji in kids.iter().rev() {
            stack.push((joints[ji].child.clone(), Some(index), Some(ji)));
        }
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_is_fixed_axis_xyz() {
        // A point on x, rolled about x does nothing, yawed pi/2 about z goes to y.
        let q = rpy_to_quat(0.3, 0.0, std::f64::consts::FRAC_PI_2);
        let p = q * Vector3::x();
        assert!((p - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn principal_axes_reproduce_the_matrix() {
        let m = Matrix3::new(7.956e-05, 1.719e-05, 8.758e-06, 1.719e-05, 2.470e-05, 2.413e-05, 8.758e-06, 2.413e-05, 7.956e-05);
        let (d, q) = principal(m);
        let r = q.to_rotation_matrix();
        let back = r.matrix() * Matrix3::from_diagonal(&d) * r.matrix().transpose();
        assert!((back - m).norm() < 1e-12, "{back} vs {m}");
    }
}
