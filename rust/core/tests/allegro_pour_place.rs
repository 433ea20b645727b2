//! Pour and place inside with the UR5 + Allegro in the SAPIEN scene (`hand = Allegro`, issue 9):
//! defaults (the [SP] references `pour.npz` / `place.npz`), the layout on the SAPIEN table
//! (`TaskParams::pour_sapien` / `place_inside_sapien`), the per-reset IK, the tails (tilt over the
//! tank, banana turned into the mug), particles at rest, determinism and the errors. The dynamic
//! check (a scripted controller that pours) is `tests/test_allegro_env.py`. Needs the real data
//! (`../shared/vividex-data` or `$VIVIDEX_DATA`).

use rapier3d::na::{Point3, Vector3};
use std::path::PathBuf;
use vividex_core::model::hand::Hand;
use vividex_core::model::ur5_allegro;
use vividex_core::sim::SimConfig;
use vividex_core::tasks::builder::{build_assets, EnvSpec};
use vividex_core::tasks::imitation::ActionMode;
use vividex_core::tasks::kind::TaskScene;
use vividex_core::tasks::params::{sapien, TaskParams};
use vividex_core::tasks::{pour, place_inside, ImitationTask, Mode, TaskOptions};
use vividex_core::VividexError;

mod common;
use common::data_dir;

fn spec(dir: PathBuf, task: &str, stage: u8) -> EnvSpec {
    EnvSpec {
        task: task.into(),
        data_dir: Some(dir),
        hand: Hand::Allegro,
        sim: SimConfig::sapien(),
        action_mode: ActionMode::parse_for(Hand::Allegro, "relative", None, None).unwrap(),
        mode: Mode::Test,
        stage,
        ..Default::default()
    }
}

fn task(name: &str, stage: u8, seed: u64) -> Option<ImitationTask> {
    Some(build_assets(&spec(data_dir()?, name, stage)).unwrap().instantiate(seed).unwrap())
}

/// SAPIEN table: 1.125 x 1.08 centred at (0.5625, 0) (spec section 6).
fn on_table(x: f64, y: f64, half: f64) -> bool {
    x - half >= 0.0 && x + half <= 1.125 && (y.abs() + half) <= 0.54
}

#[test]
fn pour_defaults_and_layout_on_the_sapien_table() {
    let Some(t) = task("pour", 0, 0) else { return };
    assert_eq!(t.action_size(), 22);
    assert_eq!(t.observation_size(), 392 + 12);
    assert_eq!(t.observation().len(), 404);
    assert_eq!(t.config.params.horizon, 100);
    assert!(t.reference.source.ends_with("trajectories/allegro/pour.npz"), "{}", t.reference.source.display());
    assert_eq!(t.episode.pregrasp_steps(), sapien::PREGRASP_STEPS);
    let TaskScene::Pour(p) = &t.task_scene else { panic!("not pour") };
    let tank = p.tank_init.translation.vector;
    assert!((tank - Vector3::new(0.10, 0.25, 0.0)).norm() < 1e-12, "tank at {tank}");
    assert!(on_table(tank.x, tank.y, pour::TANK_HALF), "tank off the table: {tank}");
    let o = t.episode.object_pos[0];
    assert!((o.x - 0.40).abs() < 1e-12 && (o.y - 0.35).abs() < 1e-12, "mug starts at {o}");
    // The [MJ] offsets: goal (-0.025, -0.1) - mug (0.22, 0), tank (-0.08, -0.1) - mug.
    let g = t.episode.goal;
    assert!((g.x - (o.x - 0.245)).abs() < 1e-12 && (g.y - (o.y - 0.1)).abs() < 1e-12, "goal {g}");
    assert_eq!(p.particles.len(), 12);
    assert_eq!(p.particles_in_mug(&t.scene), 12);
}

#[test]
fn place_defaults_and_layout_on_the_sapien_table() {
    let Some(t) = task("place_inside", 0, 0) else { return };
    assert_eq!(t.observation_size(), 404);
    assert_eq!(t.config.params.horizon, 80);
    assert!(t.reference.source.ends_with("trajectories/allegro/place.npz"), "{}", t.reference.source.display());
    assert_eq!(t.scene.object.as_ref().unwrap().spec.id, "011_banana");
    // place.npz has 12 pre-grasp frames (pregrasp_step 11): the window is all of them.
    assert_eq!(t.episode.pregrasp_steps(), 12);
    let TaskScene::PlaceInside(p) = &t.task_scene else { panic!("not place") };
    let mug = p.mug_init.translation.vector;
    let o = t.episode.object_pos[0];
    assert!((o.x - 0.55).abs() < 1e-12 && (o.y - 0.20).abs() < 1e-12, "banana starts at {o}");
    assert!((mug.x - (o.x - 0.2208)).abs() < 1e-12 && (mug.y - o.y).abs() < 1e-12, "mug at {mug}");
    assert!(on_table(mug.x, mug.y, place_inside::MUG_RING_AXES.0 + place_inside::MUG_WALL_HALF[1]), "mug off the table: {mug}");
    assert_eq!(p.success(&t.scene), 0.0);
}

#[test]
fn reset_ik_reaches_every_reference_frame() {
    let Some(dir) = data_dir() else { return };
    for name in ["pour", "place_inside"] {
        for stage in [0u8, 1, 2] {
            let mut t = build_assets(&spec(dir.clone(), name, stage)).unwrap().instantiate(0).unwrap();
            for seed in 0..4u64 {
                t.reset(Some(seed));
                let palm = t.scene.robot.body_index(ur5_allegro::PALM_BODY).unwrap();
                let e = &t.episode;
                let worst = e
                    .pre_qpos
                    .iter()
                    .zip(&e.pre_jpos)
                    .chain(e.qpos.iter().zip(&e.jpos))
                    .map(|(q, j)| (t.scene.robot.forward_kinematics(q)[palm].translation.vector - j[0]).norm())
                    .fold(0.0f64, f64::max);
                assert!(worst < 1e-4, "{name} stage {stage} seed {seed}: palm IK off the reference by {worst} m");
            }
        }
    }
}

#[test]
fn pour_tail_tilts_the_mug_120_degrees_about_y_over_the_tank() {
    let Some(t) = task("pour", 0, 0) else { return };
    let e = &t.episode;
    let (first, last) = (e.object_quat[0], *e.object_quat.last().unwrap());
    let turn = last * first.inverse();
    let axis = turn.axis().unwrap();
    assert!((turn.angle() - 2.0 * std::f64::consts::PI / 3.0).abs() < 0.05, "tilt {} rad", turn.angle());
    assert!(axis.y.abs() > 0.99, "tilt axis {axis:?}");
    let end = *e.object_pos.last().unwrap();
    assert!((end - e.goal).norm() < 1e-9);
    // Keyframe at the 12 cm truncation: the pour happens ~12 cm above the start height.
    let lift = end.z - e.object_pos[0].z;
    assert!((0.12..0.15).contains(&lift), "pour height {lift}");
    // Over the tank: the goal is 5.5 cm toward +x of its centre, inside its walls.
    let TaskScene::Pour(p) = &t.task_scene else { panic!() };
    let d = end - p.tank_init.translation.vector;
    assert!(d.x.abs() < pour::TANK_HALF && d.y.abs() < pour::TANK_HALF, "goal {d} from the tank centre");
}

#[test]
fn place_tail_ends_with_the_banana_inside_the_mug() {
    let Some(t) = task("place_inside", 1, 3) else { return };
    let e = &t.episode;
    let TaskScene::PlaceInside(p) = &t.task_scene else { panic!() };
    let to_mug = p.mug_init.inverse();
    let end = to_mug * Point3::from(*e.object_pos.last().unwrap());
    assert!(end.x.hypot(end.y) < place_inside::SUCCESS_RADIUS && end.z > 0.0 && end.z < place_inside::SUCCESS_HEIGHT, "{end}");
    // Upright: the banana's long axis (body frame (-0.47, -0.88, 0.04), principal axis of its
    // contact pieces) ends within 25 deg of vertical after the -90 deg turn about x.
    let long = Vector3::new(-0.4717, -0.8808, 0.0421).normalize();
    let up = (e.object_quat.last().unwrap() * long).z.abs();
    assert!(up > 25f64.to_radians().cos(), "long axis z component {up}");
    // Keyframe: cut at 24 cm lift (the tail starts there); the 8 x 2 cm descent ends the reference.
    let zs: Vec<f64> = e.object_pos.iter().map(|p| p.z).collect();
    let n = zs.len();
    for k in n - 8..n {
        assert!((zs[k - 1] - zs[k] - 0.02).abs() < 1e-9, "descent step {k}");
    }
}

#[test]
fn particles_rest_in_the_mug_while_the_arm_holds_still() {
    let Some(mut t) = task("pour", 2, 3) else { return };
    let TaskScene::Pour(p) = t.task_scene.clone() else { panic!() };
    for step in 0..40 {
        t.scene.step();
        assert_eq!(p.particles_in_mug(&t.scene), 12, "a particle left the mug at step {step}");
    }
    let v: f64 = p.particles.iter().map(|&i| t.scene.extra_velocity(i).0.norm()).fold(0.0, f64::max);
    assert!(v < 0.05, "particles still move at {v} m/s after 2 s");
    assert_eq!(p.success(&t.scene), 0.0);
}

#[test]
fn same_seed_same_episode() {
    for name in ["pour", "place_inside"] {
        let run = || -> Option<Vec<Vec<f32>>> {
            let mut t = task(name, 2, 7)?;
            let mut obs = vec![t.reset(Some(11))];
            for k in 0..15 {
                let a: Vec<f64> = (0..22).map(|i| (0.37 * (i as f64) + 0.21 * k as f64).sin() * 0.3).collect();
                t.step(&a).unwrap();
                obs.push(t.observation());
            }
            Some(obs)
        };
        let (Some(a), Some(b)) = (run(), run()) else { return };
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), y.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), "{name}");
        }
    }
}

#[test]
fn params_keep_the_mujoco_offsets() {
    for (mj, sp) in [(TaskParams::pour(), TaskParams::pour_sapien()), (TaskParams::place_inside(), TaskParams::place_inside_sapien())] {
        let (dx, dy) = (sp.init_x - mj.init_x, sp.init_y - mj.init_y);
        assert!((sp.container_xy.0 - mj.container_xy.0 - dx).abs() < 1e-12 && (sp.container_xy.1 - mj.container_xy.1 - dy).abs() < 1e-12);
        assert!((sp.goal_x.0 - mj.goal_x.0 - dx).abs() < 1e-12 && (sp.goal_y.0 - mj.goal_y.0 - dy).abs() < 1e-12);
        assert_eq!((sp.x_jitter, sp.y_range, sp.horizon, sp.goal_relative_to_object), (mj.x_jitter, mj.y_range, mj.horizon, false));
        assert_eq!(sp.pregrasp_steps, Some(sapien::PREGRASP_STEPS));
        assert_eq!(sp.root_slide_ranges, None);
    }
}

#[test]
fn errors_name_the_offending_value() {
    let Some(dir) = data_dir() else { return };
    let mut s = spec(dir.clone(), "pour", 0);
    s.object = Some("banana".into());
    let e = build_assets(&s).and_then(|a| a.instantiate(0)).err().expect("pour needs the mug").to_string();
    assert!(e.contains("025_mug") && e.contains("011_banana"), "{e}");
    let mut s = spec(dir.clone(), "place_inside", 0);
    s.trajectory = Some("no_such_sequence".into());
    let e = build_assets(&s).err().unwrap();
    assert!(matches!(e, VividexError::UnknownName { .. }) && e.to_string().contains("no_such_sequence"), "{e}");
    let mut s = spec(dir, "pour", 0);
    s.task_options = TaskOptions { particle_count: None, particle_radius: Some(0.5), ..Default::default() };
    let e = build_assets(&s).err().unwrap().to_string();
    assert!(e.contains("particle_radius") && e.contains("0.5"), "{e}");
}
