//! Every constant of the ViViDex tasks, in one place, with its source.
//!
//! [MJ] = zerchen/vividex_mujoco (`hand_imitation/env/rewards.py`, `control.py`), as summarised in
//! `shared/spec/vividex-reference.md` (section numbers below); [P] = the ViViDex paper (ICRA 2025).

use crate::reference::augment::{TailMode, TailParams};

/// Ours: the default time constant tau (s, [`RewardParams::hold_approach_time`]) of the goal
/// approach [`RewardParams::hold_approach_penalty`] asks for: v = (goal - x) / tau, 4 control
/// steps of the Adroit scene (40 Hz), so that the 1-3 cm left when the hold starts close within
/// its 13-17 steps, even when an equal speed penalty halves the pace (an effective tau of 8
/// steps). The committed can and mustard bottle policies use 0.05 s (docs/results.md,
/// "Session 21").
pub const HOLD_APPROACH_TIME: f64 = 0.1;

/// Reward constants (spec section 2; paper Eq. 2-4: lambda1 = 4, lambda2 = 10, lambda3 = 0.5,
/// alpha1 = 50, alpha2 = 0.1).
#[derive(Clone, Debug)]
pub struct RewardParams {
    /// Pre-grasp reward scale: r = `pregrasp_scale` exp(-`hand_err_scale` e). [MJ] 10.
    pub pregrasp_scale: f64,
    /// [MJ] hand_err_scale 10.
    pub hand_err_scale: f64,
    /// lambda1, hand term weight in manipulation. [P] 4.
    pub hand_weight: f64,
    /// lambda2 = object_reward_scale. [P]/[MJ] 10.
    pub object_weight: f64,
    /// alpha1 = obj_err_scale. [MJ] 50.
    pub object_err_scale: f64,
    /// alpha2, weight of the orientation error (angle / pi). [P] 0.1.
    pub orientation_weight: f64,
    /// lambda3, per distal finger contact. [P] 0.5.
    pub contact_weight: f64,
    /// Lift bonus magnitude. [MJ] lift_bonus_mag 2.5.
    pub lift_bonus: f64,
    /// Lift bonus threshold above the start height (m). [MJ] lift_bonus_thresh 0.02.
    pub lift_threshold: f64,
    /// Pre-grasp success: mean point error below this (m). [MJ] hand_finger_err_thresh 0.05.
    pub pregrasp_success_err: f64,
    /// Train-mode termination when the object is this far from its reference (m). [MJ] obj_com_term 0.25.
    pub object_termination_err: f64,
    /// Imitation success: object within this of the last reference frame (m). [MJ] 0.05.
    pub imitation_success_err: f64,
    /// The hand term applies only within this object error (m). [MJ] 0.01.
    pub hand_gate_radius: f64,
    /// Upstream gating: no robot-object contact -> manipulation reward 0. Default true ([MJ]).
    pub gate_on_contact: bool,
    /// Upstream gating: hand term only while the object is within `hand_gate_radius`. Default true ([MJ]).
    pub gate_hand_term: bool,
    /// Train-mode termination on any hand-object contact during the pre-grasp. Default true ([MJ]
    /// `get_termination`); false in [SP] (spec section 2). Ours, off for the Adroit hand with
    /// `approach_slowdown`: the slowed approach touches the object in its last steps, so upstream's
    /// rule ends every episode of the zero-residual replay that relocates the can in test mode
    /// (docs/results.md, "Session 25").
    pub pregrasp_contact_terminates: bool,
    /// Ablation switches of [P] Table I: R1 drops the hand reward in pre-grasp, R2 in manipulation.
    pub use_pregrasp_hand_reward: bool,
    pub use_manipulation_hand_reward: bool,
    /// Weight w of a joint-speed penalty -w sum clip(qvel, -1, 1)^2 over the robot joints, every
    /// step. [SP] 0.01 ([`sapien::QVEL_PENALTY`]); [MJ] has none (0). Ours: also for the Adroit hand,
    /// whose policies drift after the reference stops (docs/results.md, "Session 15").
    pub qvel_penalty: f64,
    /// Ours: a further weight of the same penalty in the hold phase only (after imitation success,
    /// the reference frozen at the goal), where a still hand is what keeps the object there. Default 0.
    pub hold_qvel_penalty: f64,
    /// Ours: weight w of -w |v_object|^2 (m/s) in the hold phase only. The joint-speed penalty
    /// weighs a root slide's m/s like a hinge's rad/s, and so hardly brakes the slides, which
    /// carry the mustard bottle off the goal (docs/results.md, "Session 17"). Default 0.
    pub hold_object_speed_penalty: f64,
    /// Ours: weight w of -w |v_object - (goal - x_object) / tau|^2 (m/s, tau =
    /// [`RewardParams::hold_approach_time`]) in the hold phase only: the object should close on the goal at a
    /// speed proportional to its distance, and so arrive without overshoot. The hold phase starts
    /// with the object 1-3 cm from the goal and still moving; a pure speed penalty asks it to
    /// stop wherever it is, this one to stop at the goal (docs/results.md, "Session 19"). Default 0.
    pub hold_approach_penalty: f64,
    /// Ours: tau (s) of [`RewardParams::hold_approach_penalty`]; default [`HOLD_APPROACH_TIME`].
    pub hold_approach_time: f64,
    /// Which reward: the MuJoCo one ([MJ], default) or the SAPIEN one ([SP], [`RewardParams::sapien`]).
    pub variant: RewardVariant,
}

/// The two upstream rewards (spec section 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RewardVariant {
    /// [MJ] `rewards.py` ObjectMimic: the terms as listed in [`RewardParams`].
    #[default]
    Mujoco,
    /// [SP]: the same terms without the hand-term gate, the pre-grasp error over the 4 fingertips,
    /// plus [`sapien::TRACKING_PENALTY`] and [`sapien::QVEL_PENALTY`], all divided by
    /// [`sapien::REWARD_DIVISOR`]; its termination rules ([`sapien`]).
    Sapien,
}

impl RewardVariant {
    /// Parses `"mujoco"` or `"sapien"`.
    pub fn parse(name: &str) -> crate::error::Result<Self> {
        match name {
            "mujoco" => Ok(Self::Mujoco),
            "sapien" => Ok(Self::Sapien),
            other => Err(crate::error::VividexError::unknown("reward variant", other, &["mujoco", "sapien"])),
        }
    }
}

/// Every task constant of the SAPIEN version ([SP], `MoreanP/vividex_sapien`, UR5 + Allegro) that
/// differs from the MuJoCo one, as `shared/spec/vividex-reference.md` gives them. The robot's and
/// the scene's stay with them, each citing the spec too: drives, start pose and base in
/// `model::ur5_allegro` (sections 3, 6), object material in `model::hand::SAPIEN_OBJECT_MATERIAL`
/// (section 6), time step and table in `sim::SimConfig::sapien` (sections 3, 6), twist scales in
/// `tasks::arm_action` and the DLS constants in `model::ik` (section 3).
pub mod sapien {
    /// Pre-grasp window length (control steps), fixed. Spec section 2 [SP]. (The Adroit window
    /// starts at the first frame with ARTz > 0, a joint the arm robot does not have, so the
    /// Allegro env uses this window with either reward variant.)
    pub const PREGRASP_STEPS: usize = 15;
    /// Penalty weight on the squared Cartesian tracking error of the arm (m^2): -1e3 e^2. Spec
    /// section 2 [SP]. Ours: e = distance between the palm the arm's drive targets put (FK) and
    /// the measured palm, after the step (the spec does not define e further).
    pub const TRACKING_PENALTY: f64 = 1e3;
    /// Penalty weight on the joint velocities: -0.01 sum clip(qvel, -1, 1)^2. Spec section 2 [SP].
    pub const QVEL_PENALTY: f64 = 0.01;
    /// Joint velocity clip of that penalty (rad/s). Spec section 2 [SP].
    pub const QVEL_CLIP: f64 = 1.0;
    /// The total reward is divided by this. Spec section 2 [SP] ("total /10").
    pub const REWARD_DIVISOR: f64 = 10.0;
    /// Train-mode termination when the object is this far from its reference (m). Spec section 2 [SP].
    pub const OBJECT_TERMINATION_ERR: f64 = 0.15;
    /// Object start (x, y) on the SAPIEN table at stage 0 (m). Spec section 6 [SP].
    pub const OBJECT_START: (f64, f64) = (0.35, 0.35);
    /// Object start x and y ranges from stage 1 on: U(0.3, 0.4)^2 (m). Spec section 6 [SP].
    pub const OBJECT_RANGE: (f64, f64) = (0.3, 0.4);
    /// Object yaw range from stage 2 on (rad): +-15 deg. Spec section 6 [SP].
    pub const YAW_RANGE: f64 = 15.0 * std::f64::consts::PI / 180.0;
    /// First stage with the yaw. Spec section 6 [SP].
    pub const YAW_FROM_STAGE: u8 = 2;
    /// Goal offset from the object's start (x0, y0, 0) (m): the goal is (x0, y0, 0.2), where the
    /// relocate tails of all 284 `trajectories/allegro/ycb-*.npz` end (0.2 m above the table,
    /// over the start, to 3e-9 m); the spec gives no [SP] goal distribution.
    pub const GOAL_OFFSET: [f64; 3] = [0.0, 0.0, 0.2];

    /// Pour: the mug's start (x, y) at stage 0 (m). Ours: the spec gives no [SP] pour scene
    /// (its `pour.npz` has no container, section 8). The [MJ] layout (mug at (0.22, 0), tank
    /// 30 cm toward -x and 10 cm toward -y of it) moved so that the tank's far edge stays 2.5 cm
    /// inside the SAPIEN table's x = 0 edge: tank centre at x = 0.10, mug at x = 0.40; y 0.35
    /// as the [SP] relocate object (the hand approaches from -y in both scenes). The per-reset
    /// IK reaches every frame of the pour reference there (palm < 1e-4 m, stages 0-2).
    pub const POUR_OBJECT_START: (f64, f64) = (0.40, 0.35);
    /// Place inside: the banana's start (x, y) at stage 0 (m). Ours: the [MJ] layout (below:
    /// big mug 22 cm toward -x of the banana) where the per-reset IK reaches every frame of the
    /// reference. Measured (palm FK of the IK'd episode vs the reference palm, stages 0 and 1):
    /// start (0.35, 0.35) 17.5-17.6 cm off, (0.45, 0.30) 8.3-8.6 cm, (0.50, 0.25) 5.7-5.9 cm,
    /// (0.55, 0.30) 6.1-6.3 cm, (0.55, 0.25) and (0.55, 0.20) < 1e-4 m: the IK, warm-started frame to frame,
    /// runs the UR5 elbow into its +2 pi limit in the tail (where the hand turns -90 deg about x
    /// around the banana over the mug). (0.55, 0.20) puts the mug at (0.33, 0.20), 0.44 m
    /// from the base, its outer edge 24 cm inside the table's x = 0 edge.
    pub const PLACE_OBJECT_START: (f64, f64) = (0.55, 0.20);
}

impl Default for RewardParams {
    fn default() -> Self {
        Self {
            pregrasp_scale: 10.0,
            hand_err_scale: 10.0,
            hand_weight: 4.0,
            object_weight: 10.0,
            object_err_scale: 50.0,
            orientation_weight: 0.1,
            contact_weight: 0.5,
            lift_bonus: 2.5,
            lift_threshold: 0.02,
            pregrasp_success_err: 0.05,
            object_termination_err: 0.25,
            imitation_success_err: 0.05,
            hand_gate_radius: 0.01,
            gate_on_contact: true,
            gate_hand_term: true,
            pregrasp_contact_terminates: true,
            use_pregrasp_hand_reward: true,
            use_manipulation_hand_reward: true,
            qvel_penalty: 0.0,
            hold_qvel_penalty: 0.0,
            hold_object_speed_penalty: 0.0,
            hold_approach_penalty: 0.0,
            hold_approach_time: HOLD_APPROACH_TIME,
            variant: RewardVariant::Mujoco,
        }
    }
}

impl RewardParams {
    /// The SAPIEN version's reward (spec section 2 [SP], constants in [`sapien`]): the shared
    /// terms with the hand term not gated, the penalties, total / 10, termination at object error
    /// >= 0.15 m or lost contact after the pre-grasp, no termination on pre-grasp contact.
    pub fn sapien() -> Self {
        Self {
            gate_hand_term: false,
            pregrasp_contact_terminates: false,
            object_termination_err: sapien::OBJECT_TERMINATION_ERR,
            qvel_penalty: sapien::QVEL_PENALTY,
            variant: RewardVariant::Sapien,
            ..Self::default()
        }
    }
}

/// Episode-level constants of a task.
#[derive(Clone, Debug)]
pub struct TaskParams {
    /// Episode length (control steps). [MJ] manipulation_steps: relocate 60, place 80, pour 100.
    pub horizon: usize,
    /// Object start x (m). [MJ] relocate -0.0625, pour and place 0.22.
    pub init_x: f64,
    /// From stage 1 on, x offset U(lo, hi) added to `init_x` (m). [MJ] relocate none, pour
    /// (-0.06, 0.04), place (-0.05, 0.05).
    pub x_jitter: (f64, f64),
    /// Yaw range (rad) from stage `yaw_from_stage` on. [MJ] relocate +-pi/12 from stage 1, pour
    /// and place none.
    pub yaw_range: f64,
    pub yaw_from_stage: u8,
    /// Object start y at every stage (m), added to the `y_range` draw. [MJ] 0.
    pub init_y: f64,
    /// The goal ranges are offsets from the object's start (true) or world positions ([MJ]).
    pub goal_relative_to_object: bool,
    /// Fixed pre-grasp window length (steps); `None`: the [MJ] rule (first frame with ARTz > 0).
    pub pregrasp_steps: Option<usize>,
    /// Object start y U(lo, hi) from stage `y_from_stage` on (m). [MJ] relocate (-0.0375, 0.0375)
    /// from stage 2, pour and place (0, 0.1) from stage 1.
    pub y_range: (f64, f64),
    pub y_from_stage: u8,
    /// Goal ranges (m). [MJ] relocate x U(-0.3, 0.1), y U(-0.15, 0.15), z U(0.15, 0.25).
    pub goal_x: (f64, f64),
    pub goal_y: (f64, f64),
    pub goal_z: (f64, f64),
    /// Tail retargeting (spec section 1).
    pub tail: TailParams,
    /// Success radii for SR10/SR5/SR3 (m). Spec section 2.
    pub success_radii: [f64; 3],
    /// Evaluation: SR_o counts frames with object error <= this (m). Spec section 7: 0.01.
    pub eval_object_radius: f64,
    /// Evaluation: SR_h counts frames with fingertip error <= this (m). Spec section 7: 0.05.
    pub eval_hand_radius: f64,
    /// Ranges (m) of the Adroit root slides ARTx, ARTy, ARTz (joint limits and servo control
    /// ranges) when the task needs more than the model's +-0.25 / +-0.2 / [-0.3, 0.5]; `None`
    /// keeps the model's. Ours, not upstream's (see [`PLACE_ROOT_SLIDE_RANGES`]).
    pub root_slide_ranges: Option<[(f64, f64); 3]>,
    /// World (x, y) of the task's container (m): pour the tank's centre, place inside the big
    /// mug's ring centre; unused by relocate. [MJ] pour (-0.08, -0.1), place (-0.0008, 0)
    /// (spec section 6; `pour::TANK_XY`, `place_inside::MUG_XY`).
    pub container_xy: (f64, f64),
}

/// Root slide ranges of place inside. The banana reference (`ycb-011_banana-...-141935`, banana at
/// x = 0.22) asks for ARTx down to -0.42, ARTy up to 0.60 and ARTz up to 0.81 over all stages
/// (the hand starts 25 cm above ARTy's limit and lifts the banana 24 cm over the mug), far
/// outside the model's ranges, so with them the servos are clipped, the hand never reaches the
/// pre-grasp pose and no episode gets past the pre-grasp (measured: 0 of 600 000 PPO steps).
/// These ranges cover the reference with a margin of >= 8 cm.
pub const PLACE_ROOT_SLIDE_RANGES: [(f64, f64); 3] = [(-0.5, 0.25), (-0.2, 0.7), (-0.3, 0.9)];

impl TaskParams {
    /// Relocate ([MJ] `control.py`).
    pub fn relocate() -> Self {
        Self {
            horizon: 60,
            init_x: -0.0625,
            x_jitter: (0.0, 0.0),
            yaw_range: std::f64::consts::PI / 12.0,
            yaw_from_stage: 1,
            init_y: 0.0,
            goal_relative_to_object: false,
            pregrasp_steps: None,
            y_range: (-0.0375, 0.0375),
            y_from_stage: 2,
            goal_x: (-0.3, 0.1),
            goal_y: (-0.15, 0.15),
            goal_z: (0.15, 0.25),
            tail: TailParams {
                mode: TailMode::Relocate,
                lift_truncation: 0.10,
                waypoint_spacing: 0.02,
                goal_z_from_keyframe: false,
                ease_steps: 0,
            },
            success_radii: [0.10, 0.05, 0.03],
            eval_object_radius: 0.01,
            eval_hand_radius: 0.05,
            root_slide_ranges: None,
            container_xy: (0.0, 0.0),
        }
    }

    /// Pour ([MJ] `control.py` action "pour", `reference.py`; spec sections 1, 2): the mug starts
    /// at x = 0.22 (+U(-0.06, 0.04) and y U(0, 0.1) from stage 1), the goal is fixed at
    /// (-0.025, -0.1) at the keyframe height (truncation at 12 cm lift); the tail tilts the mug
    /// about world y to -2 pi / 3 over the container. 100 steps.
    pub fn pour() -> Self {
        Self {
            horizon: 100,
            init_x: 0.22,
            x_jitter: (-0.06, 0.04),
            yaw_range: 0.0,
            y_range: (0.0, 0.1),
            y_from_stage: 1,
            goal_x: (-0.025, -0.025),
            goal_y: (-0.1, -0.1),
            goal_z: (0.12, 0.12),
            tail: TailParams {
                mode: TailMode::Pour { angle: -2.0 * std::f64::consts::PI / 3.0 },
                lift_truncation: 0.12,
                waypoint_spacing: 0.02,
                goal_z_from_keyframe: true,
                ease_steps: 0,
            },
            container_xy: super::pour::TANK_XY,
            ..Self::relocate()
        }
    }

    /// Relocate in the SAPIEN scene ([SP], UR5 + Allegro; constants in [`sapien`], spec section
    /// 6): object at (0.35, 0.35) at stage 0, x and y U(0.3, 0.4) from stage 1, yaw +-15 deg from
    /// stage 2; goal 0.2 m above the start; pre-grasp window 15 steps. Horizon, tail and success
    /// radii as [MJ] relocate.
    pub fn relocate_sapien() -> Self {
        let (x0, y0) = sapien::OBJECT_START;
        let (lo, hi) = sapien::OBJECT_RANGE;
        let g = sapien::GOAL_OFFSET;
        Self {
            init_x: x0,
            x_jitter: (lo - x0, hi - x0),
            init_y: y0,
            y_range: (lo - y0, hi - y0),
            y_from_stage: 1,
            yaw_range: sapien::YAW_RANGE,
            yaw_from_stage: sapien::YAW_FROM_STAGE,
            goal_x: (g[0], g[0]),
            goal_y: (g[1], g[1]),
            goal_z: (g[2], g[2]),
            goal_relative_to_object: true,
            pregrasp_steps: Some(sapien::PREGRASP_STEPS),
            ..Self::relocate()
        }
    }

    /// Place inside ([MJ] `control.py` action "place", `reference.py`; spec sections 1, 2): the
    /// banana starts at x = 0.22 (+U(-0.05, 0.05) and y U(0, 0.1) from stage 1), the goal is
    /// (0, -0.02) at the keyframe height (truncation at 24 cm lift); the tail turns the banana
    /// about world x to -pi / 2, then descends 8 x 2 cm into the mug. 80 steps.
    pub fn place_inside() -> Self {
        Self {
            horizon: 80,
            init_x: 0.22,
            x_jitter: (-0.05, 0.05),
            yaw_range: 0.0,
            y_range: (0.0, 0.1),
            y_from_stage: 1,
            goal_x: (0.0, 0.0),
            goal_y: (-0.02, -0.02),
            goal_z: (0.12, 0.12),
            tail: TailParams {
                mode: TailMode::Place { angle: -std::f64::consts::FRAC_PI_2, descent_steps: 8, descent: 0.02 },
                lift_truncation: 0.24,
                waypoint_spacing: 0.02,
                goal_z_from_keyframe: true,
                ease_steps: 0,
            },
            root_slide_ranges: Some(PLACE_ROOT_SLIDE_RANGES),
            container_xy: super::place_inside::MUG_XY,
            ..Self::relocate()
        }
    }

    /// `[MJ]` params moved rigidly so that the object starts at `start` instead of the [MJ]
    /// `(init_x, 0)`: the world-fixed goal and container keep their offsets from the object's
    /// nominal start, the jitter ranges are kept. Then the SAPIEN pre-grasp window.
    fn moved_to_sapien(mj: Self, start: (f64, f64)) -> Self {
        let (dx, dy) = (start.0 - mj.init_x, start.1 - mj.init_y);
        Self {
            init_x: start.0,
            init_y: start.1,
            goal_x: (mj.goal_x.0 + dx, mj.goal_x.1 + dx),
            goal_y: (mj.goal_y.0 + dy, mj.goal_y.1 + dy),
            container_xy: (mj.container_xy.0 + dx, mj.container_xy.1 + dy),
            pregrasp_steps: Some(sapien::PREGRASP_STEPS),
            root_slide_ranges: None,
            ..mj
        }
    }

    /// Pour in the SAPIEN scene (UR5 + Allegro): the [MJ] pour layout ([`Self::pour`]: tank
    /// 30 cm toward -x and 10 cm toward -y of the mug's nominal start, goal 24.5 cm toward -x and
    /// 10 cm toward -y of it at the keyframe height, both world-fixed; mug x + U(-0.06, 0.04),
    /// y + U(0, 0.1) from stage 1; tail: cut at 12 cm lift, tilt about world y to -120 deg;
    /// 100 steps) around [`sapien::POUR_OBJECT_START`]: tank at (0.10, 0.25), goal (0.155,
    /// 0.25). Pre-grasp window 15 steps ([SP]). The reference `trajectories/allegro/pour.npz`
    /// only lifts the mug; the pouring motion is this tail's.
    pub fn pour_sapien() -> Self {
        Self::moved_to_sapien(Self::pour(), sapien::POUR_OBJECT_START)
    }

    /// Place inside in the SAPIEN scene (UR5 + Allegro): the [MJ] place layout
    /// ([`Self::place_inside`]: big mug 22.08 cm toward -x of the banana's nominal start, goal
    /// 22 cm toward -x and 2 cm toward -y of it at the keyframe height, both world-fixed;
    /// banana x + U(-0.05, 0.05), y + U(0, 0.1) from stage 1; tail: cut at 24 cm lift, turn about
    /// world x to -90 deg, 8 x 2 cm descent; 80 steps) around [`sapien::PLACE_OBJECT_START`]:
    /// mug at (0.3292, 0.20), goal (0.33, 0.18). Consistent with the reference
    /// `trajectories/allegro/place.npz`: it is the [MJ] banana sequence
    /// (`ycb-011_banana-20200820-subject-03-20200820_141935`, the same object motion), whose
    /// keyframe holds the banana's long axis along world y, so the -90 deg turn about x stands it
    /// upright over the mug. Pre-grasp window 15 steps ([SP]; the file has 12 pre-grasp frames).
    pub fn place_inside_sapien() -> Self {
        Self::moved_to_sapien(Self::place_inside(), sapien::PLACE_OBJECT_START)
    }
}

/// Residual action mode: default bound of the arm (root and wrist) residual, as a fraction of each
/// actuator's half range (ours: +-2.5 cm / 2 cm / 4 cm on the root slides, enough to cancel the
/// root servo lag that makes the open-loop replay fail).
pub const DEFAULT_RESIDUAL_SCALE: f64 = 0.1;
/// Default bound of the finger residual (ours: +-0.6 rad on the flexion joints, enough to squeeze
/// past the reference grasp as the scripted grasp check needs).
pub const DEFAULT_RESIDUAL_FINGER_SCALE: f64 = 0.75;

/// Joints that `grasp_squeeze` flexes past the reference during manipulation, with the closing
/// direction. Ours (docs/physics.md): the retargeted reference interpenetrates the object, so its
/// finger targets press with only ~8 N in all; flexing the proximal joints and the thumb 1 rad
/// further gives 30-45 N and lets the scripted grasp lift 10 cm.
pub const SQUEEZE_JOINTS: [(&str, f64); 6] =
    [("FFJ2", 1.0), ("MFJ2", 1.0), ("RFJ2", 1.0), ("LFJ2", 1.0), ("THJ3", 1.0), ("THJ0", -1.0)];
