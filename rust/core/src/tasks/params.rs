//! Every constant of the ViViDex tasks, in one place, with its source.
//!
//! [MJ] = zerchen/vividex_mujoco (`hand_imitation/env/rewards.py`, `control.py`), as summarised in
//! `shared/spec/vividex-reference.md` (section numbers below); [P] = the ViViDex paper (ICRA 2025).

use crate::reference::augment::{TailMode, TailParams};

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
    /// Ablation switches of [P] Table I: R1 drops the hand reward in pre-grasp, R2 in manipulation.
    pub use_pregrasp_hand_reward: bool,
    pub use_manipulation_hand_reward: bool,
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
            use_pregrasp_hand_reward: true,
            use_manipulation_hand_reward: true,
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
    /// Stage 1 yaw range (rad). [MJ] relocate +-pi/12, pour and place none.
    pub yaw_range: f64,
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
}

impl TaskParams {
    /// Relocate ([MJ] `control.py`).
    pub fn relocate() -> Self {
        Self {
            horizon: 60,
            init_x: -0.0625,
            x_jitter: (0.0, 0.0),
            yaw_range: std::f64::consts::PI / 12.0,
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
            },
            success_radii: [0.10, 0.05, 0.03],
            eval_object_radius: 0.01,
            eval_hand_radius: 0.05,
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
            },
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
            },
            ..Self::relocate()
        }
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
