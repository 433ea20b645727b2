//! A MuJoCo MJCF reader for the subset the Adroit hand and the YCB objects use.
//!
//! Supported: `<include>` anywhere (also inside a body, as gymnasium-robotics does), `<mujocoinclude>`
//! roots, `<compiler meshdir angle>`, nested `<default>` classes with `class`/`childclass`
//! resolution, bodies with `pos`/`quat`/`euler` (intrinsic xyz, MuJoCo's default), hinge and slide
//! joints, `<inertial>`, geoms (sphere, capsule, box, cylinder, mesh, plane), fixed tendons,
//! `position` and `general` actuators and mesh assets. Everything else is ignored.

use crate::error::{Result, VividexError};
use crate::math::{euler_xyz_intrinsic, quat_wxyz};
use rapier3d::na::{Point3, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Kind of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about `axis` through `pos`.
    Hinge,
    /// Translation along `axis`.
    Slide,
}

/// One joint of a body, in the body frame.
#[derive(Clone, Debug)]
pub struct JointSpec {
    pub name: String,
    pub kind: JointKind,
    pub axis: Vector3<f64>,
    pub pos: Vector3<f64>,
    /// `None` when the joint is not limited.
    pub range: Option<(f64, f64)>,
    pub damping: f64,
    pub armature: f64,
    pub frictionloss: f64,
}

/// Shape of a geom.
#[derive(Clone, Debug)]
pub enum GeomShape {
    Sphere { radius: f64 },
    /// Capsule along the geom's local z axis.
    Capsule { radius: f64, half_length: f64 },
    Box { half_extents: Vector3<f64> },
    Cylinder { radius: f64, half_length: f64 },
    Mesh { name: String, file: PathBuf, scale: Vector3<f64> },
    /// Convex polyhedron: the hull of `points` (geom frame), e.g. a collision mesh reduced to its
    /// hull once at load (the UR5 links, [`crate::model::ur5_allegro`]).
    Convex { name: String, points: Arc<Vec<Point3<f64>>> },
    Plane,
}

/// One geom, in its body frame.
#[derive(Clone, Debug)]
pub struct GeomSpec {
    pub name: String,
    pub class: String,
    pub shape: GeomShape,
    pub pos: Vector3<f64>,
    pub quat: UnitQuaternion<f64>,
    pub contype: u32,
    pub conaffinity: u32,
    pub friction: f64,
    pub density: f64,
    pub mass: Option<f64>,
    pub group: i32,
    pub rgba: [f32; 4],
}

impl GeomSpec {
    /// Whether the geom takes part in any collision.
    pub fn collides(&self) -> bool {
        self.contype != 0 || self.conaffinity != 0
    }
}

/// Mass properties of a body (`<inertial>`).
#[derive(Clone, Debug)]
pub struct Inertial {
    pub pos: Vector3<f64>,
    pub quat: UnitQuaternion<f64>,
    pub mass: f64,
    pub diaginertia: Vector3<f64>,
}

/// A body of the kinematic tree.
#[derive(Clone, Debug)]
pub struct BodySpec {
    pub name: String,
    /// Index of the parent body in [`MjcfModel::bodies`]; `None` for children of the world.
    pub parent: Option<usize>,
    pub pos: Vector3<f64>,
    pub quat: UnitQuaternion<f64>,
    pub joints: Vec<JointSpec>,
    pub inertial: Option<Inertial>,
    pub geoms: Vec<GeomSpec>,
    /// Sites by name, position in the body frame.
    pub sites: Vec<(String, Vector3<f64>)>,
}

/// A fixed tendon: `sum coef_i q_i` kept within `range`.
#[derive(Clone, Debug)]
pub struct TendonSpec {
    pub name: String,
    pub terms: Vec<(String, f64)>,
    pub range: Option<(f64, f64)>,
}

/// The gain law of an actuator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActuatorLaw {
    /// `force = kp (ctrl - q)`.
    Position { kp: f64 },
    /// `force = gain ctrl + bias1 q` (MuJoCo `general`, affine bias, `biasprm = (0, bias1, 0)`).
    General { gain: f64, bias1: f64 },
}

/// An actuator on one joint.
#[derive(Clone, Debug)]
pub struct ActuatorSpec {
    pub name: String,
    pub joint: String,
    pub ctrlrange: (f64, f64),
    pub law: ActuatorLaw,
}

/// The parsed model.
#[derive(Clone, Debug, Default)]
pub struct MjcfModel {
    pub bodies: Vec<BodySpec>,
    /// Geoms attached to the world body.
    pub world_geoms: Vec<GeomSpec>,
    pub tendons: Vec<TendonSpec>,
    pub actuators: Vec<ActuatorSpec>,
    /// The file the model was read from.
    pub source: PathBuf,
}

impl MjcfModel {
    /// Index of the body called `name`.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// All joints in tree order, with the index of their body.
    pub fn joints(&self) -> Vec<(usize, &JointSpec)> {
        self.bodies.iter().enumerate().flat_map(|(i, b)| b.joints.iter().map(move |j| (i, j))).collect()
    }
}

type Attrs = HashMap<String, String>;

#[derive(Default)]
struct DefaultClass {
    parent: Option<String>,
    /// element name -> attributes
    elements: HashMap<String, Attrs>,
}

struct Parser {
    classes: HashMap<String, DefaultClass>,
    meshes: HashMap<String, (PathBuf, Vector3<f64>)>,
    meshdir: Option<PathBuf>,
    main_dir: PathBuf,
    model: MjcfModel,
    /// Pending bodies whose elements are parsed after defaults are known.
    deferred: Vec<Deferred>,
}

/// Elements collected in a first pass (defaults and assets may come after the worldbody).
enum Deferred {
    World(XmlNode),
    Tendon(XmlNode),
    Actuator(XmlNode),
}

/// An owned XML tree (includes are spliced in while reading).
#[derive(Clone, Debug)]
struct XmlNode {
    tag: String,
    attrs: Attrs,
    children: Vec<XmlNode>,
    /// Directory of the file this element came from.
    dir: PathBuf,
}

fn read_tree(path: &Path) -> Result<XmlNode> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| VividexError::io(path, format!("cannot read MJCF file: {e}")))?;
    let doc = roxmltree::Document::parse(&text)
        .map_err(|e| VividexError::format(path, format!("malformed XML: {e}")))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    convert(doc.root_element(), &dir)
}

fn convert(node: roxmltree::Node, dir: &Path) -> Result<XmlNode> {
    let mut children = Vec::new();
    for child in node.children().filter(|c| c.is_element()) {
        if child.tag_name().name() == "include" {
            let file = child.attribute("file").ok_or_else(|| {
                VividexError::format(dir, "<include> without a file attribute".to_string())
            })?;
            let path = dir.join(file);
            let sub = read_tree(&path)?;
            // An included root (<mujoco> or <mujocoinclude>) contributes its children.
            children.extend(sub.children);
        } else {
            children.push(convert(child, dir)?);
        }
    }
    Ok(XmlNode {
        tag: node.tag_name().name().to_string(),
        attrs: node.attributes().map(|a| (a.name().to_string(), a.value().to_string())).collect(),
        children,
        dir: dir.to_path_buf(),
    })
}

fn floats(path: &Path, key: &str, s: &str) -> Result<Vec<f64>> {
    s.split_whitespace()
        .map(|t| {
            t.parse::<f64>().map_err(|_| {
                VividexError::format(path, format!("attribute {key}: '{s}' is not a list of numbers"))
            })
        })
        .collect()
}

impl Parser {
    fn attr(&self, node: &XmlNode, class: &str, key: &str) -> Option<String> {
        if let Some(v) = node.attrs.get(key) {
            return Some(v.clone());
        }
        let mut current = Some(class.to_string());
        while let Some(c) = current {
            let cls = self.classes.get(&c)?;
            if let Some(v) = cls.elements.get(&node.tag).and_then(|a| a.get(key)) {
                return Some(v.clone());
            }
            current = cls.parent.clone();
        }
        None
    }

    fn f(&self, node: &XmlNode, class: &str, key: &str) -> Result<Option<Vec<f64>>> {
        match self.attr(node, class, key) {
            Some(s) => Ok(Some(floats(&self.model.source, key, &s)?)),
            None => Ok(None),
        }
    }

    fn vec3(&self, node: &XmlNode, class: &str, key: &str, default: [f64; 3]) -> Result<Vector3<f64>> {
        match self.f(node, class, key)? {
            Some(v) if v.len() >= 3 => Ok(Vector3::new(v[0], v[1], v[2])),
            Some(v) => Err(VividexError::format(
                &self.model.source,
                format!("<{}> attribute {key} needs 3 numbers, got {}", node.tag, v.len()),
            )),
            None => Ok(Vector3::from(default)),
        }
    }

    fn scalar(&self, node: &XmlNode, class: &str, key: &str, default: f64) -> Result<f64> {
        Ok(self.f(node, class, key)?.and_then(|v| v.first().copied()).unwrap_or(default))
    }

    fn orientation(&self, node: &XmlNode, class: &str) -> Result<UnitQuaternion<f64>> {
        if let Some(q) = self.f(node, class, "quat")? {
            if q.len() != 4 {
                return Err(VividexError::format(&self.model.source, "quat needs 4 numbers".into()));
            }
            return Ok(quat_wxyz([q[0], q[1], q[2], q[3]]));
        }
        if let Some(e) = self.f(node, class, "euler")? {
            if e.len() != 3 {
                return Err(VividexError::format(&self.model.source, "euler needs 3 numbers".into()));
            }
            return Ok(euler_xyz_intrinsic(e[0], e[1], e[2]));
        }
        Ok(UnitQuaternion::identity())
    }

    fn collect_defaults(&mut self, node: &XmlNode, parent: Option<String>) {
        let name = node.attrs.get("class").cloned().unwrap_or_else(|| "main".to_string());
        let entry = self.classes.entry(name.clone()).or_default();
        if entry.parent.is_none() && name != "main" {
            entry.parent = parent.clone().or_else(|| Some("main".to_string()));
        }
        for child in &node.children {
            if child.tag == "default" {
                self.collect_defaults(child, Some(name.clone()));
            } else {
                let entry = self.classes.get_mut(&name).unwrap();
                let attrs = entry.elements.entry(child.tag.clone()).or_default();
                for (k, v) in &child.attrs {
                    attrs.insert(k.clone(), v.clone());
                }
            }
        }
    }

    fn first_pass(&mut self, node: &XmlNode) {
        for child in &node.children {
            match child.tag.as_str() {
                "compiler" => {
                    if let Some(m) = child.attrs.get("meshdir") {
                        self.meshdir = Some(child.dir.join(m));
                    }
                }
                "default" => self.collect_defaults(child, None),
                "asset" => {
                    for a in child.children.iter().filter(|a| a.tag == "mesh") {
                        if let Some(file) = a.attrs.get("file") {
                            let name = a.attrs.get("name").cloned().unwrap_or_else(|| {
                                Path::new(file).file_stem().unwrap_or_default().to_string_lossy().into()
                            });
                            let base = match &self.meshdir {
                                Some(d) => d.clone(),
                                None => a.dir.clone(),
                            };
                            let mut path = base.join(file);
                            if !path.exists() && self.main_dir.join(file).exists() {
                                path = self.main_dir.join(file);
                            }
                            // `scale` may come from a default class (gymnasium-robotics'
                            // adroit_assets.xml: `<default><mesh scale="0.001 ..."/>`).
                            let class = a.attrs.get("class").cloned().unwrap_or_else(|| "main".into());
                            let scale = self
                                .attr(a, &class, "scale")
                                .as_deref()
                                .and_then(|s| floats(&self.model.source, "scale", s).ok())
                                .filter(|v| v.len() == 3)
                                .map(|v| Vector3::new(v[0], v[1], v[2]))
                                .unwrap_or(Vector3::new(1.0, 1.0, 1.0));
                            self.meshes.insert(name, (path, scale));
                        }
                    }
                }
                "worldbody" => self.deferred.push(Deferred::World(child.clone())),
                "tendon" => self.deferred.push(Deferred::Tendon(child.clone())),
                "actuator" => self.deferred.push(Deferred::Actuator(child.clone())),
                _ => {}
            }
        }
    }

    fn class_of(&self, node: &XmlNode, inherited: &str) -> String {
        node.attrs.get("class").cloned().unwrap_or_else(|| inherited.to_string())
    }

    fn parse_geom(&self, node: &XmlNode, childclass: &str) -> Result<GeomSpec> {
        let class = self.class_of(node, childclass);
        let ty = self.attr(node, &class, "type").unwrap_or_else(|| "sphere".to_string());
        let size = self.f(node, &class, "size")?.unwrap_or_default();
        let s = |i: usize| size.get(i).copied().unwrap_or(0.0);
        let mut pos = self.vec3(node, &class, "pos", [0.0; 3])?;
        let mut quat = self.orientation(node, &class)?;
        let mut shape = match ty.as_str() {
            "sphere" => GeomShape::Sphere { radius: s(0) },
            "capsule" => GeomShape::Capsule { radius: s(0), half_length: s(1) },
            "box" => GeomShape::Box { half_extents: Vector3::new(s(0), s(1), s(2)) },
            "cylinder" => GeomShape::Cylinder { radius: s(0), half_length: s(1) },
            "plane" => GeomShape::Plane,
            "mesh" => {
                let mesh = self.attr(node, &class, "mesh").ok_or_else(|| {
                    VividexError::format(&self.model.source, "mesh geom without mesh attribute".into())
                })?;
                let (file, scale) = self.meshes.get(&mesh).cloned().ok_or_else(|| {
                    VividexError::format(&self.model.source, format!("unknown mesh asset '{mesh}'"))
                })?;
                GeomShape::Mesh { name: mesh, file, scale }
            }
            other => {
                return Err(VividexError::format(&self.model.source, format!("unsupported geom type '{other}'")))
            }
        };
        if let Some(ft) = self.f(node, &class, "fromto")? {
            // Capsule/cylinder between two points.
            let a = Vector3::new(ft[0], ft[1], ft[2]);
            let b = Vector3::new(ft[3], ft[4], ft[5]);
            pos = (a + b) * 0.5;
            let d = b - a;
            quat = UnitQuaternion::rotation_between(&Vector3::z(), &d).unwrap_or_else(UnitQuaternion::identity);
            let half = d.norm() * 0.5;
            shape = match shape {
                GeomShape::Cylinder { radius, .. } => GeomShape::Cylinder { radius, half_length: half },
                _ => GeomShape::Capsule { radius: s(0), half_length: half },
            };
        }
        let rgba = self
            .f(node, &class, "rgba")?
            .filter(|v| v.len() == 4)
            .map(|v| [v[0] as f32, v[1] as f32, v[2] as f32, v[3] as f32])
            .unwrap_or([0.5, 0.5, 0.5, 1.0]);
        Ok(GeomSpec {
            name: node.attrs.get("name").cloned().unwrap_or_default(),
            class: class.clone(),
            shape,
            pos,
            quat,
            contype: self.scalar(node, &class, "contype", 1.0)? as u32,
            conaffinity: self.scalar(node, &class, "conaffinity", 1.0)? as u32,
            friction: self.f(node, &class, "friction")?.and_then(|v| v.first().copied()).unwrap_or(1.0),
            density: self.scalar(node, &class, "density", 1000.0)?,
            mass: self.f(node, &class, "mass")?.and_then(|v| v.first().copied()),
            group: self.scalar(node, &class, "group", 0.0)? as i32,
            rgba,
        })
    }

    fn parse_joint(&self, node: &XmlNode, childclass: &str) -> Result<JointSpec> {
        let class = self.class_of(node, childclass);
        let ty = self.attr(node, &class, "type").unwrap_or_else(|| "hinge".to_string());
        let kind = match ty.as_str() {
            "hinge" => JointKind::Hinge,
            "slide" => JointKind::Slide,
            other => {
                return Err(VividexError::format(&self.model.source, format!("unsupported joint type '{other}'")))
            }
        };
        // MuJoCo's limited="auto": limited when a range is given.
        let range_attr = self.f(node, &class, "range")?.filter(|r| r.len() == 2).map(|r| (r[0], r[1]));
        let limited = match self.attr(node, &class, "limited").as_deref() {
            Some("true") => true,
            Some("false") => false,
            _ => range_attr.is_some(),
        };
        let range = if limited { range_attr } else { None };
        let axis = self.vec3(node, &class, "axis", [0.0, 0.0, 1.0])?;
        Ok(JointSpec {
            name: node.attrs.get("name").cloned().unwrap_or_default(),
            kind,
            axis: axis.normalize(),
            pos: self.vec3(node, &class, "pos", [0.0; 3])?,
            range,
            damping: self.scalar(node, &class, "damping", 0.0)?,
            armature: self.scalar(node, &class, "armature", 0.0)?,
            frictionloss: self.scalar(node, &class, "frictionloss", 0.0)?,
        })
    }

    fn parse_body(&mut self, node: &XmlNode, parent: Option<usize>, childclass: &str) -> Result<()> {
        let class = node.attrs.get("childclass").cloned().unwrap_or_else(|| childclass.to_string());
        let mut body = BodySpec {
            name: node.attrs.get("name").cloned().unwrap_or_default(),
            parent,
            pos: self.vec3(node, "main", "pos", [0.0; 3])?,
            quat: self.orientation(node, "main")?,
            joints: vec![],
            inertial: None,
            geoms: vec![],
            sites: vec![],
        };
        let index = self.model.bodies.len();
        let mut children = Vec::new();
        for child in &node.children {
            match child.tag.as_str() {
                "joint" => body.joints.push(self.parse_joint(child, &class)?),
                "geom" => body.geoms.push(self.parse_geom(child, &class)?),
                "site" => {
                    if let Some(name) = child.attrs.get("name") {
                        body.sites.push((name.clone(), self.vec3(child, "main", "pos", [0.0; 3])?));
                    }
                }
                "inertial" => {
                    let diag = self.vec3(child, "main", "diaginertia", [0.0; 3])?;
                    body.inertial = Some(Inertial {
                        pos: self.vec3(child, "main", "pos", [0.0; 3])?,
                        quat: self.orientation(child, "main")?,
                        mass: self.scalar(child, "main", "mass", 0.0)?,
                        diaginertia: diag,
                    });
                }
                "body" => children.push(child),
                _ => {}
            }
        }
        self.model.bodies.push(body);
        for child in children {
            self.parse_body(child, Some(index), &class)?;
        }
        Ok(())
    }

    fn second_pass(&mut self) -> Result<()> {
        let deferred = std::mem::take(&mut self.deferred);
        for d in &deferred {
            match d {
                Deferred::World(w) => {
                    for child in &w.children {
                        match child.tag.as_str() {
                            "body" => self.parse_body(child, None, "main")?,
                            "geom" => {
                                let g = self.parse_geom(child, "main")?;
                                self.model.world_geoms.push(g);
                            }
                            _ => {}
                        }
                    }
                }
                Deferred::Tendon(t) => {
                    for f in t.children.iter().filter(|f| f.tag == "fixed") {
                        // Tendon defaults live under <default><tendon .../>.
                        let as_tendon = XmlNode { tag: "tendon".into(), ..f.clone() };
                        let limited = match self.attr(&as_tendon, "main", "limited").as_deref() {
                            Some("true") => true,
                            Some("false") => false,
                            _ => f.attrs.contains_key("range"),
                        };
                        let range = if limited {
                            self.f(f, "main", "range")?.filter(|r| r.len() == 2).map(|r| (r[0], r[1]))
                        } else {
                            None
                        };
                        let mut terms = vec![];
                        for j in f.children.iter().filter(|j| j.tag == "joint") {
                            let name = j.attrs.get("joint").cloned().unwrap_or_default();
                            terms.push((name, self.scalar(j, "main", "coef", 1.0)?));
                        }
                        self.model.tendons.push(TendonSpec {
                            name: f.attrs.get("name").cloned().unwrap_or_default(),
                            terms,
                            range,
                        });
                    }
                }
                Deferred::Actuator(a) => {
                    for act in &a.children {
                        let class = self.class_of(act, "main");
                        let joint = match act.attrs.get("joint") {
                            Some(j) => j.clone(),
                            None => continue,
                        };
                        let cr = self.f(act, &class, "ctrlrange")?.unwrap_or(vec![-1.0, 1.0]);
                        let law = match act.tag.as_str() {
                            "position" => ActuatorLaw::Position { kp: self.scalar(act, &class, "kp", 1.0)? },
                            "general" => {
                                let gain = self.f(act, &class, "gainprm")?.and_then(|v| v.first().copied()).unwrap_or(1.0);
                                let bias = self.f(act, &class, "biasprm")?.unwrap_or_default();
                                ActuatorLaw::General { gain, bias1: bias.get(1).copied().unwrap_or(0.0) }
                            }
                            _ => continue,
                        };
                        self.model.actuators.push(ActuatorSpec {
                            name: act.attrs.get("name").cloned().unwrap_or_default(),
                            joint,
                            ctrlrange: (cr[0], cr[1]),
                            law,
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

/// Reads an MJCF file (and everything it includes).
pub fn load(path: &Path) -> Result<MjcfModel> {
    if !path.exists() {
        return Err(VividexError::io(path, "MJCF file does not exist".to_string()));
    }
    let tree = read_tree(path)?;
    if tree.tag != "mujoco" && tree.tag != "mujocoinclude" {
        return Err(VividexError::format(path, format!("root element is <{}>, expected <mujoco>", tree.tag)));
    }
    let mut parser = Parser {
        classes: HashMap::new(),
        meshes: HashMap::new(),
        meshdir: None,
        main_dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        model: MjcfModel { source: path.to_path_buf(), ..Default::default() },
        deferred: vec![],
    };
    parser.classes.insert("main".into(), DefaultClass::default());
    parser.first_pass(&tree);
    parser.second_pass()?;
    Ok(parser.model)
}
