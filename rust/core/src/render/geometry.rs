//! What the cameras see: the scene's triangle meshes, each attached to a robot body, the object,
//! the goal marker or the world, with a label (object, hand, table, marker) and a colour.
//!
//! * Object: its visual mesh (`textured.obj` of the data directory) when the object has one,
//!   else its collision pieces (the built-in stand-ins).
//! * Hand: upstream renders the hand's visual meshes (`D_Vizual`) and hides its collision geoms
//!   (spec section 5); [`HandGeometry::Visual`] does the same and falls back to the collision
//!   shapes when a visual mesh file cannot be read.
//! * Table: the scene's table box (`SimConfig`: [MJ] 0.9 x 0.9, [SP] 1.125 x 1.08), 5 cm thick,
//!   top at z = 0 (RGB only; depth never needs it,
//!   see [`crate::render::pointcloud`]).
//! * Goal marker: a sphere, drawn translucent in RGB images, never seen by the depth cameras.

use super::mesh::{read_mesh, tessellate_geom, tessellate_piece, TriMesh};
use crate::error::{Result, VividexError};
use crate::model::mjcf::GeomShape;
use crate::sim::scene::MARKER_RADIUS;
use crate::sim::Scene;
use rapier3d::na::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;

/// What a part of the scene is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Label {
    Object,
    Hand,
    Table,
    Marker,
}

/// Where a part is attached.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Attachment {
    /// Robot body index (pose = `Scene::body_pose`).
    RobotBody(usize),
    /// The manipulated object's body (pose = `Scene::object_pose`).
    Object,
    /// The goal marker (translation = `Scene::marker_position`).
    Marker,
    /// Fixed in the world.
    World,
}

/// Which shapes represent the hand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HandGeometry {
    /// The visual meshes, as upstream's cameras see them (default).
    #[default]
    Visual,
    /// The collision capsules and boxes the physics uses.
    Collision,
}

impl HandGeometry {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "visual" => Ok(Self::Visual),
            "collision" => Ok(Self::Collision),
            other => Err(VividexError::unknown("hand geometry", other, &["visual", "collision"])),
        }
    }
}

/// One rigidly attached mesh.
#[derive(Clone, Debug)]
pub struct Part {
    pub name: String,
    pub mesh: Arc<TriMesh>,
    pub attach: Attachment,
    /// Mesh frame relative to the attachment frame.
    pub local: Isometry3<f64>,
    pub label: Label,
    /// Linear RGB in [0, 1].
    pub colour: [f32; 3],
}

/// Table colour (light wood) of RGB images.
pub const TABLE_COLOUR: [f32; 3] = [0.66, 0.52, 0.38];
/// Hand colour: upstream's `MatViz` material is a light grey.
pub const HAND_COLOUR: [f32; 3] = [0.80, 0.80, 0.83];
/// Goal marker colour (upstream: green, alpha 0.125).
pub const MARKER_COLOUR: [f32; 3] = [0.1, 0.85, 0.2];

/// Approximate colours of the YCB objects (the data ships no textures): id prefix -> RGB.
pub const OBJECT_COLOURS: [(&str, [f32; 3]); 16] = [
    ("002_", [0.20, 0.35, 0.70]), // master chef can: blue
    ("004_", [0.93, 0.88, 0.62]), // sugar box: pale yellow
    ("005_", [0.80, 0.15, 0.10]), // tomato soup can: red
    ("006_", [0.95, 0.80, 0.10]), // mustard bottle: yellow
    ("007_", [0.30, 0.50, 0.80]), // tuna fish can: blue
    ("008_", [0.55, 0.33, 0.20]), // pudding box: brown
    ("009_", [0.80, 0.20, 0.20]), // gelatin box: red
    ("010_", [0.25, 0.35, 0.65]), // potted meat can: blue
    ("011_", [0.95, 0.85, 0.25]), // banana: yellow
    ("019_", [0.25, 0.50, 0.90]), // pitcher base: blue
    ("021_", [0.92, 0.92, 0.95]), // bleach cleanser: white
    ("025_", [0.75, 0.12, 0.12]), // mug: red
    ("036_", [0.78, 0.62, 0.42]), // wood block: wood
    ("051_", [0.15, 0.15, 0.15]), // large clamp: black
    ("052_", [0.15, 0.15, 0.15]), // extra large clamp: black
    ("061_", [0.80, 0.25, 0.20]), // foam brick: red
];

/// The colour of object `id` (grey when unknown).
pub fn object_colour(id: &str) -> [f32; 3] {
    OBJECT_COLOURS.iter().find(|(p, _)| id.starts_with(p)).map(|(_, c)| *c).unwrap_or([0.6, 0.6, 0.6])
}

/// The renderable scene, built once per task; [`Self::poses`] places it for the current state.
#[derive(Clone, Debug)]
pub struct SceneGeometry {
    pub parts: Vec<Part>,
    /// Index of the first triangle of each part in the global triangle numbering.
    pub tri_offset: Vec<u32>,
    /// Which hand geometry was used in the end (visual may fall back to collision).
    pub hand: HandGeometry,
    /// Whether the object is drawn from its visual mesh (else from its collision pieces).
    pub object_visual_mesh: bool,
}

impl SceneGeometry {
    /// Collects the meshes of `scene`.
    /// `hand_cell` (m) simplifies the hand meshes by vertex clustering ([`TriMesh::simplified`];
    /// 0 keeps them exact); `mesh_error` (m) then decimates the object's visual mesh and the hand
    /// meshes within that surface deviation ([`TriMesh::decimated`]; 0 keeps them exact).
    pub fn from_scene(scene: &Scene, hand: HandGeometry, hand_cell: f64, mesh_error: f64) -> Result<Self> {
        let mut parts = vec![];
        // Object.
        let mut object_visual_mesh = false;
        if let Some(o) = &scene.object {
            let colour = object_colour(&o.spec.id);
            let visual = o.spec.visual_mesh.as_ref().map(|p| read_mesh(p, Vector3::new(1.0, 1.0, 1.0)));
            match visual {
                Some(Ok(mesh)) => {
                    object_visual_mesh = true;
                    let mesh = mesh.decimated(mesh_error).0;
                    parts.push(part(&format!("{}:visual", o.spec.id), mesh, Attachment::Object, Label::Object, colour));
                }
                Some(Err(e)) => return Err(e),
                None => {
                    for (k, piece) in o.spec.pieces.iter().enumerate() {
                        let mesh = tessellate_piece(piece)?;
                        parts.push(part(&format!("{}:piece{k}", o.spec.id), mesh, Attachment::Object, Label::Object, colour));
                    }
                }
            }
        }
        // Hand.
        let mut used = hand;
        let hand_parts = match hand {
            HandGeometry::Visual => match hand_parts(scene, HandGeometry::Visual, hand_cell, mesh_error) {
                Ok(p) if !p.is_empty() => p,
                _ => {
                    used = HandGeometry::Collision;
                    hand_parts(scene, HandGeometry::Collision, hand_cell, mesh_error)?
                }
            },
            HandGeometry::Collision => hand_parts(scene, HandGeometry::Collision, hand_cell, mesh_error)?,
        };
        parts.extend(hand_parts);
        // The scene's table, 5 cm thick, top at z = 0 ([MJ] table.xml: 0.9 x 0.9 at the origin;
        // [SP] 1.125 x 1.08 at (0.5625, 0): `SimConfig`).
        let ([hx, hy], [cx, cy]) = (scene.config.table_half_extents, scene.config.table_center);
        let table = tessellate_geom(&GeomShape::Box { half_extents: Vector3::new(hx, hy, 0.025) })?.unwrap();
        let mut t = part("table", table, Attachment::World, Label::Table, TABLE_COLOUR);
        t.local = Isometry3::translation(cx, cy, -0.025);
        parts.push(t);
        // Goal marker.
        let marker = tessellate_geom(&GeomShape::Sphere { radius: MARKER_RADIUS })?.unwrap();
        parts.push(part("goal_marker", marker, Attachment::Marker, Label::Marker, MARKER_COLOUR));

        let mut tri_offset = Vec::with_capacity(parts.len() + 1);
        let mut n = 0u32;
        for p in &parts {
            tri_offset.push(n);
            n += p.mesh.triangles.len() as u32;
        }
        tri_offset.push(n);
        Ok(SceneGeometry { parts, tri_offset, hand: used, object_visual_mesh })
    }

    /// World pose of every part (same order as `parts`), f32.
    pub fn poses(&self, scene: &Scene) -> Vec<Isometry3<f32>> {
        let object = scene.object_pose().unwrap_or_else(Isometry3::identity);
        let marker = Isometry3::from_parts(Translation3::from(scene.marker_position()), UnitQuaternion::identity());
        self.parts
            .iter()
            .map(|p| {
                let base = match p.attach {
                    Attachment::RobotBody(i) => scene.body_pose(i),
                    Attachment::Object => object,
                    Attachment::Marker => marker,
                    Attachment::World => Isometry3::identity(),
                };
                (base * p.local).cast::<f32>()
            })
            .collect()
    }

    /// Part index of global triangle `t`.
    pub fn part_of_triangle(&self, t: u32) -> usize {
        self.tri_offset.partition_point(|&o| o <= t) - 1
    }

    /// Number of object triangles: the object's parts come first, so triangle `t` is the
    /// object's exactly when `t < object_triangles()`.
    pub fn object_triangles(&self) -> u32 {
        let n = self.parts.iter().take_while(|p| p.label == Label::Object).count();
        debug_assert!(self.parts[n..].iter().all(|p| p.label != Label::Object));
        self.tri_offset[n]
    }

    /// Total number of triangles.
    pub fn triangle_count(&self) -> usize {
        *self.tri_offset.last().unwrap() as usize
    }
}

fn part(name: &str, mesh: TriMesh, attach: Attachment, label: Label, colour: [f32; 3]) -> Part {
    Part { name: name.to_string(), mesh: Arc::new(mesh), attach, local: Isometry3::identity(), label, colour }
}

fn hand_parts(scene: &Scene, which: HandGeometry, cell: f64, mesh_error: f64) -> Result<Vec<Part>> {
    let mut out = vec![];
    for (bi, body) in scene.robot.bodies.iter().enumerate() {
        for g in &body.geoms {
            let wanted = match which {
                // upstream's visual class D_Vizual: meshes in no collision, group 1
                HandGeometry::Visual => !g.collides() && matches!(g.shape, GeomShape::Mesh { .. }) && g.rgba[3] > 0.0,
                // the colliding hand geoms (class DC_Hand), as the scene builds them; the UR5
                // arm's hulls are simulated but not drawn (the point clouds show the object and
                // the hand, as the visual policies were trained; docs/allegro.md)
                HandGeometry::Collision => g.collides() && g.contype != 0 && !matches!(g.shape, GeomShape::Convex { .. }),
            };
            if !wanted {
                continue;
            }
            let Some(mesh) = tessellate_geom(&g.shape)? else { continue };
            let mesh = if cell > 0.0 && mesh.triangles.len() > 64 { mesh.simplified(cell) } else { mesh };
            let mesh = mesh.decimated(mesh_error).0;
            let mut p = part(&g.name, mesh, Attachment::RobotBody(bi), Label::Hand, HAND_COLOUR);
            p.local = Isometry3::from_parts(Translation3::from(g.pos), g.quat);
            out.push(p);
        }
    }
    Ok(out)
}
