//! The physical scene: a table (top at z = 0), one robot as a single rapier multibody, one
//! manipulated object, stepped at a fixed control rate with position servos.
//!
//! Model structure (why it looks like this):
//! * MJCF bodies with several joints (the Adroit forearm: ARTx/y/z, ARRx/y/z) become a chain of
//!   links, one joint each; the intermediate "spacer" links carry no mass beyond a tiny
//!   regulariser. Bodies without joints (the `*_point` bodies) are welded into their parent link.
//! * Position actuators are rapier's implicit joint springs (`kp`, rest = control target), joint
//!   damping and armature are rapier's per-DoF multibody damping and armature: the same implicit
//!   treatment MuJoCo gives damping, so the stiff root servos are stable at 2.5 ms.
//! * Gravity compensation (upstream applies `qfrc_bias` every control step): hand links have
//!   `gravity_scale = 0`.
//! * The finger coupling tendons `T_*J1c` become rapier DoF couplings.
//! * Collision filtering follows MuJoCo's contype/conaffinity: the hand collides with the object
//!   and the table, never with itself.

use crate::error::{Result, VividexError};
use crate::model::mjcf::{GeomShape, JointKind};
use crate::model::objects::{ObjectSpec, Piece};
use crate::model::robot::{body_local, Robot};
use rapier3d::na::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use std::sync::Arc;

/// Collision group of robot geoms.
const GROUP_HAND: Group = Group::GROUP_1;
/// Collision group of the manipulated object(s).
const GROUP_OBJECT: Group = Group::GROUP_2;
/// Collision group of the table.
const GROUP_TABLE: Group = Group::GROUP_3;
/// Collision group of particles (pour): they collide with everything, each other included.
const GROUP_PARTICLE: Group = Group::GROUP_4;
/// Collision group of an object's particle-only lining (see [`Scene::line_object_for_particles`]).
const GROUP_OBJECT_LINING: Group = Group::GROUP_5;
/// Collision group of the robot's arm hulls ([`SimConfig::arm_collisions`]).
const GROUP_ARM: Group = Group::GROUP_6;

/// Radius of the goal marker sphere (m); it is drawn, never simulated.
pub const MARKER_RADIUS: f64 = 0.02;

/// Mass (kg) and principal inertia (kg m^2) of the massless spacer links of multi-joint bodies.
const SPACER_MASS: f64 = 1e-3;
const SPACER_INERTIA: f64 = 1e-7;

/// Simulation settings. Defaults as upstream ([MJ] `table.xml`): 2.5 ms x 10 substeps = 40 Hz.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Physics time step (s). Upstream: 0.0025.
    pub timestep: f64,
    /// Physics steps per control step. Upstream: 10.
    pub substeps: usize,
    /// Solver iterations per physics step (rapier default 4).
    pub solver_iterations: usize,
    /// PGS iterations inside each solver iteration (rapier default 1).
    pub pgs_iterations: usize,
    /// Contact spring natural frequency (Hz) of rapier's soft contacts (rapier default 30).
    pub contact_frequency: f64,
    /// Contact damping ratio (rapier default 5).
    pub contact_damping_ratio: f64,
    /// Allowed penetration before correction (m).
    pub allowed_linear_error: f64,
    /// Gravity (m/s^2), along -z.
    pub gravity: f64,
    /// One Coulomb friction constraint per contact point (true) or rapier's simplified per-manifold
    /// friction (false).
    pub coulomb_friction: bool,
    /// Centre (x, y) of the table top (m); the top is at z = 0.
    pub table_center: [f64; 2],
    /// Half extents (x, y) of the table top (m).
    pub table_half_extents: [f64; 2],
    /// Servo velocity targets: a task may give each servo the rate of change of its target
    /// ([`Scene::set_ctrl_with_velocity`]), so that the damping acts on the velocity error, as a
    /// PhysX drive with `set_drive_velocity_target` does (the SAPIEN version's arm, [SP]), instead
    /// of braking a moving target towards zero velocity (a lag of damping / kp).
    pub drive_velocity_targets: bool,
    /// Servo force limits: servos with a `force_limit` (the UR5 + Allegro drives: arm 500 Nm,
    /// fingers 10 Nm, spec section 3) become joint motors whose whole drive force
    /// `kp (target - q) + c (v_target - qdot)` is clipped at the limit. Off by default: the
    /// policies in `policies/allegro/` were trained without them, and the motors need about 20
    /// `solver_iterations` (docs/allegro.md "Force limits").
    pub servo_force_limits: bool,
    /// What the robot's convex-hull geoms ([`GeomShape::Convex`]: the UR5 arm links, the force
    /// sensor and the hand mounting of the UR5 + Allegro; the Adroit hand has none) collide with.
    pub arm_collisions: ArmCollisions,
}

/// Collisions of the UR5 arm's hulls (docs/allegro.md "Arm colliders").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmCollisions {
    /// No arm colliders: the hand-only robot.
    Off,
    /// The arm collides with the manipulated objects, containers and particles, not the table.
    /// The default: the retargeted Allegro references put the UR5 wrist up to 13 cm below the
    /// table top (2-8 cm on the best IK branch), so a table-colliding arm cannot follow them.
    Objects,
    /// The arm collides with everything, the table included.
    All,
}

impl ArmCollisions {
    /// Parses `"off"`, `"objects"` or `"all"`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "off" => Ok(Self::Off),
            "objects" => Ok(Self::Objects),
            "all" => Ok(Self::All),
            other => Err(VividexError::unknown("arm_collisions", other, &["off", "objects", "all"])),
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            timestep: 0.0025,
            substeps: 10,
            solver_iterations: 4,
            pgs_iterations: 1,
            contact_frequency: 30.0,
            contact_damping_ratio: 5.0,
            allowed_linear_error: 0.0005,
            gravity: 9.81,
            coulomb_friction: true,
            table_center: [0.0, 0.0],
            table_half_extents: [0.45, 0.45],
            drive_velocity_targets: false,
            servo_force_limits: false,
            arm_collisions: ArmCollisions::Objects,
        }
    }
}

impl SimConfig {
    /// The SAPIEN version's settings ([SP], UR5 + Allegro): 5 ms x 10 substeps = 20 Hz (spec
    /// section 3); table top 1.125 x 1.08 m centred at (0.5625, 0) (spec section 6). Contacts at
    /// 100 Hz instead of 30: rapier's soft contacts yield in proportion to 1 / f^2 and the
    /// Allegro's finger drives (200 Nm/rad) pressed 5-25 mm into the objects at 30 Hz
    /// (docs/allegro.md); PhysX's contacts are rigid.
    pub fn sapien() -> Self {
        Self {
            timestep: 0.005,
            substeps: 10,
            contact_frequency: 100.0,
            table_center: [0.5625, 0.0],
            table_half_extents: [0.5625, 0.54],
            drive_velocity_targets: true,
            ..Self::default()
        }
    }

    /// Duration of one control step (s).
    pub fn control_dt(&self) -> f64 {
        self.timestep * self.substeps as f64
    }
}

/// The rapier joint axis of a [`Dof::axis`] (spatial index: 0 linear x, 3 angular x).
fn motor_axis(axis: usize) -> JointAxis {
    match axis {
        0 => JointAxis::LinX,
        1 => JointAxis::LinY,
        2 => JointAxis::LinZ,
        3 => JointAxis::AngX,
        4 => JointAxis::AngY,
        _ => JointAxis::AngZ,
    }
}

/// Where one generalized coordinate lives in the multibody.
#[derive(Clone, Copy, Debug)]
struct Dof {
    link: usize,
    axis: usize,
    assembly: usize,
}

/// The simulation state that a snapshot restores.
#[derive(Clone)]
struct PhysState {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    multibody_joints: MultibodyJointSet,
    impulse_joints: ImpulseJointSet,
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    ctrl: Vec<f64>,
    /// Velocity target of each servo (zero unless set by [`Scene::set_ctrl_with_velocity`]).
    ctrl_velocity: Vec<f64>,
}

/// An opaque saved state; [`Scene::restore`] brings the scene back to it exactly.
#[derive(Clone)]
pub struct Snapshot(Box<PhysState>);

/// Handles of the manipulated object.
#[derive(Clone, Debug)]
pub struct ObjectHandles {
    pub body: RigidBodyHandle,
    pub colliders: Vec<ColliderHandle>,
    pub spec: ObjectSpec,
}

/// A built scene.
pub struct Scene {
    pub robot: Arc<Robot>,
    pub config: SimConfig,
    state: PhysState,
    pipeline: PhysicsPipeline,
    ccd: CCDSolver,
    soft_bodies: SoftBodySet,
    params: IntegrationParameters,
    /// Rigid body of each robot body (welded bodies share their parent's).
    body_rb: Vec<RigidBodyHandle>,
    /// Pose of each robot body relative to its rigid body.
    body_offset: Vec<Isometry3<f64>>,
    dofs: Vec<Dof>,
    multibody: MultibodyIndex,
    /// Colliders of each robot body.
    body_colliders: Vec<Vec<ColliderHandle>>,
    /// Every robot collider.
    pub robot_colliders: Vec<ColliderHandle>,
    pub table: ColliderHandle,
    /// The goal marker: a visual-only sphere on a kinematic body, in no collision group.
    pub marker: RigidBodyHandle,
    pub object: Option<ObjectHandles>,
    /// Further free bodies of a task (containers, particles), see [`Scene::add_body`].
    pub extras: Vec<RigidBodyHandle>,
    /// Per actuator: qpos index, kp.
    actuator_dof: Vec<(usize, f64)>,
    /// Per actuator: `Some(damping)` where the servo is a force-limited joint motor
    /// ([`SimConfig::servo_force_limits`]), `None` for the implicit spring + joint damping.
    motor_damping: Vec<Option<f64>>,
    /// Per actuator: joint damping / kp (s), the rest-point shift per unit velocity target.
    actuator_lead: Vec<f64>,
}

fn v(x: &Vector3<f64>) -> Vector {
    Vector::new(x.x as Real, x.y as Real, x.z as Real)
}

fn pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        v(&iso.translation.vector),
        Rotation::from_xyzw(q.i as Real, q.j as Real, q.k as Real, q.w as Real).normalize(),
    )
}

/// Converts a rapier pose to nalgebra f64.
pub fn to_iso(p: &Pose) -> Isometry3<f64> {
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(p.translation.x as f64, p.translation.y as f64, p.translation.z as f64),
        UnitQuaternion::from_quaternion(rapier3d::na::Quaternion::new(r.w as f64, r.x as f64, r.y as f64, r.z as f64)),
    )
}

fn to_v3(x: Vector) -> Vector3<f64> {
    Vector3::new(x.x as f64, x.y as f64, x.z as f64)
}

/// A frame whose x axis is `axis` (rapier joints move along / about their local x axis).
fn axis_frame(axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        // axis = -x
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

impl Scene {
    /// Builds the scene: table, robot and (optionally) an object at the given world pose.
    pub fn new(robot: Arc<Robot>, object: Option<ObjectSpec>, config: SimConfig) -> Result<Self> {
        if !(config.timestep > 0.0 && config.timestep.is_finite()) || config.substeps == 0 {
            return Err(VividexError::Value(format!(
                "timestep must be positive and substeps >= 1, got {} and {}",
                config.timestep, config.substeps
            )));
        }
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut mb_joints = MultibodyJointSet::new();

        // Table: box 0.05 thick, top at z = 0 (default 0.9 x 0.9 at the origin, [MJ] table.xml).
        let table_rb = bodies.insert(RigidBodyBuilder::fixed().build());
        let [hx, hy] = config.table_half_extents;
        let [cx, cy] = config.table_center;
        let table = colliders.insert_with_parent(
            ColliderBuilder::cuboid(hx as Real, hy as Real, 0.025)
                .translation(Vector::new(cx as Real, cy as Real, -0.025))
                .friction(1.0)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .collision_groups(groups(GROUP_TABLE, GROUP_HAND | GROUP_ARM | GROUP_OBJECT | GROUP_PARTICLE))
                .build(),
            table_rb,
            &mut bodies,
        );

        // Robot.
        let base_rb = bodies.insert(RigidBodyBuilder::fixed().pose(pose(&robot.base)).build());
        let n = robot.bodies.len();
        let mut body_rb = vec![base_rb; n];
        let mut body_offset = vec![Isometry3::identity(); n];
        let mut body_colliders = vec![vec![]; n];
        let mut robot_colliders = vec![];
        let mut joint_rb: Vec<RigidBodyHandle> = vec![];
        let world_poses = robot.forward_kinematics(&vec![0.0; robot.dof()]);
        for (bi, b) in robot.bodies.iter().enumerate() {
            let (parent_rb, parent_offset) = match b.parent {
                Some(p) => (body_rb[p], body_offset[p]),
                None => (base_rb, Isometry3::identity()),
            };
            if b.joints.is_empty() {
                body_rb[bi] = parent_rb;
                body_offset[bi] = parent_offset * body_local(b);
            } else {
                let mut prev = parent_rb;
                let mut frame1_prefix = parent_offset * body_local(b);
                let last = b.joints.len() - 1;
                for (k, j) in b.joints.iter().enumerate() {
                    let mprops = if k == last {
                        match &b.inertial {
                            Some(i) => MassProperties::with_principal_inertia_frame(
                                v(&i.pos),
                                i.mass as Real,
                                v(&i.diaginertia),
                                pose(&Isometry3::from_parts(Translation3::identity(), i.quat)).rotation,
                            ),
                            None => MassProperties::new(Vector::ZERO, SPACER_MASS as Real, Vector::splat(SPACER_INERTIA as Real)),
                        }
                    } else {
                        MassProperties::new(Vector::ZERO, SPACER_MASS as Real, Vector::splat(SPACER_INERTIA as Real))
                    };
                    let rb = bodies.insert(
                        RigidBodyBuilder::dynamic()
                            .pose(pose(&world_poses[bi]))
                            .gravity_scale(0.0)
                            .can_sleep(false)
                            .additional_mass_properties(mprops)
                            .build(),
                    );
                    let jframe = Isometry3::from_parts(Translation3::from(j.pos), axis_frame(&j.axis));
                    let frame1 = frame1_prefix * jframe;
                    let (mask, axis) = match j.kind {
                        JointKind::Hinge => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
                        JointKind::Slide => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
                    };
                    let mut builder = GenericJointBuilder::new(mask).local_frame1(pose(&frame1)).local_frame2(pose(&jframe));
                    if let Some((lo, hi)) = j.range {
                        builder = builder.limits(axis, [lo as Real, hi as Real]);
                    }
                    mb_joints.insert(prev, rb, builder.build(), true).ok_or_else(|| {
                        VividexError::Value(format!("could not insert joint {} into the multibody", j.name))
                    })?;
                    joint_rb.push(rb);
                    prev = rb;
                    frame1_prefix = Isometry3::identity();
                }
                body_rb[bi] = prev;
                body_offset[bi] = Isometry3::identity();
            }
            // Mass of joint-less bodies is added to the link they are welded to.
            let rb = body_rb[bi];
            let offset = body_offset[bi];
            if b.joints.is_empty() {
                let mut extra = MassProperties::default();
                if let Some(i) = &b.inertial {
                    let f = offset * Isometry3::from_parts(Translation3::from(i.pos), i.quat);
                    extra += MassProperties::with_principal_inertia_frame(
                        v(&f.translation.vector),
                        i.mass as Real,
                        v(&i.diaginertia),
                        pose(&f).rotation,
                    );
                } else {
                    for g in &b.geoms {
                        if let GeomShape::Sphere { radius } = g.shape {
                            let m = g.mass.unwrap_or(g.density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3));
                            let c = offset * Point3::from(g.pos);
                            extra += MassProperties::new(v(&c.coords), m as Real, Vector::splat((0.4 * m * radius * radius) as Real));
                        }
                    }
                }
                if extra.mass() > 0.0 && rb != base_rb {
                    let body = &mut bodies[rb];
                    let current = body.mass_properties().local_mprops;
                    body.set_additional_mass_properties(current + extra, true);
                }
            }
            for g in b.geoms.iter().filter(|g| g.collides() && g.conaffinity | g.contype != 0) {
                // Hand geoms: only the DC_Hand collision class collides (contype 1).
                if g.contype == 0 {
                    continue;
                }
                let shape = match &g.shape {
                    GeomShape::Capsule { radius, half_length } => SharedShape::capsule_z(*half_length as Real, *radius as Real),
                    GeomShape::Box { half_extents } => {
                        SharedShape::cuboid(half_extents.x as Real, half_extents.y as Real, half_extents.z as Real)
                    }
                    GeomShape::Sphere { radius } => SharedShape::ball(*radius as Real),
                    GeomShape::Cylinder { radius, half_length } => {
                        // rapier cylinders are along y; MJCF along z.
                        SharedShape::cylinder(*half_length as Real, *radius as Real)
                    }
                    GeomShape::Convex { points, .. } => {
                        if config.arm_collisions == ArmCollisions::Off {
                            continue;
                        }
                        let pts: Vec<Vector> = points.iter().map(|p| v(&p.coords)).collect();
                        SharedShape::convex_hull(&pts).ok_or_else(|| {
                            VividexError::Value(format!("robot geom {}: degenerate convex hull", g.name))
                        })?
                    }
                    _ => continue,
                };
                let mut local = offset * Isometry3::from_parts(Translation3::from(g.pos), g.quat);
                if matches!(g.shape, GeomShape::Cylinder { .. }) {
                    local *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
                }
                let h = colliders.insert_with_parent(
                    ColliderBuilder::new(shape)
                        .position(pose(&local))
                        .density(0.0)
                        .friction(g.friction as Real)
                        .friction_combine_rule(CoefficientCombineRule::Max)
                        .collision_groups(if matches!(g.shape, GeomShape::Convex { .. }) {
                            let table = if config.arm_collisions == ArmCollisions::All { GROUP_TABLE } else { Group::NONE };
                            groups(GROUP_ARM, GROUP_OBJECT | GROUP_PARTICLE | table)
                        } else {
                            groups(GROUP_HAND, GROUP_OBJECT | GROUP_TABLE | GROUP_PARTICLE)
                        })
                        .build(),
                    rb,
                    &mut bodies,
                );
                body_colliders[bi].push(h);
                robot_colliders.push(h);
            }
        }

        // Multibody parameters per DoF.
        let first = *joint_rb.first().ok_or_else(|| VividexError::Value("robot has no joints".into()))?;
        let mb_index = mb_joints.rigid_body_link(first).unwrap().multibody;
        let mut dofs = Vec::with_capacity(robot.dof());
        {
            let mb = mb_joints.get_multibody_mut(mb_index).unwrap();
            // Settle the root type first (a fixed root removes 6 DoFs and renumbers the rest).
            mb.forward_kinematics(&bodies, true);
            mb.set_self_contacts_enabled(false);
            for (qi, (_, j)) in robot.joints.iter().enumerate() {
                let rb = joint_rb[qi];
                let link = mb.links().position(|l| l.rigid_body_handle() == rb).unwrap();
                let assembly = mb.link(link).unwrap().assembly_id();
                let axis = match j.kind {
                    JointKind::Hinge => 3,
                    JointKind::Slide => 0,
                };
                mb.damping_mut()[assembly] = j.damping as Real;
                mb.armature_mut()[assembly] = j.armature as Real;
                // MJCF frictionloss (0.001 Nm on every Adroit joint) is dropped: it is 0.1 % of the
                // weakest servo's torque per radian and would cost one constraint solve per DoF.
                let _ = j.frictionloss;
                dofs.push(Dof { link, axis, assembly });
            }
            for c in &robot.couplings {
                let (a, b) = (dofs[c.leader], dofs[c.follower]);
                mb.add_dof_coupling(MultibodyDofCoupling {
                    link1: a.link,
                    dof1: 0,
                    axis1: a.axis,
                    link2: b.link,
                    dof2: 0,
                    axis2: b.axis,
                    coeff: c.coeff as Real,
                    offset: 0.0,
                });
            }
        }
        let actuator_dof: Vec<(usize, f64)> = robot.actuators.iter().map(|a| (a.joint, a.kp)).collect();
        // Force-limited servos become rapier joint motors (a PD constraint whose impulse is
        // clipped at limit x dt, as a PhysX drive with a force limit); their DoF's damping moves
        // into the motor.
        let mut motor_damping = vec![None; robot.actuators.len()];
        if config.servo_force_limits {
            let mb = mb_joints.get_multibody_mut(mb_index).unwrap();
            for (i, a) in robot.actuators.iter().enumerate() {
                let Some(limit) = a.force_limit.filter(|_| a.kp > 0.0) else { continue };
                let d = dofs[a.joint];
                let damping = robot.joints[a.joint].1.damping;
                mb.damping_mut()[d.assembly] = 0.0;
                let data = &mut mb.link_mut(d.link).unwrap().joint.data;
                let axis = motor_axis(d.axis);
                data.set_motor_model(axis, MotorModel::ForceBased);
                data.set_motor_max_force(axis, limit as Real);
                motor_damping[i] = Some(damping);
            }
        }
        let actuator_lead: Vec<f64> = robot
            .actuators
            .iter()
            .map(|a| if a.kp > 0.0 { robot.joints[a.joint].1.damping / a.kp } else { 0.0 })
            .collect();

        // Object.
        let object = match object {
            Some(spec) => Some(Self::insert_object(&mut bodies, &mut colliders, spec)?),
            None => None,
        };

        // Goal marker (inserted last, so that it leaves the handle order of the rest alone): upstream's green translucent site; visual only, it never collides.
        let marker = bodies.insert(RigidBodyBuilder::kinematic_position_based().translation(Vector::new(0.0, 0.0, 0.2)).build());
        colliders.insert_with_parent(
            ColliderBuilder::ball(MARKER_RADIUS as Real)
                .density(0.0)
                .collision_groups(InteractionGroups::none())
                .solver_groups(InteractionGroups::none())
                .build(),
            marker,
            &mut bodies,
        );

        let mut params = IntegrationParameters::default();
        params.dt = config.timestep as Real;
        params.num_solver_iterations = config.solver_iterations.max(1);
        params.num_internal_pgs_iterations = config.pgs_iterations.max(1);
        params.contact_softness.natural_frequency = config.contact_frequency as Real;
        params.contact_softness.damping_ratio = config.contact_damping_ratio as Real;
        params.normalized_allowed_linear_error = config.allowed_linear_error as Real;
        params.friction_model = if config.coulomb_friction { FrictionModel::Coulomb } else { FrictionModel::Simplified };
        let ctrl = vec![0.0; robot.actuators.len()];
        let ctrl_velocity = ctrl.clone();
        let mut scene = Scene {
            robot,
            config,
            state: PhysState {
                bodies,
                colliders,
                multibody_joints: mb_joints,
                impulse_joints: ImpulseJointSet::new(),
                islands: IslandManager::new(),
                broad_phase: DefaultBroadPhase::default(),
                narrow_phase: NarrowPhase::new(),
                ctrl,
                ctrl_velocity,
            },
            pipeline: PhysicsPipeline::new(),
            ccd: CCDSolver::new(),
            soft_bodies: SoftBodySet::new(),
            params,
            body_rb,
            body_offset,
            dofs,
            multibody: mb_index,
            body_colliders,
            robot_colliders,
            table,
            marker,
            object,
            extras: vec![],
            actuator_dof,
            motor_damping,
            actuator_lead,
        };
        let zero = vec![0.0; scene.robot.dof()];
        scene.set_qpos(&zero)?;
        scene.set_ctrl(&scene.ctrl_for_qpos(&zero))?;
        Ok(scene)
    }

    fn insert_object(bodies: &mut RigidBodySet, colliders: &mut ColliderSet, spec: ObjectSpec) -> Result<ObjectHandles> {
        let body = bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, 0.0, spec.origin_height as Real))
                .can_sleep(false)
                .build(),
        );
        let mut handles = vec![];
        let mut lowest = Real::MAX;
        for (k, piece) in spec.pieces.iter().enumerate() {
            let (shape, local) = piece_shape(piece, &spec.id, k)?;
            let mut builder = ColliderBuilder::new(shape)
                .position(self::pose(&local))
                .friction(spec.friction as Real)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .collision_groups(groups(GROUP_OBJECT, GROUP_HAND | GROUP_ARM | GROUP_TABLE | GROUP_OBJECT | GROUP_PARTICLE));
            builder = match &spec.piece_masses {
                Some(m) => builder.mass(m[k] as Real),
                None => builder.density(spec.density as Real),
            };
            let collider = builder.build();
            lowest = lowest.min(collider.shape().compute_aabb(collider.position()).mins.z);
            handles.push(colliders.insert_with_parent(collider, body, bodies));
        }
        // Start upright, resting on the table (the MJCF origin height is not always the resting one).
        bodies[body].set_translation(Vector::new(0.0, 0.0, -lowest), true);
        Ok(ObjectHandles { body, colliders: handles, spec })
    }

    /// Adds a free dynamic body made of `pieces` (object frame) with the given total mass, at
    /// `pose`; it collides like the manipulated object (hand, table, objects, particles).
    /// Returns its index in [`Scene::extras`]. Bodies added before [`Scene::snapshot`] are part
    /// of the snapshot.
    pub fn add_body(&mut self, id: &str, pieces: &[Piece], mass: f64, friction: f64, pose: &Isometry3<f64>) -> Result<usize> {
        let volume: f64 = pieces.iter().map(crate::model::objects::piece_volume).sum();
        if !(mass > 0.0 && volume > 0.0) {
            return Err(VividexError::Value(format!("body {id}: mass ({mass}) and volume ({volume}) must be positive")));
        }
        let PhysState { bodies, colliders, .. } = &mut self.state;
        let body = bodies.insert(RigidBodyBuilder::dynamic().pose(self::pose(pose)).can_sleep(false).build());
        for (k, piece) in pieces.iter().enumerate() {
            let (shape, local) = piece_shape(piece, id, k)?;
            let c = ColliderBuilder::new(shape)
                .position(self::pose(&local))
                .density((mass / volume) as Real)
                .friction(friction as Real)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .collision_groups(groups(GROUP_OBJECT, GROUP_HAND | GROUP_ARM | GROUP_TABLE | GROUP_OBJECT | GROUP_PARTICLE))
                .build();
            colliders.insert_with_parent(c, body, bodies);
        }
        self.extras.push(body);
        Ok(self.extras.len() - 1)
    }

    /// Adds a free ball (a particle) of `radius` and `mass` at `center`, with linear damping
    /// `damping` (1/s). Returns its index in [`Scene::extras`].
    pub fn add_ball(&mut self, radius: f64, mass: f64, friction: f64, damping: f64, center: &Vector3<f64>) -> usize {
        let PhysState { bodies, colliders, .. } = &mut self.state;
        let body = bodies.insert(
            RigidBodyBuilder::dynamic().translation(v(center)).linear_damping(damping as Real).can_sleep(false).build(),
        );
        let c = ColliderBuilder::ball(radius as Real)
            .mass(mass as Real)
            .friction(friction as Real)
            .friction_combine_rule(CoefficientCombineRule::Max)
            .collision_groups(groups(GROUP_PARTICLE, GROUP_HAND | GROUP_ARM | GROUP_TABLE | GROUP_OBJECT | GROUP_PARTICLE | GROUP_OBJECT_LINING))
            .build();
        colliders.insert_with_parent(c, body, bodies);
        self.extras.push(body);
        self.extras.len() - 1
    }

    /// Gives the object a particle-only lining: `pieces` (object frame, massless) collide with the
    /// particles only, and the object's own pieces stop colliding with them. Used for the pour
    /// mug, whose YCB convex-hull pieces let resting 1 cm balls sink by several millimetres (and a
    /// convex-hull object sinks into the table: 2 mm for a 8.5 cm disc, 4 mm for 25 cm, where the
    /// same cylinder primitive rests exactly); primitives are exact. The object's dynamics with
    /// the hand and the table are unchanged.
    pub fn line_object_for_particles(&mut self, pieces: &[Piece]) -> Result<()> {
        let Some(o) = &self.object else { return Ok(()) };
        let (body, handles, friction) = (o.body, o.colliders.clone(), o.spec.friction);
        for h in handles {
            self.state.colliders[h].set_collision_groups(groups(GROUP_OBJECT, GROUP_HAND | GROUP_ARM | GROUP_TABLE | GROUP_OBJECT));
        }
        for (k, piece) in pieces.iter().enumerate() {
            let (shape, local) = piece_shape(piece, "lining", k)?;
            let c = ColliderBuilder::new(shape)
                .position(pose(&local))
                .density(0.0)
                .friction(friction as Real)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .collision_groups(groups(GROUP_OBJECT_LINING, GROUP_PARTICLE))
                .build();
            let PhysState { bodies, colliders, .. } = &mut self.state;
            colliders.insert_with_parent(c, body, bodies);
        }
        Ok(())
    }

    /// World pose of extra body `i`.
    pub fn extra_pose(&self, i: usize) -> Isometry3<f64> {
        to_iso(self.state.bodies[self.extras[i]].position())
    }

    /// World linear and angular velocity of extra body `i`.
    pub fn extra_velocity(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        let rb = &self.state.bodies[self.extras[i]];
        (to_v3(rb.linvel()), to_v3(rb.angvel()))
    }

    /// Teleports extra body `i` with zero velocity.
    pub fn set_extra_pose(&mut self, i: usize, iso: &Isometry3<f64>) {
        let rb = &mut self.state.bodies[self.extras[i]];
        rb.set_position(pose(iso), true);
        rb.set_linvel(Vector::ZERO, true);
        rb.set_angvel(Vector::ZERO, true);
    }

    /// Lowest point (world z) of extra body `i`'s colliders.
    pub fn extra_lowest_z(&self, i: usize) -> f64 {
        let rb = &self.state.bodies[self.extras[i]];
        rb.colliders()
            .iter()
            .map(|&c| {
                let col = &self.state.colliders[c];
                col.shape().compute_aabb(col.position()).mins.z as f64
            })
            .fold(f64::INFINITY, f64::min)
    }

    fn mb(&self) -> &Multibody {
        self.state.multibody_joints.get_multibody(self.multibody).unwrap()
    }

    fn mb_mut(&mut self) -> &mut Multibody {
        self.state.multibody_joints.get_multibody_mut(self.multibody).unwrap()
    }

    /// Joint positions in qpos order.
    pub fn qpos(&self) -> Vec<f64> {
        let mb = self.mb();
        self.dofs.iter().map(|d| mb.link(d.link).unwrap().joint().coords()[d.axis] as f64).collect()
    }

    /// Joint velocities in qpos order.
    pub fn qvel(&self) -> Vec<f64> {
        let vel = self.mb().generalized_velocity();
        self.dofs.iter().map(|d| vel[d.assembly] as f64).collect()
    }

    /// Teleports the robot to joint positions `q` with zero velocity.
    pub fn set_qpos(&mut self, q: &[f64]) -> Result<()> {
        check_len("qpos", q, self.robot.dof())?;
        check_finite("qpos", q)?;
        let current = self.qpos();
        let ndofs = self.mb().ndofs();
        let mut disp = vec![0.0 as Real; ndofs];
        for (i, d) in self.dofs.iter().enumerate() {
            disp[d.assembly] = (q[i] - current[i]) as Real;
        }
        let mb = self.mb_mut();
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        let idx = self.multibody;
        let PhysState { bodies, multibody_joints, .. } = &mut self.state;
        let mb = multibody_joints.get_multibody_mut(idx).unwrap();
        mb.forward_kinematics(bodies, false);
        mb.update_rigid_bodies(bodies, false);
        Ok(())
    }

    /// Control targets whose servos hold `q` (clipped to the control ranges).
    pub fn ctrl_for_qpos(&self, q: &[f64]) -> Vec<f64> {
        self.robot
            .actuators
            .iter()
            .map(|a| q[a.joint].clamp(a.ctrlrange.0, a.ctrlrange.1))
            .collect()
    }

    /// Current control targets (one per actuator).
    pub fn ctrl(&self) -> &[f64] {
        &self.state.ctrl
    }

    /// Sets the servo targets (one per actuator, clipped to the control ranges), with zero
    /// velocity targets.
    pub fn set_ctrl(&mut self, ctrl: &[f64]) -> Result<()> {
        self.apply_ctrl(ctrl, None)
    }

    /// Sets the servo targets and their velocity targets (rad/s or m/s, one per actuator).
    ///
    /// A servo is the implicit spring `kp (rest - q)` plus the joint's damping `-c qdot`; a
    /// velocity target `v` moves the rest point to `ctrl + (c / kp) v`, which adds the force
    /// `c v`: the drive force becomes `kp (ctrl - q) + c (v - qdot)`.
    pub fn set_ctrl_with_velocity(&mut self, ctrl: &[f64], velocity: &[f64]) -> Result<()> {
        // `apply_ctrl` checks `ctrl`.
        check_len("ctrl velocity", velocity, self.robot.actuators.len())?;
        check_finite("ctrl velocity", velocity)?;
        self.apply_ctrl(ctrl, Some(velocity))
    }

    /// Clips and applies the targets; `None` = zero velocity targets (no per-servo lead term).
    fn apply_ctrl(&mut self, ctrl: &[f64], velocity: Option<&[f64]>) -> Result<()> {
        check_len("ctrl", ctrl, self.robot.actuators.len())?;
        check_finite("ctrl", ctrl)?;
        let clipped: Vec<f64> = ctrl
            .iter()
            .zip(&self.robot.actuators)
            .map(|(c, a)| c.clamp(a.ctrlrange.0, a.ctrlrange.1))
            .collect();
        let targets: Vec<(Dof, f64, f64, f64, Option<f64>)> = self
            .actuator_dof
            .iter()
            .enumerate()
            .map(|(a, &(j, kp))| {
                let vel = velocity.map_or(0.0, |v| v[a]);
                (self.dofs[j], kp, clipped[a], vel, self.motor_damping[a])
            })
            .collect();
        let leads = &self.actuator_lead;
        let mb = self.state.multibody_joints.get_multibody_mut(self.multibody).unwrap();
        for (lead, (d, kp, target, vel, motor)) in leads.iter().zip(targets) {
            let joint = &mut mb.link_mut(d.link).unwrap().joint;
            match motor {
                // Drive force kp (target - q) + c (vel - qdot), clipped at the limit by the solver.
                Some(c) => {
                    joint.data.set_motor(motor_axis(d.axis), target as Real, vel as Real, kp as Real, c as Real);
                }
                None => joint.set_spring(d.axis, kp as Real, (target + lead * vel) as Real),
            }
        }
        self.state.ctrl = clipped;
        match velocity {
            Some(v) => self.state.ctrl_velocity.copy_from_slice(v),
            None => self.state.ctrl_velocity.fill(0.0),
        }
        Ok(())
    }

    /// The servos' velocity targets.
    pub fn ctrl_velocity(&self) -> &[f64] {
        &self.state.ctrl_velocity
    }

    /// Advances one control step (`substeps` physics steps) with the current targets.
    pub fn step(&mut self) {
        for _ in 0..self.config.substeps {
            self.physics_step();
        }
    }

    /// One physics step.
    pub fn physics_step(&mut self) {
        let s = &mut self.state;
        self.pipeline.step(
            Vector::new(0.0, 0.0, -self.config.gravity as Real),
            &self.params,
            &mut s.islands,
            &mut s.broad_phase,
            &mut s.narrow_phase,
            &mut s.bodies,
            &mut s.colliders,
            &mut s.impulse_joints,
            &mut s.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// Saves the full state.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot(Box::new(self.state.clone()))
    }

    /// Restores a saved state exactly.
    pub fn restore(&mut self, snap: &Snapshot) {
        self.state = (*snap.0).clone();
    }

    /// World pose of robot body `i`.
    pub fn body_pose(&self, i: usize) -> Isometry3<f64> {
        let rb = &self.state.bodies[self.body_rb[i]];
        to_iso(rb.position()) * self.body_offset[i]
    }

    /// Linear and angular velocity (world frame) of robot body `i` at its frame origin.
    pub fn body_velocity(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        let rb = &self.state.bodies[self.body_rb[i]];
        let p = self.body_pose(i).translation.vector;
        let lin = rb.velocity_at_point(v(&p));
        (to_v3(lin), to_v3(rb.angvel()))
    }

    /// Moves the goal marker.
    pub fn set_marker(&mut self, p: &Vector3<f64>) {
        self.state.bodies[self.marker].set_translation(v(p), true);
    }

    /// Position of the goal marker.
    pub fn marker_position(&self) -> Vector3<f64> {
        to_v3(self.state.bodies[self.marker].translation())
    }

    /// Whether anything touches the marker (never, by construction; checked by the tests).
    pub fn marker_touched(&self) -> bool {
        let Some(&c) = self.state.bodies[self.marker].colliders().first() else { return false };
        self.state.narrow_phase.contact_pairs_with(c).any(|p| p.has_any_active_contact())
    }

    /// World pose of the object body origin.
    pub fn object_pose(&self) -> Option<Isometry3<f64>> {
        self.object.as_ref().map(|o| to_iso(self.state.bodies[o.body].position()))
    }

    /// World position of the object's centre of mass.
    pub fn object_com(&self) -> Option<Vector3<f64>> {
        self.object.as_ref().map(|o| to_v3(self.state.bodies[o.body].center_of_mass()))
    }

    /// Object linear and angular velocity (at the COM).
    pub fn object_velocity(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        self.object.as_ref().map(|o| {
            let rb = &self.state.bodies[o.body];
            (to_v3(rb.linvel()), to_v3(rb.angvel()))
        })
    }

    /// Object mass (kg).
    pub fn object_mass(&self) -> Option<f64> {
        self.object.as_ref().map(|o| self.state.bodies[o.body].mass() as f64)
    }

    /// Teleports the object (body origin pose) with zero velocity.
    pub fn set_object_pose(&mut self, iso: &Isometry3<f64>) {
        if let Some(o) = &self.object {
            let rb = &mut self.state.bodies[o.body];
            rb.set_position(pose(iso), true);
            rb.set_linvel(Vector::ZERO, true);
            rb.set_angvel(Vector::ZERO, true);
        }
    }

    /// Makes the object kinematic (moved by [`Self::set_object_kinematic_target`]) or dynamic.
    pub fn set_object_kinematic(&mut self, kinematic: bool) {
        if let Some(o) = &self.object {
            let t = if kinematic { RigidBodyType::KinematicPositionBased } else { RigidBodyType::Dynamic };
            self.state.bodies[o.body].set_body_type(t, true);
        }
    }

    /// Next pose of a kinematic object.
    pub fn set_object_kinematic_target(&mut self, iso: &Isometry3<f64>) {
        if let Some(o) = &self.object {
            self.state.bodies[o.body].set_next_kinematic_position(pose(iso));
        }
    }

    /// Whether colliders `a` and `b` are in contact.
    pub fn pair_touching(&self, a: ColliderHandle, b: ColliderHandle) -> bool {
        self.state
            .narrow_phase
            .contact_pair(a, b)
            .map(|p| p.has_any_active_contact())
            .unwrap_or(false)
    }

    fn touching_object(&self, cs: &[ColliderHandle]) -> bool {
        match &self.object {
            Some(o) => cs.iter().any(|&c| o.colliders.iter().any(|&oc| self.pair_touching(c, oc))),
            None => false,
        }
    }

    /// Whether any collider of robot body `i` touches the object.
    pub fn body_touches_object(&self, i: usize) -> bool {
        self.touching_object(&self.body_colliders[i])
    }

    /// Whether any robot collider touches the object.
    pub fn robot_touches_object(&self) -> bool {
        self.touching_object(&self.robot_colliders)
    }

    /// Whether the object touches the table.
    pub fn object_touches_table(&self) -> bool {
        self.touching_object(&[self.table])
    }

    /// Number of contact points between the robot and the object.
    pub fn robot_object_contact_count(&self) -> usize {
        let Some(o) = &self.object else { return 0 };
        let mut n = 0;
        for &c in &self.robot_colliders {
            for &oc in &o.colliders {
                if let Some(p) = self.state.narrow_phase.contact_pair(c, oc) {
                    n += p.manifolds().iter().map(|m| m.data.solver_contacts.len()).sum::<usize>();
                }
            }
        }
        n
    }

    /// Total normal and tangential contact force (N) between the robot and the object over the
    /// last physics step.
    pub fn robot_object_contact_force(&self) -> (f64, f64) {
        let Some(o) = &self.object else { return (0.0, 0.0) };
        let (mut n, mut t) = (0.0, 0.0);
        for &c in &self.robot_colliders {
            for &oc in &o.colliders {
                if let Some(p) = self.state.narrow_phase.contact_pair(c, oc) {
                    for m in p.manifolds().iter() {
                        for pt in &m.points {
                            n += pt.data.impulse as f64;
                            let ti = pt.data.tangent_impulse;
                            t += (ti.x as f64).hypot(ti.y as f64);
                        }
                    }
                }
            }
        }
        let dt = self.config.timestep;
        (n / dt, t / dt)
    }

    /// Deepest penetration (m, >= 0) between any robot collider and the object.
    pub fn max_robot_object_penetration(&self) -> f64 {
        let Some(o) = &self.object else { return 0.0 };
        let mut depth: f64 = 0.0;
        for &c in &self.robot_colliders {
            for &oc in &o.colliders {
                if let Some(p) = self.state.narrow_phase.contact_pair(c, oc) {
                    for m in p.manifolds().iter() {
                        for pt in &m.points {
                            depth = depth.max(-(pt.dist as f64));
                        }
                    }
                }
            }
        }
        depth
    }

    /// Whether every body, joint and velocity is finite.
    pub fn is_finite(&self) -> bool {
        self.qpos().iter().chain(self.qvel().iter()).all(|x| x.is_finite())
            && self.state.bodies.iter().all(|(_, b)| {
                let p = b.position();
                p.translation.is_finite() && b.linvel().is_finite() && b.angvel().is_finite()
            })
    }

    /// Rigid body of robot body `i` (welded bodies share their parent's).
    pub fn body_rigid_body(&self, i: usize) -> RigidBodyHandle {
        self.body_rb[i]
    }

    /// Colliders attached to robot body `i`.
    pub fn body_colliders(&self, i: usize) -> &[ColliderHandle] {
        &self.body_colliders[i]
    }

    /// Read access to the collider set (for rendering and queries).
    pub fn colliders(&self) -> &ColliderSet {
        &self.state.colliders
    }

    /// Read access to the rigid bodies.
    pub fn bodies(&self) -> &RigidBodySet {
        &self.state.bodies
    }
}

/// The rapier shape of an object piece and its pose in the body frame.
pub fn piece_shape(piece: &Piece, id: &str, k: usize) -> Result<(SharedShape, Isometry3<f64>)> {
    Ok(match piece {
        Piece::Convex { points } => {
            let pts: Vec<Vector> = points.iter().map(|p| v(&p.coords)).collect();
            let s = SharedShape::convex_hull(&pts)
                .ok_or_else(|| VividexError::Value(format!("object {id}: piece {k} has a degenerate convex hull")))?;
            (s, Isometry3::identity())
        }
        Piece::Cuboid { half, pose } => (SharedShape::cuboid(half.x as Real, half.y as Real, half.z as Real), *pose),
        Piece::Cylinder { radius, half_height, pose } => (
            SharedShape::cylinder(*half_height as Real, *radius as Real),
            pose * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        ),
        Piece::Capsule { radius, half_height, pose } => (SharedShape::capsule_z(*half_height as Real, *radius as Real), *pose),
    })
}

/// Axis-aligned bounds (body frame) of a piece.
pub fn piece_aabb(piece: &Piece, k: usize) -> Result<(Vector3<f64>, Vector3<f64>)> {
    let (shape, local) = piece_shape(piece, "", k)?;
    let aabb = shape.compute_aabb(&pose(&local));
    Ok((to_v3(aabb.mins), to_v3(aabb.maxs)))
}

/// A point-in-solid test for the union of `pieces` (body frame).
pub fn pieces_containment(pieces: &[Piece]) -> Result<impl Fn(&Point3<f64>) -> bool> {
    let shapes: Vec<(SharedShape, Pose)> = pieces
        .iter()
        .enumerate()
        .map(|(k, piece)| piece_shape(piece, "", k).map(|(s, l)| (s, pose(&l))))
        .collect::<Result<_>>()?;
    Ok(move |p: &Point3<f64>| shapes.iter().any(|(s, m)| s.contains_point(m, v(&p.coords))))
}

fn check_len(what: &str, x: &[f64], n: usize) -> Result<()> {
    if x.len() != n {
        return Err(VividexError::Value(format!("{what} must have shape ({n},), got ({},)", x.len())));
    }
    Ok(())
}

fn check_finite(what: &str, x: &[f64]) -> Result<()> {
    if let Some(i) = x.iter().position(|c| !c.is_finite()) {
        return Err(VividexError::Value(format!("{what}[{i}] is not finite ({})", x[i])));
    }
    Ok(())
}
