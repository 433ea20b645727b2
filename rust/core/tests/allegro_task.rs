//! The relocate task with the UR5 + Allegro (`hand = Allegro`, [SP]): the per-reset IK of the
//! palm-form reference, the SAPIEN start-pose randomisation and goal, determinism, the SAPIEN
//! reward variant, and the errors. Needs the real data (`../shared/vividex-data` or `$VIVIDEX_DATA`).

use std::path::PathBuf;
use vividex_core::model::hand::Hand;
use vividex_core::model::ur5_allegro;
use vividex_core::sim::SimConfig;
use vividex_core::tasks::builder::{build_assets, EnvSpec};
use vividex_core::tasks::imitation::ActionMode;
use vividex_core::tasks::params::{sapien, RewardParams};
use vividex_core::tasks::{ImitationTask, Mode};
use vividex_core::VividexError;

mod common;
use common::data_dir;

fn spec(dir: PathBuf, stage: u8, mode_name: &str, reward: RewardParams) -> EnvSpec {
    EnvSpec {
        data_dir: Some(dir),
        hand: Hand::Allegro,
        sim: SimConfig::sapien(),
        action_mode: ActionMode::parse_for(Hand::Allegro, mode_name, None, None).unwrap(),
        mode: Mode::Test,
        stage,
        reward,
        ..Default::default()
    }
}

fn task(stage: u8, mode_name: &str, reward: RewardParams, seed: u64) -> Option<ImitationTask> {
    let s = spec(data_dir()?, stage, mode_name, reward);
    Some(build_assets(&s).unwrap().instantiate(seed).unwrap())
}

#[test]
fn sizes_and_the_fixed_pregrasp_window() {
    let Some(t) = task(0, "twist", RewardParams::default(), 0) else { return };
    assert_eq!(t.action_size(), 22);
    assert_eq!(t.observation_size(), 392);
    assert_eq!(t.observation().len(), 392);
    // Mustard Protocol #1: pregrasp_step 20 -> the window is the last 15 of its 21 frames.
    assert_eq!(t.reference.pre_qpos.len(), 21);
    assert_eq!(t.episode.pregrasp_steps(), sapien::PREGRASP_STEPS);
    assert!(t.reference.source.ends_with("trajectories/allegro/ycb-006_mustard_bottle-20200709-subject-01-20200709_143211.npz"));
}

#[test]
fn reset_ik_puts_the_palm_on_the_augmented_reference() {
    let Some(dir) = data_dir() else { return };
    for stage in [0u8, 2] {
        let a = build_assets(&spec(dir.clone(), stage, "relative", RewardParams::default())).unwrap();
        let mut t = a.instantiate(0).unwrap();
        for seed in [1u64, 2, 3] {
            t.reset(Some(seed));
            let palm = t.scene.robot.body_index(ur5_allegro::PALM_BODY).unwrap();
            let e = &t.episode;
            let frames = e.pre_qpos.iter().zip(&e.pre_jpos).chain(e.qpos.iter().zip(&e.jpos));
            let mut worst = 0.0f64;
            for (q, j) in frames {
                let p = t.scene.robot.forward_kinematics(q)[palm].translation.vector;
                worst = worst.max((p - j[0]).norm());
            }
            assert!(worst < 1e-4, "stage {stage} seed {seed}: palm IK off the reference by {worst} m");
            let o = e.object_pos[0];
            if stage == 0 {
                assert!((o.x - 0.35).abs() < 1e-12 && (o.y - 0.35).abs() < 1e-12, "{o}");
            } else {
                assert!((0.3..=0.4).contains(&o.x) && (0.3..=0.4).contains(&o.y), "{o}");
            }
            assert!((e.goal - rapier3d::na::Vector3::new(o.x, o.y, 0.2)).norm() < 1e-12, "goal {}", e.goal);
        }
    }
}

#[test]
fn stage_randomisation_follows_the_sapien_scene() {
    let Some(dir) = data_dir() else { return };
    let yaw_of = |t: &ImitationTask| {
        let q0 = t.reference.object_quat[0];
        (t.episode.object_quat[0] * q0.inverse()).angle()
    };
    let a1 = build_assets(&spec(dir.clone(), 1, "twist", RewardParams::default())).unwrap();
    let a2 = build_assets(&spec(dir, 2, "twist", RewardParams::default())).unwrap();
    let (mut t1, mut t2) = (a1.instantiate(0).unwrap(), a2.instantiate(0).unwrap());
    let (mut xs, mut max_yaw) = (vec![], 0.0f64);
    for seed in 0..20 {
        t1.reset(Some(seed));
        assert!(yaw_of(&t1) < 1e-9, "stage 1 has no yaw");
        xs.push(t1.episode.object_pos[0].x);
        t2.reset(Some(seed));
        let y = yaw_of(&t2);
        assert!(y <= sapien::YAW_RANGE + 1e-9, "yaw {y}");
        max_yaw = max_yaw.max(y);
    }
    let spread = xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 0.05, "x spread {spread}");
    assert!(max_yaw > 0.1, "stage 2 yaw never exceeded {max_yaw}");
}

#[test]
fn same_seed_same_episode() {
    let run = || -> Option<Vec<Vec<f32>>> {
        let mut t = task(2, "twist", RewardParams::sapien(), 7)?;
        let mut obs = vec![t.reset(Some(11))];
        for k in 0..20 {
            let a: Vec<f64> = (0..22).map(|i| (0.37 * (i as f64) + 0.21 * k as f64).sin() * 0.5).collect();
            t.step(&a).unwrap();
            obs.push(t.observation());
        }
        Some(obs)
    };
    let (Some(a), Some(b)) = (run(), run()) else { return };
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), y.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
    }
}

#[test]
fn sapien_reward_terms_sum_and_penalties_are_negative() {
    let Some(mut t) = task(0, "joint", RewardParams::sapien(), 0) else { return };
    let mut saw_penalty = false;
    for k in 0..30 {
        let a: Vec<f64> = (0..22).map(|i| if i < 6 { 0.3 * ((k + i) as f64).cos() } else { 0.2 }).collect();
        let r = t.step(&a).unwrap().reward;
        assert!(r.penalty <= 0.0 && r.total.is_finite());
        saw_penalty |= r.penalty < -1e-4;
        let sum = r.pregrasp + r.contact + r.object + r.lift + r.hand + r.penalty;
        assert!((sum - r.total).abs() < 1e-12);
        // total / 10: the pre-grasp term is at most 10 / 10.
        assert!(r.pregrasp <= 1.0 + 1e-12);
    }
    assert!(saw_penalty);
}

#[test]
fn errors_name_what_is_wrong() {
    let Some(dir) = data_dir() else { return };
    let mut s = spec(dir.clone(), 0, "twist", RewardParams::default());
    s.task = "stack".into();
    let e = build_assets(&s).err().unwrap().to_string();
    assert!(e.contains("'stack'") && e.contains("place_inside"), "{e}");
    let e = ActionMode::parse_for(Hand::Allegro, "absolute", None, None).unwrap_err().to_string();
    assert!(e.contains("twist"), "{e}");
    // Adroit modes on the arm robot, SAPIEN reward on the Adroit hand.
    let mut s = spec(dir.clone(), 0, "twist", RewardParams::default());
    s.action_mode = ActionMode::Absolute;
    assert!(matches!(build_assets(&s).unwrap().instantiate(0), Err(VividexError::Value(_))));
    let s = EnvSpec { data_dir: Some(dir), reward: RewardParams::sapien(), ..Default::default() };
    let e = build_assets(&s).unwrap().instantiate(0).err().unwrap().to_string();
    assert!(e.contains("allegro"), "{e}");
    let s = EnvSpec { hand: Hand::Allegro, ..Default::default() };
    let e = build_assets(&s).err().unwrap();
    assert!(matches!(e, VividexError::Io { .. }) && e.to_string().contains("data directory"), "{e}");
}

/// Lowest world z of the UR5 hulls at joint configuration `q` (base excluded).
fn lowest_arm_hull_z(robot: &vividex_core::model::robot::Robot, q: &[f64]) -> f64 {
    common::lowest_arm_hull_point(robot, &robot.forward_kinematics(q)).0
}

#[test]
fn references_put_the_ur5_wrist_under_the_table_on_every_ik_branch() {
    // Why `ArmCollisions::All` is not the default (docs/allegro.md "Arm colliders"): the IK'd
    // Protocol #1 references take the arm's hulls below the table top (z = 0), and at the worst
    // frame no UR5 branch reaching the same palm pose keeps them above it (100 random restarts).
    use vividex_core::model::ik;
    let Some(mut t) = task(2, "relative", RewardParams::default(), 0) else { return };
    t.reset(Some(0));
    let robot = t.scene.robot.clone();
    let frames: Vec<Vec<f64>> = t.episode.pre_qpos.iter().chain(&t.episode.qpos).cloned().collect();
    let (worst_frame, worst_z) = frames
        .iter()
        .enumerate()
        .map(|(i, q)| (i, lowest_arm_hull_z(&robot, q)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    assert!(worst_z < -0.05, "the mustard reference's arm reaches only {worst_z} m (table top at 0)");
    let palm = robot.body_index(ur5_allegro::PALM_BODY).unwrap();
    let q = &frames[worst_frame];
    let target = robot.forward_kinematics(q)[palm];
    let mut best = f64::NEG_INFINITY;
    let mut x: u64 = 12345;
    for _ in 0..100 {
        let mut q0 = q.clone();
        for qi in q0.iter_mut().take(ur5_allegro::ARM_DOF) {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            *qi = ((x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * std::f64::consts::PI;
        }
        let (sol, ep, ew) = ik::solve_pose(&robot, &q0, palm, 0..ur5_allegro::ARM_DOF, &target, 300);
        if ep < 1e-4 && ew < 1e-3 {
            best = best.max(lowest_arm_hull_z(&robot, &sol));
        }
    }
    assert!(best.is_finite(), "no IK restart reached the palm pose");
    assert!(best < -0.02, "an IK branch keeps the arm {best} m from the table top");
    println!("mustard, stage 2 seed 0: worst frame {worst_frame}, arm {worst_z:.3} m; best of 100 IK branches {best:.3} m");
}
