//! The Allegro right hand on a UR5 arm, the robot of ViViDex's SAPIEN version [SP] (22 DoF:
//! 6 UR5 joints, then the 16 Allegro joints `right_gripper_joint_00..15`).
//!
//! Two robots come from the same URDF (`<data>/robots/ur5_allegro/ur5_allegro.urdf`):
//! * [`load`]: the arm + hand, fixed base at the upstream pose, PD drives with the upstream gains,
//!   the robot the tasks simulate;
//! * [`load_floating`]: the hand alone on a 6-DoF floating root. **The Allegro reference
//!   trajectories (`trajectories/allegro/*.npz`) are in this robot's coordinates**, not in UR5
//!   joints: `robot_qpos[:, :6]` is `(x, y, z, rx, ry, rz)` of the palm in a root frame rotated by
//!   pi about world z (`palm = Rz(pi) (x, y, z)`, orientation `Rz(pi) Rx(rx) Ry(ry) Rz(rz)`), and
//!   `robot_qpos[:, 6:]` the 16 hand joints in URDF order. Established from the data: FK of this
//!   robot reproduces `robot_jpos` (palm, thumb, index, middle, ring tips) to 1e-15 m on every
//!   frame that is not a retargeted tail waypoint (see `tests/ur5_allegro.rs`).
//!
//! Collision shapes: the hand's 21 URDF primitives (palm box, 16 link boxes, 4 tip spheres),
//! and the convex hull of every URDF collision mesh (UR5 base, shoulder, upper arm x 3,
//! forearm x 3, wrists 1-3, the FT300 sensor, its coupling and the two pieces of the hand's UR5
//! attachment: [`ARM_HULLS`] geoms, [`GeomShape::Convex`]). The hulls are computed once at load,
//! thinned to at most [`HULL_MAX_VERTICES`] vertices; `SimConfig::arm_collisions` says what they
//! collide with (by default the object, not the table: docs/allegro.md "Arm colliders").
//!
//! Without the data directory there is no built-in copy (yet): [`load`] says so plainly. The UR5
//! in this URDF is a calibrated instance (joint origins deviate from the nominal DH table by up to
//! 3 mm / 5 mrad), so a built-in nominal UR5 would not reproduce the data's kinematics anyway.

use super::mjcf::{BodySpec, GeomShape, JointKind, JointSpec, MjcfModel};
use super::objects::read_stl_points;
use super::robot::{Actuator, Robot};
use super::urdf;
use crate::error::{Result, VividexError};
use rapier3d::na::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::{Real, SharedShape, Vector};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Name of the robot (the retargeter and the tasks look it up by this name).
pub const ROBOT_NAME: &str = "ur5_allegro";

/// URDF inside the data directory.
pub const URDF_PATH: &str = "robots/ur5_allegro/ur5_allegro.urdf";

/// Root link of the arm.
pub const ARM_ROOT: &str = "right_base_link";

/// The palm link (end effector of the twist action; `robot_jpos[:, 0]`).
pub const PALM_BODY: &str = "right_gripper_palm_link";

/// The six UR5 joints in qpos order.
pub const ARM_JOINTS: [&str; 6] = [
    "right_shoulder_pan_joint",
    "right_shoulder_lift_joint",
    "right_elbow_joint",
    "right_wrist_1_joint",
    "right_wrist_2_joint",
    "right_wrist_3_joint",
];

/// Number of arm joints (qpos 0..6); the 16 hand joints follow.
pub const ARM_DOF: usize = 6;
/// Number of Allegro joints.
pub const HAND_DOF: usize = 16;

/// The four fingertip bodies, thumb first (`robot_jpos[:, 1..5]`: thumb, index, middle, ring).
pub const FINGERTIP_BODIES: [&str; 4] =
    ["right_gripper_link_15_tip", "right_gripper_link_03_tip", "right_gripper_link_07_tip", "right_gripper_link_11_tip"];

/// Bodies whose world positions the Allegro trajectories store in `robot_jpos` (palm + 4 tips).
pub const JPOS_BODIES: [&str; 5] = [
    PALM_BODY,
    "right_gripper_link_15_tip",
    "right_gripper_link_03_tip",
    "right_gripper_link_07_tip",
    "right_gripper_link_11_tip",
];

/// Contact groups of the [SP] reward (spec section 2: thumb, index, middle, ring, palm): each
/// finger's four links and its tip, then the palm.
pub const CONTACT_GROUPS: [&[&str]; 5] = [
    &["right_gripper_link_12", "right_gripper_link_13", "right_gripper_link_14", "right_gripper_link_15", "right_gripper_link_15_tip"],
    &["right_gripper_link_00", "right_gripper_link_01", "right_gripper_link_02", "right_gripper_link_03", "right_gripper_link_03_tip"],
    &["right_gripper_link_04", "right_gripper_link_05", "right_gripper_link_06", "right_gripper_link_07", "right_gripper_link_07_tip"],
    &["right_gripper_link_08", "right_gripper_link_09", "right_gripper_link_10", "right_gripper_link_11", "right_gripper_link_11_tip"],
    &[PALM_BODY],
];

/// The hand bodies whose poses and velocities the task observation holds (the 21 bodies with
/// colliders, the Allegro analogue of the Adroit `*_point` bodies): the palm, links 00..15, then
/// the 4 tips (thumb, index, middle, ring).
pub fn observed_bodies() -> Vec<&'static str> {
    let mut v = vec![PALM_BODY];
    v.extend(CONTACT_GROUPS[1][..4].iter().chain(&CONTACT_GROUPS[2][..4]).chain(&CONTACT_GROUPS[3][..4]).chain(&CONTACT_GROUPS[0][..4]));
    v.extend(&FINGERTIP_BODIES);
    v
}

/// Joints that `grasp_squeeze` flexes past the reference, with the closing direction: proximal
/// and middle flexion of index, middle, ring (joints 01, 02, 05, 06, 09, 10) and thumb 14, 15
/// (as `vividex_envs.grasp_check.ALLEGRO_SQUEEZE_JOINTS`).
pub const SQUEEZE_JOINTS: [(&str, f64); 8] = [
    ("right_gripper_joint_01", 1.0),
    ("right_gripper_joint_02", 1.0),
    ("right_gripper_joint_05", 1.0),
    ("right_gripper_joint_06", 1.0),
    ("right_gripper_joint_09", 1.0),
    ("right_gripper_joint_10", 1.0),
    ("right_gripper_joint_14", 1.0),
    ("right_gripper_joint_15", 1.0),
];

/// PD drive of the arm joints (stiffness Nm/rad, damping Nms/rad, force limit Nm). Spec section 3 ([SP]).
/// The arm's force limit is not applied: with damping towards zero velocity (the scene has no
/// velocity targets) 500 Nm would cap the arm at 500 / 4e4 = 0.0125 rad/s; only the fingers' is.
pub const ARM_DRIVE: (f64, f64, f64) = (2e5, 4e4, 500.0);
/// PD drive of the finger joints. Spec section 3 ([SP]).
pub const FINGER_DRIVE: (f64, f64, f64) = (200.0, 60.0, 10.0);

/// Armature (kg m^2) added to every joint: regularises the light finger links (1e-6..1e-5 kg m^2)
/// under the implicit drives; about MuJoCo's default-class value for the Adroit hand (spec section 3).
pub const ARMATURE: f64 = 0.001;

/// Robot base position in the SAPIEN scene (m), identity orientation. Spec section 6 ([SP]).
pub const BASE_POSITION: [f64; 3] = [0.765, -0.09, 0.0];

/// UR5 initial joints (deg). Spec section 3 ([SP]).
pub const INIT_ARM_DEG: [f64; 6] = [89.0, -116.0, 147.0, -31.0, 89.0, 90.0];

/// Range of every UR5 joint (rad): the UR5's working range is +-360 deg on all six joints
/// (Universal Robots, UR5 technical specifications). The URDF says +-pi, which leaves the
/// pre-grasp palm poses of some references (e.g. mustard bottle, frame 20: wrist 1 at -3.34 rad)
/// out of reach; the loader widens the arm to the hardware range.
pub const ARM_JOINT_RANGE: (f64, f64) = (-2.0 * std::f64::consts::PI, 2.0 * std::f64::consts::PI);

/// Names of the floating root joints of [`load_floating`] (as in the reference qpos).
pub const FLOATING_ROOT_JOINTS: [&str; 6] = ["root_x", "root_y", "root_z", "root_rx", "root_ry", "root_rz"];

/// Rotation of the floating root frame about world z (rad), found from the data (module docs).
pub const FLOATING_ROOT_YAW: f64 = std::f64::consts::PI;

/// The URDF of a data directory, with a clear error when it is missing.
pub fn urdf_path(data_dir: Option<&Path>) -> Result<PathBuf> {
    let Some(d) = data_dir else {
        return Err(VividexError::io(
            URDF_PATH,
            "the UR5 + Allegro robot needs the data directory (no built-in copy): pass data_dir or set VIVIDEX_DATA"
                .into(),
        ));
    };
    let p = d.join(URDF_PATH);
    if !p.is_file() {
        return Err(VividexError::io(&p, "UR5 + Allegro URDF not found in the data directory".into()));
    }
    Ok(p)
}

/// Initial qpos: the upstream UR5 pose, fingers at zero clipped into their limits.
pub fn initial_qpos(robot: &Robot) -> Vec<f64> {
    let mut q: Vec<f64> = robot.joint_limits().iter().map(|&(lo, hi)| 0.0f64.clamp(lo, hi)).collect();
    for (k, d) in INIT_ARM_DEG.iter().enumerate() {
        q[k] = d.to_radians();
    }
    q
}

/// Number of collision meshes of the URDF that become convex hulls (module docs): 11 UR5
/// meshes, the FT300 sensor and its coupling, two attachment pieces.
pub const ARM_HULLS: usize = 15;

/// Most vertices kept per arm hull: the URDF meshes' hulls have 51-577 vertices; the hull of a
/// farthest-point subset of 64 lies within 5.2 mm of the full hull for the moving links and
/// 9.5 mm for the fixed base (Hausdorff distance,
/// `tests/ur5_allegro.rs::arm_collision_meshes_become_small_convex_hulls`), and costs no
/// measurable step time where the full hulls cost 1.23x (benchmarks/README.md).
pub const HULL_MAX_VERTICES: usize = 64;

/// The vertices of the convex hull of `points`, at most `max_vertices` of them: the hull's own
/// vertex set, thinned by farthest-point sampling when it has more.
pub fn convex_hull_vertices(points: &[Point3<f64>], max_vertices: usize) -> Option<Vec<Point3<f64>>> {
    let pts: Vec<Vector> = points.iter().map(|p| Vector::new(p.x as Real, p.y as Real, p.z as Real)).collect();
    let hull = SharedShape::convex_hull(&pts)?;
    let poly = hull.as_convex_polyhedron()?;
    let verts: Vec<Point3<f64>> = poly.points().iter().map(|p| Point3::new(p.x as f64, p.y as f64, p.z as f64)).collect();
    if verts.len() <= max_vertices.max(4) {
        return Some(verts);
    }
    // Farthest-point sampling, from the vertex farthest from the centroid (deterministic).
    let centroid = verts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / verts.len() as f64;
    let first = (0..verts.len())
        .max_by(|&a, &b| (verts[a].coords - centroid).norm().total_cmp(&(verts[b].coords - centroid).norm()))?;
    let mut dist: Vec<f64> = verts.iter().map(|p| (p - verts[first]).norm()).collect();
    let mut kept = vec![verts[first]];
    while kept.len() < max_vertices.max(4) {
        let next = (0..verts.len()).max_by(|&a, &b| dist[a].total_cmp(&dist[b]))?;
        kept.push(verts[next]);
        for (d, p) in dist.iter_mut().zip(&verts) {
            *d = d.min((p - verts[next]).norm());
        }
    }
    Some(kept)
}

fn read_model(data_dir: Option<&Path>) -> Result<MjcfModel> {
    let path = urdf_path(data_dir)?;
    let mut model = urdf::load(&path)?;
    for b in model.bodies.iter_mut() {
        // Collision meshes become their convex hulls (module docs).
        for g in b.geoms.iter_mut() {
            if let GeomShape::Mesh { name, file, scale } = &g.shape {
                let pts = read_stl_points(file, *scale)?;
                let hull = convex_hull_vertices(&pts, HULL_MAX_VERTICES)
                    .ok_or_else(|| VividexError::format(file, "collision mesh has a degenerate convex hull".into()))?;
                g.shape = GeomShape::Convex { name: name.clone(), points: Arc::new(hull) };
            }
        }
    }
    for name in JPOS_BODIES.iter().chain([ARM_ROOT].iter()) {
        if model.body_index(name).is_none() {
            return Err(VividexError::format(&path, format!("UR5 + Allegro link '{name}' missing")));
        }
    }
    Ok(model)
}

fn drive_of(qi: usize) -> (f64, f64, f64) {
    if qi < ARM_DOF {
        ARM_DRIVE
    } else {
        FINGER_DRIVE
    }
}

/// Edits joint `qi` in both copies a [`Robot`] keeps (`joints` and its body's `joints`).
fn edit_joint(robot: &mut Robot, qi: usize, f: impl Fn(&mut JointSpec)) {
    let (body, ref mut j) = robot.joints[qi];
    f(j);
    let name = j.name.clone();
    for bj in robot.bodies[body].joints.iter_mut().filter(|bj| bj.name == name) {
        f(bj);
    }
}

/// Sets joint damping / armature from the drives and adds one position actuator per joint.
fn add_drives(robot: &mut Robot) {
    for qi in 0..robot.dof() {
        let (_, damping, _) = drive_of(qi);
        edit_joint(robot, qi, |j| {
            j.damping = damping;
            j.armature = ARMATURE;
        });
    }
    let limits = robot.joint_limits();
    robot.actuators = robot
        .joints
        .iter()
        .enumerate()
        .map(|(qi, (_, j))| Actuator {
            name: format!("drive_{}", j.name),
            joint: qi,
            ctrlrange: limits[qi],
            kp: drive_of(qi).0,
            // Applied only with `SimConfig::servo_force_limits`.
            force_limit: Some(drive_of(qi).2),
        })
        .collect();
}

/// Loads the UR5 + Allegro robot (22 DoF, fixed base at [`BASE_POSITION`]).
pub fn load(data_dir: Option<&Path>) -> Result<Robot> {
    let model = read_model(data_dir)?;
    let mut robot = Robot::from_mjcf(ROBOT_NAME, &model, ARM_ROOT)?;
    if robot.dof() != ARM_DOF + HAND_DOF {
        return Err(VividexError::format(&model.source, format!("expected 22 joints, found {}", robot.dof())));
    }
    for (k, n) in ARM_JOINTS.iter().enumerate() {
        if robot.joints[k].1.name != *n {
            return Err(VividexError::format(&model.source, format!("joint {k} is {}, expected {n}", robot.joints[k].1.name)));
        }
    }
    robot.base = Isometry3::from_parts(Translation3::from(Vector3::from(BASE_POSITION)), UnitQuaternion::identity());
    for qi in 0..ARM_DOF {
        edit_joint(&mut robot, qi, |j| j.range = Some(ARM_JOINT_RANGE));
    }
    add_drives(&mut robot);
    Ok(robot)
}

/// Loads the Allegro hand on a floating root: the robot of the Allegro reference qpos (module docs).
/// Root joints: slides along x, y, z then hinges about x, y, z, in a frame rotated by
/// [`FLOATING_ROOT_YAW`] about world z; palm at the root origin.
pub fn load_floating(data_dir: Option<&Path>) -> Result<Robot> {
    let mut model = read_model(data_dir)?;
    let palm = model.body_index(PALM_BODY).unwrap();
    model.bodies[palm].pos = Vector3::zeros();
    model.bodies[palm].quat = UnitQuaternion::identity();
    let hand = Robot::from_mjcf("allegro_floating", &model, PALM_BODY)?;
    let joint = |name: &str, kind: JointKind, axis: Vector3<f64>, range: (f64, f64)| JointSpec {
        name: name.to_string(),
        kind,
        axis,
        pos: Vector3::zeros(),
        range: Some(range),
        damping: 0.0,
        armature: 0.0,
        frictionloss: 0.0,
    };
    let (t, r) = ((-2.0, 2.0), (-2.0 * std::f64::consts::PI, 2.0 * std::f64::consts::PI));
    let root = BodySpec {
        name: "floating_root".into(),
        parent: None,
        pos: Vector3::zeros(),
        quat: UnitQuaternion::identity(),
        joints: vec![
            joint(FLOATING_ROOT_JOINTS[0], JointKind::Slide, Vector3::x(), t),
            joint(FLOATING_ROOT_JOINTS[1], JointKind::Slide, Vector3::y(), t),
            joint(FLOATING_ROOT_JOINTS[2], JointKind::Slide, Vector3::z(), t),
            joint(FLOATING_ROOT_JOINTS[3], JointKind::Hinge, Vector3::x(), r),
            joint(FLOATING_ROOT_JOINTS[4], JointKind::Hinge, Vector3::y(), r),
            joint(FLOATING_ROOT_JOINTS[5], JointKind::Hinge, Vector3::z(), r),
        ],
        inertial: None,
        geoms: vec![],
        sites: vec![],
    };
    let mut bodies = vec![root];
    for b in hand.bodies {
        let mut b = b;
        b.parent = Some(b.parent.map(|p| p + 1).unwrap_or(0));
        bodies.push(b);
    }
    let joints: Vec<(usize, JointSpec)> =
        bodies.iter().enumerate().flat_map(|(i, b)| b.joints.iter().cloned().map(move |j| (i, j))).collect();
    let mut robot = Robot {
        name: "allegro_floating".into(),
        bodies,
        joints,
        actuators: vec![],
        couplings: vec![],
        base: Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FLOATING_ROOT_YAW),
        ),
    };
    add_drives(&mut robot);
    Ok(robot)
}
