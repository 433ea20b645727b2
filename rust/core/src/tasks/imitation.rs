//! The trajectory-guided imitation task shared by relocate, pour and place inside ([MJ] ObjectMimic).
//!
//! Lifecycle, kept apart as in ManiSkill: [`ImitationTask::reset`] (episode initialisation and
//! augmentation) -> [`ImitationTask::step`] (action -> servo targets -> physics) ->
//! [`ImitationTask::evaluate`] (errors, contacts, success) -> [`compute_reward`] (reads only the
//! evaluation) -> [`ImitationTask::observation`].

use super::arm_action::{ArmActionMode, ArmHandAction, DEFAULT_RELATIVE_BOUNDS, MAX_ANGULAR_SPEED, MAX_LINEAR_SPEED};
use super::kind::{TaskKind, TaskScene};
use super::params::{sapien, RewardParams, RewardVariant, TaskParams, DEFAULT_RESIDUAL_FINGER_SCALE, DEFAULT_RESIDUAL_SCALE, SQUEEZE_JOINTS};
use crate::error::{Result, VividexError};
use crate::math::{euler_xyz_intrinsic, rot_z};
use crate::model::hand::Hand;
use crate::model::{adroit, ik, ur5_allegro};
use crate::model::objects::ObjectSpec;
use crate::model::robot::Robot;
use crate::reference::augment::{augment, EpisodeReference, RootFrame};
use crate::reference::root_fit::{fit_root_in_range, RootFit};
use crate::reference::trajectory::Reference;
use crate::sim::{Scene, SimConfig, Snapshot};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::na::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;

/// Train mode terminates early as upstream; test mode runs the fixed horizon.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Train,
    Test,
}

/// How actions map to servo targets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActionMode {
    /// Upstream: a in [-1, 1] maps linearly onto each actuator's control range.
    Absolute,
    /// target = reference target + a * bound * half range (clipped to the control range), with
    /// `bound = scale` for the arm (root and wrist) and `finger_scale` for the finger actuators.
    Residual { scale: f64, finger_scale: f64 },
    /// An arm + hand robot (UR5 + Allegro): the 22-D actions of [`super::arm_action`].
    Arm(ArmActionMode),
}

impl ActionMode {
    /// Parses `"absolute"` or `"residual"` (bounds default to [`DEFAULT_RESIDUAL_SCALE`] and
    /// [`DEFAULT_RESIDUAL_FINGER_SCALE`]).
    pub fn parse(name: &str, scale: Option<f64>, finger_scale: Option<f64>) -> Result<Self> {
        for (what, v) in [("residual_scale", scale), ("residual_finger_scale", finger_scale)] {
            if let Some(x) = v {
                if !(x > 0.0 && x.is_finite()) {
                    return Err(VividexError::Value(format!("{what} must be positive and finite, got {x}")));
                }
            }
        }
        match name {
            "absolute" => Ok(ActionMode::Absolute),
            "residual" => Ok(ActionMode::Residual {
                scale: scale.unwrap_or(DEFAULT_RESIDUAL_SCALE),
                finger_scale: finger_scale.unwrap_or(DEFAULT_RESIDUAL_FINGER_SCALE),
            }),
            other => Err(VividexError::unknown("action_mode", other, &["absolute", "residual"])),
        }
    }

    /// Parses an action mode of `hand`: Adroit [`Self::parse`]; Allegro `"twist"` (upstream [SP]),
    /// `"joint"`, or `"relative"` / `"residual"` (reference + `a * bound`: arm bound `scale` rad,
    /// default 0.1; finger bound `finger_scale` of each half range, default 0.25).
    pub fn parse_for(hand: Hand, name: &str, scale: Option<f64>, finger_scale: Option<f64>) -> Result<Self> {
        if hand == Hand::Adroit {
            return Self::parse(name, scale, finger_scale);
        }
        for (what, v) in [("residual_scale", scale), ("residual_finger_scale", finger_scale)] {
            if let Some(x) = v {
                if !(x > 0.0 && x.is_finite()) {
                    return Err(VividexError::Value(format!("{what} must be positive and finite, got {x}")));
                }
            }
        }
        let names = ["twist", "joint", "relative", "residual"];
        match name {
            "twist" => Ok(ActionMode::Arm(ArmActionMode::Twist)),
            "joint" => Ok(ActionMode::Arm(ArmActionMode::Joint)),
            "relative" | "residual" => {
                let (arm, finger) = DEFAULT_RELATIVE_BOUNDS;
                Ok(ActionMode::Arm(ArmActionMode::Relative {
                    arm_bound: scale.unwrap_or(arm),
                    finger_bound: finger_scale.unwrap_or(finger),
                }))
            }
            other => Err(VividexError::unknown("action_mode (hand 'allegro')", other, &names)),
        }
    }
}

/// Stage of the episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    PreGrasp = 0,
    Manipulation = 1,
    /// After imitation success: hold the last reference frame.
    Hold = 2,
}

/// Configuration of a task instance.
#[derive(Clone, Debug)]
pub struct TaskConfig {
    /// Relocate, pour or place inside (scene additions, success, extra observation).
    pub task: TaskKind,
    pub params: TaskParams,
    pub reward: RewardParams,
    pub mode: Mode,
    /// Augmentation stage 0, 1 or 2 (curriculum).
    pub stage: u8,
    pub action_mode: ActionMode,
    pub sim: SimConfig,
    /// Extra flexion (rad) added to the reference's finger targets during manipulation
    /// ([`super::params::SQUEEZE_JOINTS`]); 0 = the reference as retargeted (upstream).
    pub grasp_squeeze: f64,
    /// Start `grasp_squeeze` at the reference's lift frame (the first manipulation frame whose
    /// reference object is [`SQUEEZE_LIFT_HEIGHT`] above the first one's; ours) instead of at the
    /// end of the pre-grasp (false, the default). The human closes the hand as the object starts
    /// to rise; squeezing 1 rad past the reference's fingers from the end of the pre-grasp closes
    /// them while the palm is still on its way, and the mustard bottle is knocked over (the
    /// scripted grasp of `grasp_check.py` holds it when the squeeze starts halfway to the lift
    /// frame or later and drops it when it starts at the pre-grasp; docs/results.md "Session 30").
    pub grasp_squeeze_at_lift: bool,
    /// Blend b in [0, 1] of the reference's finger targets towards the open hand (finger joints
    /// at 0, clipped into their limits) from the start of the episode until
    /// [`APPROACH_OPEN_EXTRA_STEPS`] steps after the pre-grasp: target = (1 - b) q_ref + b q_open.
    /// Ours: the retargeted fingers close around the object before the palm arrives and push it
    /// away (docs/allegro.md); 0 = the reference as retargeted (upstream). It moves the reference servo
    /// targets (the base of the relative actions, what `reference_actions` replays); rewards still
    /// compare with the reference itself.
    pub approach_open: f64,
    /// UR5 + Allegro: the largest change (rad) of any arm joint from one reference frame to the
    /// next that the per-reset IK may take ([`palm_form_to_arm`]); `None` = unbounded (every
    /// frame's palm pose solved exactly). Ours: near the wrist singularity the exact solution
    /// swings wrist 1 and wrist 3 by up to 2.5 rad in one frame for a palm turn of 11-13 deg, and
    /// the arm cannot follow (docs/allegro.md, "Session 13").
    pub arm_ik_max_step: Option<f64>,
    /// Adroit: re-solve the root joints of every reference frame whose root slides leave their
    /// range, within the joint limits, keeping the palm and fingertips where the unclipped frame
    /// puts them ([`fit_root_in_range`]); false = the reference as augmented (upstream: the
    /// servos clip the slides). Ours: far goals take the moved reference 10-20 cm past the slides'
    /// range, where the committed policies reach SR3 0.02 (docs/results.md, "Session 22").
    pub fit_root_in_range: bool,
    /// Adroit with residual actions: feedback of the object's position error onto the root
    /// slides' servo targets once the object is lifted ([`ObjectServo`]); `None` = off (upstream).
    pub object_servo: Option<ObjectServo>,
    /// A constant displacement (m) of the palm's reference targets for the grasp; `None` = off
    /// (upstream). The rewards still compare with the reference itself.
    /// * Adroit with residual actions: world frame, added to the root slides' reference targets
    ///   from the end of the pre-grasp on (the base of the residual actions, so
    ///   `reference_actions()` includes it). Ours: the human's grasp, replayed, slides off the mug;
    ///   the palm 12 cm further along world +y (towards the mug), 6 cm higher and 3.75 cm along -x
    ///   holds it (docs/results.md, "Session 28").
    /// * UR5 + Allegro (arm action modes): in the frame of the episode's augmentation (it turns
    ///   with the object's random yaw), added to the palm pose the per-reset arm IK solves
    ///   ([`palm_form_to_arm`]): ramped in linearly over the pre-grasp window (0 at its first
    ///   frame, the whole offset at the grasp frame), then whole over the manipulation frames.
    ///   Ours: the human holds the mug `-143304` by its handle and the Allegro's two-finger pinch
    ///   throws it (docs/allegro.md, "Session 14").
    ///
    /// Found per sequence by `vividex grasp-search`.
    pub grasp_palm_offset: Option<Vector3<f64>>,
    /// UR5 + Allegro: the palm offset (m, episode frame, like `grasp_palm_offset`) the carry ends
    /// with; `None` = `grasp_palm_offset` all through the carry. From the reference's lift frame
    /// (the first manipulation frame whose object is [`SQUEEZE_LIFT_HEIGHT`] above the first's)
    /// the arm IK's palm offset goes linearly from `grasp_palm_offset` (zero when that is off) to
    /// this over [`CARRY_OFFSET_RAMP_SHARE`] of the frames left, then holds it. The object is
    /// held by then, so it moves with the palm. Ours: fingertips that push the object before it
    /// rises leave a constant error that the reference's carry keeps (the mug `-143304`'s body
    /// grasp: its lifted replays end 8 cm along -x and 4 cm along +y of the goal,
    /// docs/allegro.md "Session 35").
    pub grasp_carry_offset: Option<Vector3<f64>>,
    /// Where the hand starts an episode.
    pub hand_init: HandInit,
    /// The robot: the Adroit hand ([MJ]) or the UR5 + Allegro ([SP]).
    pub hand: Hand,
}

/// Steps after the end of the pre-grasp during which `approach_open` still opens the fingers (ours:
/// the open-hand replay of docs/allegro.md closes the hand 3 steps after the pre-grasp).
pub const APPROACH_OPEN_EXTRA_STEPS: usize = 3;

/// The object servo (ours; task option `object_servo`): from the end of the pre-grasp on, while
/// the object's centre of mass is [`OBJECT_SERVO_LIFT`] or more above its start, the root slides'
/// targets move the palm by `u = gain e - damping v + integral sum(e dt)` (world frame, m), with
/// `e = p_ref - p`, `p` and `v` the object's position and velocity, `p_ref` the reference object
/// position one step ahead (the observation's first future pose) and the sum over the control
/// steps the servo has acted in this episode (each slide's integral share held within its bound:
/// no wind-up); each slide's share is bounded like a residual
/// (`residual_scale` of its half range) and added to the policy's target before the clip to the
/// slide's range. The kp 175, damping 20 slide servos swing with the hand and a held object
/// when the reference stops (the can's vertical slide, seed 1 of a trained policy: 1 cm above
/// its target, then 3 cm below it 12 steps later), so the object ends 5-10 cm from the goal; the
/// servo turns the zero-residual replay into an object-position controller (docs/results.md,
/// "Session 26"). `reference_actions()` does not include it (it depends on the state).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectServo {
    /// Metres of palm correction per metre of object error.
    pub gain: f64,
    /// Seconds: metres of correction per m/s of object velocity (subtracted; damps the swing).
    pub damping: f64,
    /// 1/s: metres of correction per metre-second of accumulated error (0 = off). The
    /// proportional servo leaves a held object sagging below its reference by the share of its
    /// weight the slides' springs give way to (the sugar box's zero-residual replay: 1.4-1.8 cm
    /// below the goal with gain 4, docs/results.md "Session 30"); the integral removes most of
    /// that (three of four lifted boxes end within 0.3 cm of the goal's height). It does not
    /// remove the mustard bottle's 3 cm (its cause not measured).
    pub integral: f64,
}

/// Largest |component| (m) of `grasp_palm_offset` accepted (the widest root slide's half range).
pub const MAX_GRASP_PALM_OFFSET: f64 = 0.4;

/// Share of the manipulation frames after the lift frame over which `grasp_carry_offset` is
/// ramped in (ours: the correction is whole by the middle of the carry, so that the arm has the
/// rest of it to settle before the episode's end).
pub const CARRY_OFFSET_RAMP_SHARE: f64 = 0.5;

/// Rise (m) of the reference object over its first manipulation frame that marks the lift frame
/// of [`TaskConfig::grasp_squeeze_at_lift`] (the grasp frame of `grasp_check.scripted_grasp`).
pub const SQUEEZE_LIFT_HEIGHT: f64 = 0.01;

/// Height (m) of the object's centre of mass above its start from which the object servo acts
/// (ours: a held object; below it the servo would chase an object still on the table).
pub const OBJECT_SERVO_LIFT: f64 = 0.01;

/// Initial hand configuration at reset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HandInit {
    /// Adroit: all joints at 0 (upstream [MJ]: forearm at (0, -0.7, 0.2)); Allegro: the upstream
    /// UR5 start pose, fingers at 0 ([SP], `ur5_allegro::initial_qpos`).
    #[default]
    Zero,
    /// The first frame of the episode's pre-grasp window (ours): the servos then only have to
    /// follow the reference, not jump to it.
    Reference,
}

impl HandInit {
    /// Parses `"zero"` or `"reference"`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "zero" => Ok(HandInit::Zero),
            "reference" => Ok(HandInit::Reference),
            other => Err(VividexError::unknown("hand_init", other, &["zero", "reference"])),
        }
    }
}

/// The reward and its terms (they sum to `total`).
#[derive(Clone, Copy, Debug, Default)]
pub struct RewardTerms {
    pub pregrasp: f64,
    pub contact: f64,
    pub object: f64,
    pub lift: f64,
    pub hand: f64,
    /// SAPIEN variant only: -1e3 tracking_error^2 - 0.01 sum clip(qvel)^2 (<= 0).
    pub penalty: f64,
    pub total: f64,
}

/// Everything [`compute_reward`] and the info dict need, measured after a step.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    pub stage: u8,
    /// Reference index used for this step (pre-grasp window index, or manipulation index).
    pub ref_index: usize,
    pub pregrasp_error: f64,
    pub pregrasp_success: bool,
    pub object_pos: Vector3<f64>,
    pub object_com: Vector3<f64>,
    pub object_quat: UnitQuaternion<f64>,
    pub object_error: f64,
    pub orientation_error: f64,
    pub hand_error: f64,
    /// Contact of each finger group with the object. Adroit: the 5 distal links (thumb, index,
    /// middle, ring, little); Allegro: thumb, index, middle, ring (each finger's links and tip)
    /// and the palm ([SP] contact groups).
    pub fingertip_contacts: [bool; 5],
    pub robot_object_contact: bool,
    pub object_table_contact: bool,
    pub lifted: bool,
    pub ref_lifted: bool,
    pub goal_distance: f64,
    /// Task success in [0, 1] now ([`TaskScene::success`]).
    pub success: f64,
    /// Arm robots: distance (m) between the palm the drive targets put (FK) and the measured palm.
    pub tracking_error: f64,
    /// Sum of clip(qvel, -1, 1)^2 over the robot joints.
    pub qvel_clipped_sq: f64,
    /// Squared linear speed of the object (m^2/s^2); 0 without an object body.
    pub object_speed_sq: f64,
    /// |v_object - (goal - x_object) / tau|^2 (m^2/s^2), tau = [`RewardParams::hold_approach_time`]; 0 without
    /// an object body.
    pub approach_error_sq: f64,
}

/// Episode metrics (spec section 7), over the manipulation frames of the episode.
#[derive(Clone, Debug, Default)]
pub struct EpisodeMetrics {
    pub sr10: f64,
    pub sr5: f64,
    pub sr3: f64,
    pub final_goal_distance: f64,
    pub e_o: f64,
    pub e_h: f64,
    pub sr_o: f64,
    pub sr_h: f64,
    pub max_lift: f64,
    pub pregrasp_error: f64,
    pub pregrasp_success: bool,
    /// Task success at the last step (relocate: SR10; pour: particle fraction; place inside:
    /// volume fraction).
    pub success: f64,
}

/// Result of one step.
#[derive(Clone, Debug)]
pub struct StepResult {
    pub reward: RewardTerms,
    pub terminated: bool,
    pub truncated: bool,
    pub eval: Evaluation,
}

#[derive(Clone, Debug, Default)]
struct EpisodeState {
    t: usize,
    pregrasp_success: bool,
    pregrasp_error: f64,
    imitation_success: bool,
    object_com_z0: f64,
    object_init: Isometry3<f64>,
    object_errors: Vec<f64>,
    hand_errors: Vec<f64>,
    max_lift: f64,
    done: bool,
    /// Servo targets at reset (the arm modes' previous targets at step 0).
    initial_ctrl: Vec<f64>,
    /// The object servo's accumulated error (m s, world frame; [`ObjectServo::integral`]).
    servo_error_sum: Vector3<f64>,
    /// First episode step whose servo targets carry `grasp_squeeze` (p - 1 with the pre-grasp's
    /// p steps; later with [`TaskConfig::grasp_squeeze_at_lift`]).
    squeeze_from: usize,
    /// The last step's action as the same env without the object servo would need it
    /// ([`ImitationTask::applied_action`]; empty before the first step).
    applied_action: Vec<f64>,
}

/// Cached body indices of the robot's hand.
#[derive(Clone, Debug)]
struct HandIndex {
    /// The bodies of `robot_jpos`: palm, then the fingertips (Adroit 6, Allegro 5).
    tracked: Vec<usize>,
    /// Bodies of each contact group ([`Evaluation::fingertip_contacts`]).
    contact_groups: [Vec<usize>; 5],
    /// Bodies whose poses and velocities the observation holds.
    points: Vec<usize>,
    grasp_site: (usize, Vector3<f64>),
    tip_sites: Vec<(usize, Vector3<f64>)>,
}

fn hand_index(robot: &Robot, hand: Hand) -> Result<HandIndex> {
    let idx = |n: &str| robot.body_index(n).ok_or_else(|| VividexError::Value(format!("robot has no body '{n}'")));
    let all = |names: &[&str]| names.iter().map(|n| idx(n)).collect::<Result<Vec<usize>>>();
    if hand == Hand::Allegro {
        let tracked = all(&ur5_allegro::JPOS_BODIES)?;
        let groups = ur5_allegro::CONTACT_GROUPS;
        let contact_groups = [all(groups[0])?, all(groups[1])?, all(groups[2])?, all(groups[3])?, all(groups[4])?];
        let points = all(&ur5_allegro::observed_bodies())?;
        let tip_sites = tracked[1..].iter().map(|&b| (b, Vector3::zeros())).collect();
        return Ok(HandIndex { grasp_site: (tracked[0], Vector3::zeros()), tracked, contact_groups, points, tip_sites });
    }
    let tracked = all(&adroit::JPOS_BODIES)?;
    let d = all(&["thdistal", "ffdistal", "mfdistal", "rfdistal", "lfdistal"])?;
    let contact_groups = [vec![d[0]], vec![d[1]], vec![d[2]], vec![d[3]], vec![d[4]]];
    let points: Vec<usize> = robot.bodies.iter().enumerate().filter(|(_, b)| b.name.ends_with("_point")).map(|(i, _)| i).collect();
    let site = |body: &str, site: &str, fallback: [f64; 3]| -> Result<(usize, Vector3<f64>)> {
        let b = idx(body)?;
        let p = robot.bodies[b].sites.iter().find(|(n, _)| n == site).map(|(_, p)| *p).unwrap_or(Vector3::from(fallback));
        Ok((b, p))
    };
    Ok(HandIndex {
        tracked,
        contact_groups,
        points,
        grasp_site: site("palm", "S_grasp", [0.007, -0.05, 0.07])?,
        tip_sites: vec![
            site("thdistal", "S_thtip", [0.0, 0.0, 0.0275])?,
            site("ffdistal", "S_fftip", [0.0, 0.0, 0.026])?,
            site("mfdistal", "S_mftip", [0.0, 0.0, 0.026])?,
            site("rfdistal", "S_rftip", [0.0, 0.0, 0.026])?,
            site("lfdistal", "S_lftip", [0.0, 0.0, 0.026])?,
        ],
    })
}

/// One environment instance.
pub struct ImitationTask {
    pub config: TaskConfig,
    pub scene: Scene,
    pub reference: Arc<Reference>,
    pub episode: EpisodeReference,
    /// The task's containers and particles.
    pub task_scene: TaskScene,
    root: RootFrame,
    hand: HandIndex,
    initial: Snapshot,
    rng: ChaCha8Rng,
    state: EpisodeState,
    last_eval: Evaluation,
    /// What the last reset's [`fit_root_in_range`] changed (zero when the option is off).
    root_fit: RootFit,
    /// (actuator, world direction) of the root slides the [`ObjectServo`] and the
    /// `grasp_palm_offset` move (empty when both are off).
    root_slides: Vec<(usize, Vector3<f64>)>,
}

/// Size of the state observation (spec section 3: 346 for relocate with the Adroit hand: 30
/// joints, 16 points, 5 fingertips; 392 with the UR5 + Allegro: 22 joints, 21 points, 4 tips).
pub fn observation_size(robot_dof: usize, points: usize, tips: usize) -> usize {
    let bodies = points + 1;
    (robot_dof + 6) + bodies * 3 + bodies * 4 + (robot_dof + 6) + bodies * 6 + 21 + 3 + 3 * tips + 3 + 3 + 8
}

/// The world frame as the "root" of a reference whose qpos starts with a world pose
/// `(x, y, z, rx, ry, rz)` (the Allegro palm form of [`crate::reference::allegro`]).
fn world_root() -> RootFrame {
    RootFrame { base: Isometry3::identity() }
}

/// Replaces the palm-form qpos of an Allegro episode (palm world pose + fingers) by UR5 + Allegro
/// joints: damped least squares on the palm, warm-started frame to frame from `q_start`
/// (pre-grasp window, then the manipulation frames). With `max_step`, every frame after the first
/// keeps each arm joint within `max_step` rad of the previous frame's (`ik::solve_pose_within`).
/// With `offset` (world frame, m), the palm targets move by `offset` scaled by a ramp: from 0 at
/// the first pre-grasp frame to 1 at the last, then 1 over the manipulation frames
/// (`TaskConfig::grasp_palm_offset`). With `carry` (world frame, m), the offset then goes from
/// `offset` to `carry` over the carry ([`carry_offset_ramp`]; `TaskConfig::grasp_carry_offset`).
/// Returns the worst palm position error (m), measured against the moved targets.
fn palm_form_to_arm(robot: &Robot, palm: usize, q_start: &[f64], episode: &mut EpisodeReference, max_step: Option<f64>, offset: Option<Vector3<f64>>, carry: Option<Vector3<f64>>) -> f64 {
    let mut q = q_start.to_vec();
    let mut worst = 0.0f64;
    let arm = ur5_allegro::ARM_DOF;
    let mut first = true;
    let n_pre = episode.pre_qpos.len();
    let carry_ramp = carry_offset_ramp(&episode.object_pos);
    let grasp = offset.unwrap_or_else(Vector3::zeros);
    for (part, frames) in [&mut episode.pre_qpos, &mut episode.qpos].into_iter().enumerate() {
        for (i, f) in frames.iter_mut().enumerate() {
            let ramp = if part == 1 || n_pre < 2 { 1.0 } else { i as f64 / (n_pre - 1) as f64 };
            let mut shift = grasp * ramp;
            if let (Some(c), 1) = (carry, part) {
                shift += (c - grasp) * carry_ramp(i);
            }
            let target = Isometry3::from_parts(
                Translation3::new(f[0] + shift.x, f[1] + shift.y, f[2] + shift.z),
                euler_xyz_intrinsic(f[3], f[4], f[5]),
            );
            q[arm..].copy_from_slice(&f[arm..]);
            let bound = if first { None } else { max_step };
            first = false;
            let (sol, ep, _) = ik::solve_pose_within(robot, &q, palm, 0..arm, &target, 300, bound);
            worst = worst.max(ep);
            q = sol;
            f.copy_from_slice(&q);
        }
    }
    worst
}

/// The share (0 to 1) of `grasp_carry_offset` in manipulation frame `i`: 0 up to the lift frame
/// (the first whose object is [`SQUEEZE_LIFT_HEIGHT`] above the first frame's; the last frame if
/// none is), then linear to 1 over [`CARRY_OFFSET_RAMP_SHARE`] of the frames left, then 1.
fn carry_offset_ramp(object_pos: &[Vector3<f64>]) -> impl Fn(usize) -> f64 {
    let n = object_pos.len();
    let z0 = object_pos.first().map_or(0.0, |p| p.z);
    let lift = object_pos.iter().position(|p| p.z >= z0 + SQUEEZE_LIFT_HEIGHT).unwrap_or(n.saturating_sub(1));
    let span = (CARRY_OFFSET_RAMP_SHARE * n.saturating_sub(1 + lift) as f64).max(1.0);
    move |i| ((i as f64 - lift as f64) / span).clamp(0.0, 1.0)
}

impl ImitationTask {
    /// Builds the scene and the task.
    pub fn new(robot: Arc<Robot>, object: ObjectSpec, reference: Arc<Reference>, config: TaskConfig, seed: u64) -> Result<Self> {
        if !config.grasp_squeeze.is_finite() || config.grasp_squeeze.abs() > 2.0 {
            return Err(VividexError::Value(format!("grasp_squeeze must lie in [-2, 2] rad, got {}", config.grasp_squeeze)));
        }
        if config.stage > 2 {
            return Err(VividexError::Value(format!("stage must be 0, 1 or 2, got {}", config.stage)));
        }
        let expected = robot.dof();
        if let Some(q) = reference.qpos.first() {
            if q.len() != expected {
                return Err(VividexError::format(
                    &reference.source,
                    format!("key 'robot_qpos' has {} joints per frame, the robot has {expected}", q.len()),
                ));
            }
        }
        let hand = hand_index(&robot, config.hand)?;
        let root = match config.hand {
            Hand::Adroit => RootFrame::of(&robot),
            Hand::Allegro => world_root(),
        };
        if config.hand == Hand::Allegro && !matches!(config.action_mode, ActionMode::Arm(_)) {
            return Err(VividexError::Value("hand 'allegro' takes the action modes 'twist', 'joint' or 'relative'".into()));
        }
        if config.hand == Hand::Adroit && matches!(config.action_mode, ActionMode::Arm(_)) {
            return Err(VividexError::Value("the 'twist' / 'joint' / 'relative' action modes need hand 'allegro'".into()));
        }
        if config.fit_root_in_range && config.hand != Hand::Adroit {
            return Err(VividexError::Value("fit_root_in_range is an option of hand 'adroit' (the UR5 + Allegro reference is solved by the arm IK)".into()));
        }
        if let Some(servo) = config.object_servo {
            if config.hand != Hand::Adroit || !matches!(config.action_mode, ActionMode::Residual { .. }) {
                return Err(VividexError::Value("object_servo needs hand 'adroit' with action_mode 'residual' (it moves the root slides' targets)".into()));
            }
            for (what, v) in [("gain", servo.gain), ("damping", servo.damping), ("integral", servo.integral)] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(VividexError::Value(format!("object_servo {what} must be a finite number >= 0, got {v}")));
                }
            }
        }
        if let Some(offset) = config.grasp_palm_offset {
            if config.hand == Hand::Adroit && !matches!(config.action_mode, ActionMode::Residual { .. }) {
                return Err(VividexError::Value("grasp_palm_offset with hand 'adroit' needs action_mode 'residual' (it moves the root slides' reference targets)".into()));
            }
            if let Some(v) = offset.iter().find(|v| !(v.is_finite() && v.abs() <= MAX_GRASP_PALM_OFFSET)) {
                return Err(VividexError::Value(format!("grasp_palm_offset components must be finite and lie in [-{MAX_GRASP_PALM_OFFSET}, {MAX_GRASP_PALM_OFFSET}] m, got {v}")));
            }
        }
        if let Some(carry) = config.grasp_carry_offset {
            if config.hand != Hand::Allegro {
                return Err(VividexError::Value("grasp_carry_offset needs hand 'allegro' (it moves the palm targets of the arm IK)".into()));
            }
            if let Some(v) = carry.iter().find(|v| !(v.is_finite() && v.abs() <= MAX_GRASP_PALM_OFFSET)) {
                return Err(VividexError::Value(format!("grasp_carry_offset components must be finite and lie in [-{MAX_GRASP_PALM_OFFSET}, {MAX_GRASP_PALM_OFFSET}] m, got {v}")));
            }
        }
        if config.hand == Hand::Adroit && config.reward.variant == RewardVariant::Sapien {
            return Err(VividexError::Value("reward variant 'sapien' needs hand 'allegro' (its penalties track an arm)".into()));
        }
        let mut scene = Scene::new(robot, Some(object), config.sim.clone())?;
        let task_scene = TaskScene::build(&config.task, &mut scene, &config.params)?;
        let initial = scene.snapshot();
        let mut task = ImitationTask {
            episode: augment(&reference, Some(&root), &Isometry3::identity(), Vector3::new(0.0, 0.0, 0.2), &config.params.tail),
            config,
            scene,
            reference,
            task_scene,
            root,
            hand,
            initial,
            rng: ChaCha8Rng::seed_from_u64(seed),
            state: EpisodeState::default(),
            last_eval: Evaluation::default(),
            root_fit: RootFit::default(),
            root_slides: Vec::new(),
        };
        if task.config.hand == Hand::Adroit && (task.config.object_servo.is_some() || task.config.grasp_palm_offset.is_some()) {
            task.root_slides = task.root_slide_axes();
        }
        task.reset(Some(seed));
        Ok(task)
    }

    /// What the last reset's [`fit_root_in_range`] changed (zero with the option off).
    pub fn root_fit(&self) -> RootFit {
        self.root_fit
    }

    /// Number of actions.
    pub fn action_size(&self) -> usize {
        self.scene.robot.actuators.len()
    }

    /// Size of [`Self::observation`].
    pub fn observation_size(&self) -> usize {
        observation_size(self.scene.robot.dof(), self.hand.points.len(), self.hand.tip_sites.len()) + self.task_scene.observation_size()
    }

    /// Starts an episode. `seed` re-seeds the episode generator (as gymnasium's `reset(seed=...)`).
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let p = &self.config.params;
        // Augmentation draws, always in the same order whatever the stage (stable streams).
        let yaw_u: f64 = self.rng.gen_range(-1.0..=1.0);
        let y_u: f64 = self.rng.gen_range(-1.0..=1.0);
        let goal = Vector3::new(
            self.rng.gen_range(p.goal_x.0..=p.goal_x.1),
            self.rng.gen_range(p.goal_y.0..=p.goal_y.1),
            self.rng.gen_range(p.goal_z.0..=p.goal_z.1),
        );
        // Drawn only by tasks with an x jitter (pour, place inside), after the others, so that
        // relocate's streams are unchanged.
        let x_u: f64 = if p.x_jitter != (0.0, 0.0) { self.rng.gen_range(-1.0..=1.0) } else { 0.0 };
        let stage = self.config.stage;
        let mid_half = |(lo, hi): (f64, f64)| (0.5 * (lo + hi), 0.5 * (hi - lo));
        let yaw = if stage >= p.yaw_from_stage { yaw_u * p.yaw_range } else { 0.0 };
        let (y_mid, y_half) = mid_half(p.y_range);
        let y = p.init_y + if stage >= p.y_from_stage { y_mid + y_u * y_half } else { 0.0 };
        let (x_mid, x_half) = mid_half(p.x_jitter);
        let x = if stage >= 1 { p.init_x + (x_mid + x_u * x_half) } else { p.init_x };
        let goal = if p.goal_relative_to_object { goal + Vector3::new(x, y, 0.0) } else { goal };
        let motion = Isometry3::from_parts(Translation3::new(x, y, 0.0), rot_z(yaw));
        self.episode = augment(&self.reference, Some(&self.root), &motion, goal, &p.tail);
        let rest = match self.config.hand {
            Hand::Adroit => vec![0.0; self.scene.robot.dof()],
            Hand::Allegro => ur5_allegro::initial_qpos(&self.scene.robot),
        };
        self.root_fit = RootFit::default();
        if self.config.fit_root_in_range {
            let bodies: Vec<String> = adroit::JPOS_BODIES.iter().map(|b| b.to_string()).collect();
            // `new` checked the body names (`hand_index`).
            self.root_fit = fit_root_in_range(&self.scene.robot, &bodies, &mut self.episode).expect("the Adroit hand has the jpos bodies");
        }
        if self.config.hand == Hand::Allegro {
            let offset = self.config.grasp_palm_offset.map(|o| motion.rotation * o);
            let carry = self.config.grasp_carry_offset.map(|o| motion.rotation * o);
            palm_form_to_arm(&self.scene.robot, self.hand.tracked[0], &rest, &mut self.episode, self.config.arm_ik_max_step, offset, carry);
        }

        self.scene.restore(&self.initial);
        let q0 = match self.config.hand_init {
            HandInit::Zero => rest,
            HandInit::Reference => self.episode.pre_qpos[0].clone(),
        };
        self.scene.set_qpos(&q0).expect("zero qpos has the robot's size");
        let ctrl = self.scene.ctrl_for_qpos(&q0);
        self.scene.set_ctrl(&ctrl).expect("ctrl of the robot's size");
        let init = self.episode.object_init();
        self.scene.set_object_pose(&init);
        self.task_scene.reset(&mut self.scene, &init);
        let goal = self.episode.goal;
        self.scene.set_marker(&goal);
        self.state = EpisodeState {
            object_com_z0: self.scene.object_com().unwrap().z,
            object_init: init,
            initial_ctrl: ctrl,
            squeeze_from: self.squeeze_from(),
            ..Default::default()
        };
        self.last_eval = self.evaluate();
        self.observation()
    }

    /// First step whose targets carry `grasp_squeeze`: p - 1 (the pre-grasp's p steps, upstream's
    /// timing), or with [`TaskConfig::grasp_squeeze_at_lift`] the step that targets the first
    /// manipulation frame whose reference object is [`SQUEEZE_LIFT_HEIGHT`] above the first one's
    /// (the last frame if none is).
    fn squeeze_from(&self) -> usize {
        let p = self.episode.pregrasp_steps();
        if !self.config.grasp_squeeze_at_lift {
            return p.saturating_sub(1);
        }
        let pos = &self.episode.object_pos;
        let z0 = pos[0].z;
        let j = pos.iter().position(|x| x.z >= z0 + SQUEEZE_LIFT_HEIGHT).unwrap_or(pos.len() - 1);
        // reference_qpos(t) targets frame t - p + 1 from t = p on.
        (p + j).saturating_sub(1)
    }

    /// Servo targets that replay the reference at episode step `t` (before the step).
    pub fn reference_ctrl(&self, t: usize) -> Vec<f64> {
        let p = self.episode.pregrasp_steps();
        let q = self.reference_qpos(t);
        let mut ctrl = if self.config.approach_open != 0.0 && t < p + APPROACH_OPEN_EXTRA_STEPS {
            let b = self.config.approach_open;
            // The finger joints: after the wrist (Adroit) or the arm (Allegro).
            let first = match self.config.hand {
                Hand::Adroit => self.scene.robot.joint_index("WRJ0").map_or(8, |i| i + 1),
                Hand::Allegro => ur5_allegro::ARM_DOF,
            };
            let limits = self.scene.robot.joint_limits();
            let mut q = q.clone();
            for (i, qi) in q.iter_mut().enumerate().skip(first) {
                let open = 0.0f64.clamp(limits[i].0, limits[i].1);
                *qi = (1.0 - b) * *qi + b * open;
            }
            self.scene.ctrl_for_qpos(&q)
        } else if self.config.grasp_squeeze != 0.0 && t >= self.state.squeeze_from {
            let mut q = q.clone();
            let joints: &[(&str, f64)] = match self.config.hand {
                Hand::Adroit => &SQUEEZE_JOINTS,
                Hand::Allegro => &ur5_allegro::SQUEEZE_JOINTS,
            };
            for &(joint, sign) in joints.iter() {
                if let Some(i) = self.scene.robot.joint_index(joint) {
                    q[i] += sign * self.config.grasp_squeeze;
                }
            }
            self.scene.ctrl_for_qpos(&q)
        } else {
            self.scene.ctrl_for_qpos(q)
        };
        if let (Some(offset), true) = (self.config.grasp_palm_offset, t >= p) {
            for &(i, axis) in &self.root_slides {
                let (lo, hi) = self.scene.robot.actuators[i].ctrlrange;
                ctrl[i] = (ctrl[i] + axis.dot(&offset)).clamp(lo, hi);
            }
        }
        ctrl
    }

    fn reference_qpos(&self, t: usize) -> &Vec<f64> {
        let p = self.episode.pregrasp_steps();
        if t < p {
            &self.episode.pre_qpos[t]
        } else {
            let j = (t - p + 1).min(self.episode.len() - 1);
            &self.episode.qpos[j]
        }
    }

    /// Maps servo targets to the action that produces them in the current action mode at step `t`.
    pub fn action_for_ctrl(&self, ctrl: &[f64], t: usize) -> Vec<f64> {
        let acts = &self.scene.robot.actuators;
        match self.config.action_mode {
            ActionMode::Absolute => acts
                .iter()
                .zip(ctrl)
                .map(|(a, c)| {
                    let (lo, hi) = a.ctrlrange;
                    ((c - 0.5 * (lo + hi)) / (0.5 * (hi - lo))).clamp(-1.0, 1.0)
                })
                .collect(),
            ActionMode::Residual { .. } => {
                let base = self.reference_ctrl(t);
                acts.iter()
                    .zip(ctrl)
                    .zip(base)
                    .enumerate()
                    .map(|(i, ((a, c), b))| ((c - b) / (self.residual_bound(i) * 0.5 * (a.ctrlrange.1 - a.ctrlrange.0))).clamp(-1.0, 1.0))
                    .collect()
            }
            ActionMode::Arm(mode) => {
                let prev = if t == 0 { self.state.initial_ctrl.clone() } else { self.reference_ctrl(t - 1) };
                self.arm_action_for(mode, ctrl, &prev, t)
            }
        }
    }

    /// Arm modes: the action that moves the targets from `prev` to `ctrl` at step `t` (twist: the
    /// palm twist between the two targets' FK, which the DLS step reproduces approximately).
    fn arm_action_for(&self, mode: ArmActionMode, ctrl: &[f64], prev: &[f64], t: usize) -> Vec<f64> {
        let robot = &self.scene.robot;
        let limits = robot.joint_limits();
        let arm = ur5_allegro::ARM_DOF;
        let dt = self.config.sim.control_dt();
        let finger = |i: usize| {
            let (lo, hi) = limits[i];
            ((ctrl[i] - 0.5 * (lo + hi)) / (0.5 * (hi - lo))).clamp(-1.0, 1.0)
        };
        let mut a = vec![0.0; ctrl.len()];
        match mode {
            ArmActionMode::Relative { arm_bound, finger_bound } => {
                let r = self.reference_ctrl(t);
                for i in 0..ctrl.len() {
                    let (lo, hi) = limits[i];
                    let bound = if i < arm { arm_bound } else { finger_bound * 0.5 * (hi - lo) };
                    a[i] = ((ctrl[i] - r[i]) / bound).clamp(-1.0, 1.0);
                }
            }
            ArmActionMode::Joint => {
                for (i, ai) in a.iter_mut().enumerate() {
                    *ai = if i < arm { ((ctrl[i] - prev[i]) / (ik::MAX_JOINT_SPEED * dt)).clamp(-1.0, 1.0) } else { finger(i) };
                }
            }
            ArmActionMode::Twist => {
                let palm = self.hand.tracked[0];
                let from = robot.forward_kinematics(prev)[palm];
                let to = robot.forward_kinematics(ctrl)[palm];
                let e = ik::pose_error(&from, &to);
                for k in 0..6 {
                    let scale = if k < 3 { MAX_LINEAR_SPEED } else { MAX_ANGULAR_SPEED };
                    a[k] = (e[k] / dt / scale).clamp(-1.0, 1.0);
                }
                for (i, ai) in a.iter_mut().enumerate().skip(arm) {
                    *ai = finger(i);
                }
            }
        }
        a
    }

    /// The actions that replay this episode's (augmented) reference, one per step of the horizon.
    pub fn reference_actions(&self) -> Vec<Vec<f64>> {
        (0..self.config.params.horizon).map(|t| self.action_for_ctrl(&self.reference_ctrl(t), t)).collect()
    }

    /// Servo targets of `action` at the current step; `reference` = `self.reference_ctrl(t)`,
    /// computed once per step by the caller.
    fn ctrl_for_action(&self, action: &[f64], reference: &[f64]) -> Result<Vec<f64>> {
        let acts = &self.scene.robot.actuators;
        Ok(match self.config.action_mode {
            ActionMode::Absolute => acts
                .iter()
                .zip(action)
                .map(|(a, x)| {
                    let (lo, hi) = a.ctrlrange;
                    0.5 * (lo + hi) + x.clamp(-1.0, 1.0) * 0.5 * (hi - lo)
                })
                .collect(),
            ActionMode::Residual { .. } => {
                acts.iter()
                    .zip(action)
                    .zip(reference)
                    .enumerate()
                    .map(|(i, ((a, x), b))| b + x.clamp(-1.0, 1.0) * self.residual_bound(i) * 0.5 * (a.ctrlrange.1 - a.ctrlrange.0))
                    .collect()
            }
            ActionMode::Arm(mode) => {
                let arm = ArmHandAction { mode, arm_dof: ur5_allegro::ARM_DOF, palm: self.hand.tracked[0], dt: self.config.sim.control_dt() };
                // The previous targets (not the measured joints) are integrated: the drives' lag
                // does not eat the motion (arm_action.rs).
                let prev = self.scene.ctrl().to_vec();
                let targets = arm.targets(&self.scene.robot, &prev, action, Some(reference))?;
                self.scene.ctrl_for_qpos(&targets)
            }
        })
    }

    /// Velocity targets of the servos for the new targets `ctrl` (zero unless the simulator has
    /// `drive_velocity_targets`; then the arm joints of an arm + hand robot get one, as upstream's
    /// SAPIEN drives do, [SP]): in the twist and joint modes the targets' rate of change (the IK
    /// joint velocities), in the relative mode the reference's rate of change (the policy's
    /// offset stays a position correction, so exploration noise is not turned into velocity
    /// kicks). Clipped to +-pi rad/s, the IK's clip.
    fn ctrl_velocity_for(&self, ctrl: &[f64], reference: &[f64]) -> Vec<f64> {
        let mut v = vec![0.0; ctrl.len()];
        let ActionMode::Arm(mode) = self.config.action_mode else { return v };
        if !self.config.sim.drive_velocity_targets {
            return v;
        }
        let dt = self.config.sim.control_dt();
        let (from, to) = match mode {
            ArmActionMode::Relative { .. } => {
                if self.state.t == 0 {
                    return v;
                }
                (self.reference_ctrl(self.state.t - 1), reference.to_vec())
            }
            ArmActionMode::Twist | ArmActionMode::Joint => (self.scene.ctrl().to_vec(), ctrl.to_vec()),
        };
        for (i, a) in self.scene.robot.actuators.iter().enumerate() {
            if a.joint < ur5_allegro::ARM_DOF {
                v[i] = ((to[i] - from[i]) / dt).clamp(-ik::MAX_JOINT_SPEED, ik::MAX_JOINT_SPEED);
            }
        }
        v
    }

    /// Adds the [`ObjectServo`]'s palm correction to the root slides' targets `ctrl` (each share
    /// within the slide's residual bound, the sum clipped to its control range); nothing before
    /// the end of the pre-grasp or below the lift height.
    fn apply_object_servo(&mut self, servo: ObjectServo, ctrl: &mut [f64]) {
        if self.state.t < self.episode.pregrasp_steps() {
            return;
        }
        let (Some(com), Some(pose), Some((v, _))) = (self.scene.object_com(), self.scene.object_pose(), self.scene.object_velocity()) else {
            return;
        };
        if com.z < self.state.object_com_z0 + OBJECT_SERVO_LIFT {
            return;
        }
        let (j, _) = self.reference_phase();
        let k = (j + 1).min(self.episode.len() - 1);
        let e = self.episode.object_pos[k] - pose.translation.vector;
        let u = servo.gain * e - servo.damping * v;
        if servo.integral > 0.0 {
            self.state.servo_error_sum += e * self.config.sim.control_dt();
        }
        for &(i, axis) in &self.root_slides {
            let (lo, hi) = self.scene.robot.actuators[i].ctrlrange;
            let bound = self.residual_bound(i) * 0.5 * (hi - lo);
            let mut share = axis.dot(&u);
            if servo.integral > 0.0 {
                // Anti-wind-up: the integral's own share along this slide stays within the bound.
                let n2 = axis.norm_squared();
                let along = axis.dot(&self.state.servo_error_sum);
                let held = (servo.integral * along).clamp(-bound, bound);
                if n2 > 0.0 && held != servo.integral * along {
                    self.state.servo_error_sum += axis * ((held / servo.integral - along) / n2);
                }
                share += held;
            }
            ctrl[i] = (ctrl[i] + share.clamp(-bound, bound)).clamp(lo, hi);
        }
    }

    /// Rewrites the root slides' entries of `state.applied_action` as the residuals that give the
    /// servo targets `ctrl` without the servo: `(ctrl - reference) / (bound half range)`, not
    /// clipped (up to 2 in size: a residual and a servo share, each within the bound); the other
    /// entries are the action clipped to [-1, 1], as the env applies it.
    fn fold_servo_into_action(&mut self, ctrl: &[f64], reference: &[f64]) {
        let mut applied = std::mem::take(&mut self.state.applied_action);
        for (i, a) in applied.iter_mut().enumerate() {
            *a = a.clamp(-1.0, 1.0);
            if self.root_slides.iter().any(|&(j, _)| j == i) {
                let (lo, hi) = self.scene.robot.actuators[i].ctrlrange;
                *a = (ctrl[i] - reference[i]) / (self.residual_bound(i) * 0.5 * (hi - lo));
            }
        }
        self.state.applied_action = applied;
    }

    /// The last step's action as the same env without the object servo would need it to set the
    /// same servo targets: with [`TaskConfig::object_servo`], the servo's shares folded into the
    /// root slides' residuals (unclipped) and the rest clipped to [-1, 1]; without it, the action
    /// as given. A student trained on these actions (`vividex collect --fold-servo`) runs without
    /// the servo, so without the object's state. Empty before the first step.
    pub fn applied_action(&self) -> &[f64] {
        &self.state.applied_action
    }

    /// (actuator index, world direction of a unit displacement) of the Adroit root slides ARTx,
    /// ARTy, ARTz, from the palm's motion in the forward kinematics (the slides come before any
    /// hinge, so the directions are fixed: world -x, +z, +y).
    fn root_slide_axes(&self) -> Vec<(usize, Vector3<f64>)> {
        let robot = &self.scene.robot;
        let palm = self.hand.tracked[0];
        let q0 = vec![0.0; robot.dof()];
        let p0 = robot.forward_kinematics(&q0)[palm].translation.vector;
        ["ARTx", "ARTy", "ARTz"]
            .iter()
            .filter_map(|name| {
                let j = robot.joint_index(name)?;
                let i = robot.actuators.iter().position(|a| a.joint == j)?;
                let mut q = q0.clone();
                q[j] = 1.0;
                Some((i, robot.forward_kinematics(&q)[palm].translation.vector - p0))
            })
            .collect()
    }

    /// Residual bound of actuator `i` (fraction of its half range): arm (root and wrist joints,
    /// names `AR*`/`WR*`) or finger.
    fn residual_bound(&self, i: usize) -> f64 {
        match self.config.action_mode {
            ActionMode::Residual { scale, finger_scale } => {
                let joint = &self.scene.robot.joints[self.scene.robot.actuators[i].joint].1.name;
                if joint.starts_with("AR") || joint.starts_with("WR") {
                    scale
                } else {
                    finger_scale
                }
            }
            ActionMode::Absolute | ActionMode::Arm(_) => 1.0,
        }
    }

    /// Validates an action (shape and finiteness).
    pub fn check_action(&self, action: &[f64]) -> Result<()> {
        let n = self.action_size();
        if action.len() != n {
            return Err(VividexError::Value(format!("action must have shape ({n},), got ({},)", action.len())));
        }
        if let Some(i) = action.iter().position(|x| !x.is_finite()) {
            return Err(VividexError::Value(format!("action[{i}] is not finite ({})", action[i])));
        }
        Ok(())
    }

    /// Applies an action for one control step.
    pub fn step(&mut self, action: &[f64]) -> Result<StepResult> {
        self.check_action(action)?;
        // The absolute mode does not use the reference.
        let reference = match self.config.action_mode {
            ActionMode::Absolute => Vec::new(),
            _ => self.reference_ctrl(self.state.t),
        };
        let mut ctrl = self.ctrl_for_action(action, &reference)?;
        // Reuses the buffer: no allocation per step after the first.
        self.state.applied_action.clear();
        self.state.applied_action.extend_from_slice(action);
        if let Some(servo) = self.config.object_servo {
            self.apply_object_servo(servo, &mut ctrl);
            self.fold_servo_into_action(&ctrl, &reference);
        }
        let velocity = self.ctrl_velocity_for(&ctrl, &reference);
        self.scene.set_ctrl_with_velocity(&ctrl, &velocity)?;
        self.scene.step();
        self.state.t += 1;
        let eval = self.evaluate();
        let reward = compute_reward(&eval, &self.config.reward);
        let (terminated, truncated) = self.advance(&eval);
        self.last_eval = eval.clone();
        Ok(StepResult { reward, terminated, truncated, eval })
    }

    /// Stage bookkeeping and termination after a step (upstream's `get_termination`).
    fn advance(&mut self, eval: &Evaluation) -> (bool, bool) {
        let r = &self.config.reward;
        let train = self.config.mode == Mode::Train;
        let p = self.episode.pregrasp_steps();
        let l = self.episode.len();
        let t = self.state.t;
        let sapien = r.variant == RewardVariant::Sapien;
        let mut terminated = false;
        if eval.stage == Stage::PreGrasp as u8 {
            // [MJ] terminates on any pre-grasp contact; [SP] (spec section 2) only on failure at
            // the pre-grasp's last step (`pregrasp_contact_terminates` false).
            if train && eval.robot_object_contact && r.pregrasp_contact_terminates {
                terminated = true;
            }
            if t == p {
                self.state.pregrasp_error = eval.pregrasp_error;
                self.state.pregrasp_success = eval.pregrasp_error < r.pregrasp_success_err;
                if train && !self.state.pregrasp_success {
                    terminated = true;
                }
            }
        } else {
            self.state.object_errors.push(eval.object_error);
            self.state.hand_errors.push(eval.hand_error);
            let lift = eval.object_pos.z - self.episode.object_pos[0].z;
            self.state.max_lift = self.state.max_lift.max(lift);
            if eval.stage == Stage::Manipulation as u8 {
                if train && eval.object_error >= r.object_termination_err {
                    terminated = true;
                }
                // [SP]: lost contact after the pre-grasp terminates (spec section 2).
                if train && sapien && !eval.robot_object_contact {
                    terminated = true;
                }
                if t + 1 >= p + l {
                    let ok = eval.robot_object_contact && eval.object_error <= r.imitation_success_err;
                    self.state.imitation_success = ok;
                    if train && !ok && !sapien {
                        terminated = true;
                    }
                }
            } else if train && !eval.robot_object_contact {
                terminated = true;
            }
        }
        let truncated = !terminated && t >= self.config.params.horizon;
        self.state.done = terminated || truncated;
        (terminated, truncated)
    }

    /// Measures the scene against the reference (no side effects).
    pub fn evaluate(&self) -> Evaluation {
        let t = self.state.t;
        let p = self.episode.pregrasp_steps();
        let l = self.episode.len();
        let poses: Vec<Isometry3<f64>> = self.hand.tracked.iter().map(|&b| self.scene.body_pose(b)).collect();
        let n = poses.len();
        let pos = |k: usize| poses[k].translation.vector;
        let obj = self.scene.object_pose().unwrap();
        let com = self.scene.object_com().unwrap();
        let object_pos = obj.translation.vector;
        // Steps 1..=P compare the hand with the pre-grasp window; later steps follow the manipulation
        // reference (index t - P), frozen on its last frame after imitation success.
        let stage = if t <= p {
            Stage::PreGrasp
        } else if self.state.imitation_success {
            Stage::Hold
        } else {
            Stage::Manipulation
        };
        let mut e = Evaluation {
            stage: stage as u8,
            object_pos,
            object_com: com,
            object_quat: obj.rotation,
            ..Default::default()
        };
        for (k, group) in self.hand.contact_groups.iter().enumerate() {
            e.fingertip_contacts[k] = group.iter().any(|&b| self.scene.body_touches_object(b));
        }
        if self.config.hand == Hand::Allegro {
            // The palm the drive targets ask for against the measured one ([SP] tracking penalty).
            let targets = self.scene.ctrl();
            let palm = self.hand.tracked[0];
            e.tracking_error = (self.scene.robot.forward_kinematics(targets)[palm].translation.vector - pos(0)).norm();
        }
        e.qvel_clipped_sq = self.scene.qvel().iter().map(|v| v.clamp(-sapien::QVEL_CLIP, sapien::QVEL_CLIP).powi(2)).sum();
        // One read of the object's linear velocity feeds both hold-phase speed terms.
        let object_velocity = self.scene.object_velocity().map(|(v, _)| v);
        e.object_speed_sq = object_velocity.map_or(0.0, |v| v.norm_squared());
        e.robot_object_contact = self.scene.robot_touches_object();
        e.object_table_contact = self.scene.object_touches_table();
        e.goal_distance = (object_pos - self.episode.goal).norm();
        e.approach_error_sq = object_velocity.map_or(0.0, |v| {
            (v - (self.episode.goal - object_pos) / self.config.reward.hold_approach_time).norm_squared()
        });
        match stage {
            Stage::PreGrasp => {
                let k = t.saturating_sub(1).min(p - 1);
                e.ref_index = k;
                let refs = &self.episode.pre_jpos[k];
                // [MJ]: palm and fingertips; [SP]: the 4 fingertips only (spec section 2).
                let first = if self.config.reward.variant == RewardVariant::Sapien { 1 } else { 0 };
                e.pregrasp_error = (first..n).map(|i| (pos(i) - refs[i]).norm()).sum::<f64>() / (n - first) as f64;
                e.pregrasp_success = self.state.pregrasp_success;
                // Object error against the first manipulation frame (for the info dict).
                e.object_error = (object_pos - self.episode.object_pos[0]).norm();
            }
            _ => {
                let j = (t - p).min(l - 1);
                e.ref_index = j;
                let ref_pos = self.episode.object_pos[j];
                e.object_error = (object_pos - ref_pos).norm();
                e.orientation_error = obj.rotation.angle_to(&self.episode.object_quat[j]);
                let refs = &self.episode.jpos[j];
                e.hand_error = (1..n).map(|i| (pos(i) - refs[i]).norm()).sum::<f64>() / (n - 1) as f64;
                e.pregrasp_success = self.state.pregrasp_success;
                e.pregrasp_error = self.state.pregrasp_error;
                let z0 = self.episode.object_pos[0].z;
                e.ref_lifted = ref_pos.z >= z0 + self.config.reward.lift_threshold;
            }
        }
        e.lifted = com.z >= self.state.object_com_z0 + self.config.reward.lift_threshold && !e.object_table_contact;
        e.success = self.task_scene.success(&self.scene, e.goal_distance, &self.config.params);
        e
    }

    /// Episode metrics so far (spec section 7).
    pub fn metrics(&self) -> EpisodeMetrics {
        let d = self.last_eval.goal_distance;
        let radii = self.config.params.success_radii;
        let n = self.state.object_errors.len().max(1) as f64;
        let mean = |v: &[f64]| if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
        EpisodeMetrics {
            sr10: (d < radii[0]) as u8 as f64,
            sr5: (d < radii[1]) as u8 as f64,
            sr3: (d < radii[2]) as u8 as f64,
            final_goal_distance: d,
            e_o: mean(&self.state.object_errors),
            e_h: mean(&self.state.hand_errors),
            sr_o: self.state.object_errors.iter().filter(|&&x| x <= self.config.params.eval_object_radius).count() as f64 / n,
            sr_h: self.state.hand_errors.iter().filter(|&&x| x <= self.config.params.eval_hand_radius).count() as f64 / n,
            max_lift: self.state.max_lift,
            pregrasp_error: self.state.pregrasp_error,
            pregrasp_success: self.state.pregrasp_success,
            success: self.last_eval.success,
        }
    }

    /// Current episode step.
    pub fn t(&self) -> usize {
        self.state.t
    }

    /// The last evaluation.
    pub fn last_evaluation(&self) -> &Evaluation {
        &self.last_eval
    }

    /// The upstream state observation (spec section 3), float32.
    pub fn observation(&self) -> Vec<f32> {
        let scene = &self.scene;
        let mut o: Vec<f64> = Vec::with_capacity(self.observation_size());
        let obj = scene.object_pose().unwrap();
        let com = scene.object_com().unwrap();
        let init = &self.state.object_init;
        // qpos: hand joints, object pose relative to the episode start (translation, rotation vector).
        o.extend(scene.qpos());
        o.extend((obj.translation.vector - init.translation.vector).iter());
        o.extend((obj.rotation * init.rotation.inverse()).scaled_axis().iter());
        // positions of the *_point bodies and the object COM.
        let poses: Vec<Isometry3<f64>> = self.hand.points.iter().map(|&b| scene.body_pose(b)).collect();
        for p in &poses {
            o.extend(p.translation.vector.iter());
        }
        o.extend(com.iter());
        // their quaternions (wxyz).
        for p in &poses {
            let q = p.rotation;
            o.extend([q.w, q.i, q.j, q.k]);
        }
        o.extend([obj.rotation.w, obj.rotation.i, obj.rotation.j, obj.rotation.k]);
        // qvel.
        o.extend(scene.qvel());
        let (ov, ow) = scene.object_velocity().unwrap();
        o.extend(ov.iter());
        o.extend(ow.iter());
        // 6-D velocities of those bodies.
        for &b in &self.hand.points {
            let (lin, ang) = scene.body_velocity(b);
            o.extend(lin.iter());
            o.extend(ang.iter());
        }
        o.extend(ov.iter());
        o.extend(ow.iter());
        // Future reference object poses at +1, +5, +10 (quat wxyz, pos).
        let (j, phase) = self.reference_phase();
        let l = self.episode.len();
        for dt in [1, 5, 10] {
            let k = (j + dt).min(l - 1);
            let q = self.episode.object_quat[k];
            o.extend([q.w, q.i, q.j, q.k]);
            o.extend(self.episode.object_pos[k].iter());
        }
        let site = |(b, p): (usize, Vector3<f64>)| (scene.body_pose(b) * Point3::from(p)).coords;
        let grasp = site(self.hand.grasp_site);
        o.extend((grasp - com).iter());
        for &s in &self.hand.tip_sites {
            o.extend((site(s) - com).iter());
        }
        let goal = self.episode.goal;
        o.extend((grasp - goal).iter());
        o.extend((com - goal).iter());
        for f in [1.0, 4.0, 6.0, 8.0] {
            o.push((f * phase).sin());
        }
        for f in [1.0, 4.0, 6.0, 8.0] {
            o.push((f * phase).cos());
        }
        self.task_scene.observe(scene, &mut o);
        o.into_iter().map(|x| x as f32).collect()
    }

    /// (manipulation reference index, phase t = index / L; 0 in pre-grasp).
    fn reference_phase(&self) -> (usize, f64) {
        let p = self.episode.pregrasp_steps();
        let t = self.state.t;
        if t < p {
            (0, 0.0)
        } else {
            let j = (t - p).min(self.episode.len() - 1);
            (j, j as f64 / self.episode.len() as f64)
        }
    }

    /// Robot proprioception (qpos, qvel): the `agent_pos` of point-cloud observations.
    pub fn proprioception(&self) -> Vec<f32> {
        self.scene.qpos().into_iter().chain(self.scene.qvel()).map(|x| x as f32).collect()
    }
}

/// The trajectory-guided reward ([P] Eq. 2-4, [MJ] rewards.py ObjectMimic), from an evaluation.
pub fn compute_reward(e: &Evaluation, r: &RewardParams) -> RewardTerms {
    let mut t = RewardTerms::default();
    if e.stage == Stage::PreGrasp as u8 {
        if r.use_pregrasp_hand_reward {
            t.pregrasp = r.pregrasp_scale * (-r.hand_err_scale * e.pregrasp_error).exp();
        }
    } else if e.robot_object_contact || !r.gate_on_contact {
        let n = e.fingertip_contacts.iter().filter(|&&c| c).count() as f64;
        t.contact = (r.contact_weight * n).min(5.0 * r.contact_weight);
        t.object = r.object_weight
            * (-r.object_err_scale * (e.object_error + r.orientation_weight * e.orientation_error / std::f64::consts::PI)).exp();
        t.lift = if e.ref_lifted && e.lifted { r.lift_bonus } else { 0.0 };
        let gate = !r.gate_hand_term || e.object_error < r.hand_gate_radius;
        if r.use_manipulation_hand_reward && gate {
            t.hand = r.hand_weight * (-r.hand_err_scale * e.hand_error).exp();
        }
    }
    let in_hold = e.stage == Stage::Hold as u8;
    let hold = if in_hold { r.hold_qvel_penalty } else { 0.0 };
    let qvel_weight = r.qvel_penalty + hold;
    // Ours: the object's own speed and its goal approach in the hold phase (docs/results.md,
    // "Session 17" and "Session 19").
    let object_speed_penalty = if in_hold {
        r.hold_object_speed_penalty * e.object_speed_sq + r.hold_approach_penalty * e.approach_error_sq
    } else {
        0.0
    };
    t.penalty = -qvel_weight * e.qvel_clipped_sq - object_speed_penalty;
    t.total = t.pregrasp + t.contact + t.object + t.lift + t.hand + t.penalty;
    if r.variant == RewardVariant::Sapien {
        // [SP] (spec section 2): penalties on the arm's tracking error and the joint speeds, every
        // step; every term divided by 10 so that they still sum to the total.
        t.penalty = -sapien::TRACKING_PENALTY * e.tracking_error.powi(2) - qvel_weight * e.qvel_clipped_sq - object_speed_penalty;
        let s = 1.0 / sapien::REWARD_DIVISOR;
        for x in [&mut t.pregrasp, &mut t.contact, &mut t.object, &mut t.lift, &mut t.hand, &mut t.penalty] {
            *x *= s;
        }
        t.total = t.pregrasp + t.contact + t.object + t.lift + t.hand + t.penalty;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observation_sizes_of_both_hands() {
        assert_eq!(observation_size(30, 16, 5), 346);
        assert_eq!(observation_size(22, 21, 4), 392);
    }

    #[test]
    fn action_modes_per_hand() {
        assert_eq!(ActionMode::parse_for(Hand::Adroit, "absolute", None, None).unwrap(), ActionMode::Absolute);
        assert_eq!(ActionMode::parse_for(Hand::Allegro, "twist", None, None).unwrap(), ActionMode::Arm(ArmActionMode::Twist));
        assert_eq!(ActionMode::parse_for(Hand::Allegro, "joint", None, None).unwrap(), ActionMode::Arm(ArmActionMode::Joint));
        let (a, f) = DEFAULT_RELATIVE_BOUNDS;
        for name in ["relative", "residual"] {
            assert_eq!(
                ActionMode::parse_for(Hand::Allegro, name, None, None).unwrap(),
                ActionMode::Arm(ArmActionMode::Relative { arm_bound: a, finger_bound: f })
            );
        }
        assert_eq!(
            ActionMode::parse_for(Hand::Allegro, "relative", Some(0.3), Some(0.5)).unwrap(),
            ActionMode::Arm(ArmActionMode::Relative { arm_bound: 0.3, finger_bound: 0.5 })
        );
        assert!(ActionMode::parse_for(Hand::Allegro, "absolute", None, None).unwrap_err().to_string().contains("twist"));
        assert!(ActionMode::parse_for(Hand::Adroit, "twist", None, None).is_err());
        assert!(ActionMode::parse_for(Hand::Allegro, "relative", Some(-1.0), None).is_err());
    }

    fn manipulation_eval() -> Evaluation {
        Evaluation {
            stage: Stage::Manipulation as u8,
            robot_object_contact: true,
            fingertip_contacts: [true, true, false, false, true],
            object_error: 0.02,
            hand_error: 0.03,
            tracking_error: 0.01,
            qvel_clipped_sq: 2.0,
            ..Default::default()
        }
    }

    #[test]
    fn sapien_reward_adds_penalties_drops_the_hand_gate_and_divides_by_ten() {
        let e = manipulation_eval();
        let mj = compute_reward(&e, &RewardParams::default());
        assert_eq!(mj.penalty, 0.0);
        assert_eq!(mj.hand, 0.0, "[MJ] gates the hand term at 1 cm object error");
        assert_eq!(mj.total, mj.contact + mj.object + mj.lift + mj.hand);
        let sp = compute_reward(&e, &RewardParams::sapien());
        assert!((sp.penalty - (-1e3 * 0.01f64.powi(2) - 0.01 * 2.0) / 10.0).abs() < 1e-15);
        assert!((sp.hand - 4.0 * (-10.0f64 * 0.03).exp() / 10.0).abs() < 1e-12);
        assert!((sp.contact - mj.contact / 10.0).abs() < 1e-15 && (sp.object - mj.object / 10.0).abs() < 1e-12);
        assert!((sp.total - (sp.contact + sp.object + sp.lift + sp.hand + sp.penalty)).abs() < 1e-15);
    }

    #[test]
    fn qvel_penalty_joins_the_shared_reward_and_sums_into_the_total() {
        let e = manipulation_eval();
        let plain = compute_reward(&e, &RewardParams::default());
        let r = RewardParams { qvel_penalty: 0.05, ..RewardParams::default() };
        let pen = compute_reward(&e, &r);
        assert!((pen.penalty - (-0.05 * 2.0)).abs() < 1e-15);
        assert!((pen.total - (plain.total - 0.1)).abs() < 1e-12);
        assert_eq!(pen.object, plain.object);
        // The SAPIEN preset's weight is the spec's 0.01, and the field overrides it.
        assert_eq!(RewardParams::sapien().qvel_penalty, 0.01);
        // The hold-phase weight adds to it in the hold phase only.
        let r = RewardParams { qvel_penalty: 0.05, hold_qvel_penalty: 0.5, ..RewardParams::default() };
        assert!((compute_reward(&e, &r).penalty - (-0.05 * 2.0)).abs() < 1e-15);
        let hold = Evaluation { stage: Stage::Hold as u8, ..manipulation_eval() };
        assert!((compute_reward(&hold, &r).penalty - (-0.55 * 2.0)).abs() < 1e-15);
        let sp = compute_reward(&e, &RewardParams { qvel_penalty: 0.0, ..RewardParams::sapien() });
        assert!((sp.penalty - (-1e3 * 0.01f64.powi(2)) / 10.0).abs() < 1e-15);
    }

    #[test]
    fn hold_object_speed_penalty_counts_only_in_the_hold_phase() {
        let moving = Evaluation { object_speed_sq: 0.04, ..manipulation_eval() };
        let r = RewardParams { hold_object_speed_penalty: 50.0, ..RewardParams::default() };
        let plain = compute_reward(&moving, &RewardParams::default());
        assert_eq!(compute_reward(&moving, &r).penalty, 0.0, "no object-speed penalty before the hold");
        let hold = Evaluation { stage: Stage::Hold as u8, ..moving.clone() };
        let pen = compute_reward(&hold, &r);
        assert!((pen.penalty - (-50.0 * 0.04)).abs() < 1e-12);
        assert!((pen.total - (compute_reward(&hold, &RewardParams::default()).total - 2.0)).abs() < 1e-12);
        assert_eq!(pen.object, plain.object);
        // It adds to the hold-phase joint-speed penalty.
        let both = RewardParams { hold_qvel_penalty: 0.5, ..r };
        assert!((compute_reward(&hold, &both).penalty - (-0.5 * 2.0 - 2.0)).abs() < 1e-12);
    }

    #[test]
    fn hold_approach_penalty_counts_only_in_the_hold_phase_and_adds_to_the_speed_penalty() {
        let moving = Evaluation { object_speed_sq: 0.04, approach_error_sq: 0.09, ..manipulation_eval() };
        let r = RewardParams { hold_approach_penalty: 20.0, ..RewardParams::default() };
        assert_eq!(compute_reward(&moving, &r).penalty, 0.0, "no approach penalty before the hold");
        let hold = Evaluation { stage: Stage::Hold as u8, ..moving.clone() };
        assert!((compute_reward(&hold, &r).penalty - (-20.0 * 0.09)).abs() < 1e-12);
        let both = RewardParams { hold_object_speed_penalty: 50.0, ..r };
        assert!((compute_reward(&hold, &both).penalty - (-50.0 * 0.04 - 20.0 * 0.09)).abs() < 1e-12);
    }

    #[test]
    fn sapien_scene_constants_give_the_spec_ranges() {
        let p = TaskParams::relocate_sapien();
        let lo = p.init_x + p.x_jitter.0;
        let hi = p.init_x + p.x_jitter.1;
        assert!((lo - 0.3).abs() < 1e-12 && (hi - 0.4).abs() < 1e-12);
        assert!((p.init_y + p.y_range.0 - 0.3).abs() < 1e-12 && (p.init_y + p.y_range.1 - 0.4).abs() < 1e-12);
        assert_eq!((p.y_from_stage, p.yaw_from_stage, p.pregrasp_steps), (1, 2, Some(15)));
        assert!((p.yaw_range.to_degrees() - 15.0).abs() < 1e-12);
        let r = RewardParams::sapien();
        assert!(!r.gate_hand_term && r.object_termination_err == 0.15 && r.variant == RewardVariant::Sapien);
        // [SP] does not end the pre-grasp on contact; [MJ] does.
        assert!(!r.pregrasp_contact_terminates && RewardParams::default().pregrasp_contact_terminates);
    }
}
