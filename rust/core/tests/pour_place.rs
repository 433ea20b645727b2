//! Pour and place inside: particles rest in the mug, a scripted tilt pours them into the tank,
//! the banana's volume fraction inside the big mug, and long random runs stay finite.
//! These need the real data (`../shared/vividex-data` or `$VIVIDEX_DATA`) for the upstream hand.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::na::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vividex_core::tasks::builder::{build_assets, EnvSpec};
use vividex_core::tasks::kind::TaskScene;
use vividex_core::tasks::{ImitationTask, Mode, TaskOptions};

mod common;
use common::data_dir;

fn task(name: &str, options: TaskOptions, mode: Mode, stage: u8, seed: u64) -> Option<ImitationTask> {
    let dir = data_dir()?;
    let spec = EnvSpec { task: name.into(), task_options: options, data_dir: Some(dir), mode, stage, ..Default::default() };
    Some(build_assets(&spec).unwrap().instantiate(seed).unwrap())
}

fn pour_scene(t: &ImitationTask) -> &vividex_core::tasks::pour::PourScene {
    match &t.task_scene {
        TaskScene::Pour(p) => p,
        _ => panic!("not a pour task"),
    }
}

#[test]
fn particles_rest_in_the_mug_without_action() {
    for (opts, n) in [
        (TaskOptions::default(), 12),
        (TaskOptions { particle_count: Some(300), particle_radius: Some(0.004), ..Default::default() }, 300),
    ] {
        let Some(mut t) = task("pour", opts, Mode::Test, 2, 3) else { return };
        let p = pour_scene(&t).clone();
        assert_eq!(p.particles.len(), n);
        assert_eq!(p.particles_in_mug(&t.scene), n, "all particles start in the mug");
        // 2 s with the servo targets of the reset pose (the hand holds still, away from the mug).
        for step in 0..80 {
            t.scene.step();
            assert_eq!(p.particles_in_mug(&t.scene), n, "a particle left the mug at step {step}");
        }
        let rest: f64 = p.particles.iter().map(|&i| t.scene.extra_velocity(i).0.norm()).fold(0.0, f64::max);
        assert!(rest < 0.05, "particles still move at {rest} m/s after 2 s");
        assert_eq!(p.success(&t.scene), 0.0, "no particle is in the tank at the start");
    }
}

#[test]
fn particles_that_do_not_fit_are_a_clear_error() {
    let Some(dir) = data_dir() else { return };
    let spec = EnvSpec {
        task: "pour".into(),
        task_options: TaskOptions { particle_count: Some(400), particle_radius: Some(0.01), ..Default::default() },
        data_dir: Some(dir),
        ..Default::default()
    };
    let err = build_assets(&spec).unwrap().instantiate(0).err().expect("400 particles of 1 cm cannot fit").to_string();
    assert!(err.contains("do not fit"), "{err}");
    let spec = EnvSpec { task: "pour".into(), object: Some("banana".into()), data_dir: data_dir(), ..Default::default() };
    let err = build_assets(&spec).unwrap().instantiate(0).err().unwrap().to_string();
    assert!(err.contains("025_mug"), "{err}");
}

/// Moves the (kinematic) mug smoothly from `a` to `b` over `steps` control steps, substep by substep.
fn carry(t: &mut ImitationTask, a: &Isometry3<f64>, b: &Isometry3<f64>, steps: usize) {
    let n = steps * t.scene.config.substeps;
    for k in 1..=n {
        let s = k as f64 / n as f64;
        let s = s * s * (3.0 - 2.0 * s);
        let pose = a.lerp_slerp(b, s);
        t.scene.set_object_kinematic_target(&pose);
        t.scene.physics_step();
    }
}

#[test]
fn scripted_tilt_over_the_tank_pours_the_particles_into_it() {
    let Some(mut t) = task("pour", TaskOptions::default(), Mode::Test, 0, 0) else { return };
    let p = pour_scene(&t).clone();
    for _ in 0..20 {
        t.scene.step();
    }
    t.scene.set_object_kinematic(true);
    let start = t.scene.object_pose().unwrap();
    // The reference's pour pose (spec section 1): the goal (-0.025, -0.1) 12 cm up, then -120 deg about world y.
    let above = Isometry3::from_parts(Translation3::new(-0.025, -0.1, start.translation.z + 0.12), start.rotation);
    carry(&mut t, &start, &above, 40);
    assert_eq!(p.particles_in_mug(&t.scene), 12, "carrying the mug upright spilled particles");
    let tilted = Isometry3::from_parts(
        above.translation,
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -2.0 * std::f64::consts::PI / 3.0) * above.rotation,
    );
    carry(&mut t, &above, &tilted, 40);
    carry(&mut t, &tilted, &tilted, 60);
    let s = p.success(&t.scene);
    println!("scripted tilt: {s} of the particles in the tank");
    assert!(s >= 0.9, "only {s} of the particles reached the tank");
    assert!(t.scene.is_finite());
}

#[test]
fn banana_inside_the_mug_scores_and_on_the_table_does_not() {
    let Some(mut t) = task("place_inside", TaskOptions::default(), Mode::Test, 0, 0) else { return };
    let TaskScene::PlaceInside(p) = t.task_scene.clone() else { panic!() };
    assert!(p.points.len() > 500, "{} volume samples", p.points.len());
    assert_eq!(p.success(&t.scene), 0.0, "banana starts on the table");
    for _ in 0..10 {
        t.scene.step();
    }
    assert_eq!(t.evaluate().success, 0.0);
    // Upright along the mug's diagonal: long axis (y) turned toward z and tilted into the wide x direction.
    let mug = t.scene.extra_pose(p.mug);
    let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.6) * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let pose = Isometry3::from_parts(Translation3::from(mug.translation.vector + Vector3::new(0.0, 0.0, 0.08)), rot);
    t.scene.set_object_pose(&pose);
    let s0 = p.success(&t.scene);
    for _ in 0..40 {
        t.scene.step();
    }
    let s1 = t.evaluate().success;
    println!("banana in the mug: {s0} when placed, {s1} after 1 s ({} volume samples)", p.points.len());
    assert!(s0 >= 0.9 && s1 >= 0.9, "banana in the mug scores {s0} when placed, {s1} after 1 s");
}

fn random_run(name: &str, steps: usize) {
    let Some(mut t) = task(name, TaskOptions::default(), Mode::Test, 2, 7) else { return };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let n = t.action_size();
    let mut episodes = 0;
    for k in 0..steps {
        let a: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..=1.0)).collect();
        let r = t.step(&a).unwrap();
        let obs = t.observation();
        assert!(obs.iter().all(|x| x.is_finite()), "{name}: non-finite observation at step {k}");
        assert!(r.reward.total.is_finite() && (0.0..=1.0).contains(&r.eval.success), "{name}: step {k}");
        if r.terminated || r.truncated {
            assert!(t.scene.is_finite(), "{name}: non-finite state at step {k}");
            t.reset(None);
            episodes += 1;
        }
    }
    assert!(episodes >= steps / 101);
}

#[test]
fn random_actions_stay_finite_short() {
    random_run("pour", 2000);
    random_run("place_inside", 2000);
}

/// 10^5 random steps per task (issue 5): `cargo test --release -p vividex-core --test pour_place -- --ignored`.
#[test]
#[ignore]
fn random_actions_stay_finite_1e5() {
    std::thread::scope(|s| {
        s.spawn(|| random_run("pour", 100_000));
        s.spawn(|| random_run("place_inside", 100_000));
    });
    println!("10^5 random steps per task: all finite");
}


