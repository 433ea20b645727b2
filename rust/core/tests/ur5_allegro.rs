//! The UR5 + Allegro robot read from the data's URDF: kinematics against the Allegro references
//! and the public UR5 geometry.

use std::path::PathBuf;
use vividex_core::model::ur5_allegro;
use vividex_core::reference::npz::{read_npz, NpyArray};

mod common;
use common::data_dir;

fn numeric(a: &NpyArray) -> (Vec<usize>, Vec<f64>) {
    match a {
        NpyArray::Numeric { shape, data, .. } => (shape.clone(), data.clone()),
        NpyArray::Str(_) => panic!("expected numbers"),
    }
}

#[test]
fn arm_robot_has_22_driven_joints_and_fixed_base() {
    let Some(dir) = data_dir() else { return };
    let robot = ur5_allegro::load(Some(&dir)).unwrap();
    assert_eq!(robot.dof(), 22);
    assert_eq!(robot.actuators.len(), 22);
    assert_eq!(&robot.joint_names()[..6], &ur5_allegro::ARM_JOINTS.map(String::from)[..]);
    assert_eq!(robot.joints[6].1.name, "right_gripper_joint_00");
    assert_eq!(robot.joints[21].1.name, "right_gripper_joint_15");
    assert_eq!(robot.actuators[0].kp, 2e5);
    assert_eq!(robot.actuators[6].kp, 200.0);
    assert_eq!(robot.joints[0].1.damping, 4e4);
    assert_eq!(robot.joints[6].1.damping, 60.0);
    // Thumb rotation joint 12 has the Allegro's asymmetric range.
    let (lo, hi) = robot.joint_limits()[18];
    assert!((lo - 0.463).abs() < 1e-9 && (hi - 1.396).abs() < 1e-9, "{lo} {hi}");
    assert_eq!(robot.base.translation.vector.as_slice(), &ur5_allegro::BASE_POSITION[..]);
    // The hand's primitives (palm box, 16 link boxes, 4 tip spheres) and the arm's hulls collide.
    let n: usize = robot.bodies.iter().map(|b| b.geoms.len()).sum();
    assert_eq!(n, 21 + ur5_allegro::ARM_HULLS);
}

#[test]
fn ur5_flange_at_zero_matches_the_published_geometry() {
    // Universal Robots' UR5 DH parameters (d1 0.089159, a2 -0.425, a3 -0.39225, d4 0.10915,
    // d5 0.09465, d6 0.0823 m; ur_description ur5 default_kinematics): at q = 0 the flange of the
    // ROS model sits at (a2 + a3, -(d4 + d6), d1 - d5) = (-0.81725, -0.19145, -0.005491) in the
    // DH base frame, i.e. (0.81725, 0.19145, -0.005491) in base_link (base_link_inertia is yawed by
    // pi). This URDF is a calibrated UR5: within 5 mm.
    let Some(dir) = data_dir() else { return };
    let robot = ur5_allegro::load(Some(&dir)).unwrap();
    let fk = robot.forward_kinematics(&[0.0; 22]);
    let flange = robot.body_index("right_flange").unwrap();
    let p = fk[flange].translation.vector - robot.base.translation.vector;
    let nominal = [0.81725, 0.19145, -0.005491];
    for k in 0..3 {
        assert!((p[k] - nominal[k]).abs() < 0.005, "flange {p:?} vs nominal {nominal:?}");
    }
}

#[test]
fn floating_hand_fk_reproduces_reference_jpos() {
    let Some(dir) = data_dir() else { return };
    let robot = ur5_allegro::load_floating(Some(&dir)).unwrap();
    assert_eq!(robot.dof(), 22);
    let idx: Vec<usize> = ur5_allegro::JPOS_BODIES.iter().map(|b| robot.body_index(b).unwrap()).collect();
    let traj_dir = dir.join("trajectories/allegro");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&traj_dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    assert!(files.len() >= 280, "{} Allegro references", files.len());
    let (mut frames, mut worst) = (0usize, 0.0f64);
    for f in &files {
        let a = read_npz(f).unwrap();
        let (qs, q) = numeric(&a["robot_qpos"]);
        let (js, j) = numeric(&a["robot_jpos"]);
        assert_eq!(qs[1], 22, "{f:?}");
        assert_eq!(&js[1..], &[5, 3], "{f:?}");
        // robot_jpos frames follow robot_qpos frame by frame until the retargeted tail begins
        // (its waypoints have no qpos); the palm tells which frames are which.
        let mut matched = 0;
        for t in 0..js[0].min(qs[0]) {
            let qt = &q[t * 22..(t + 1) * 22];
            let palm_ref = [-qt[0], -qt[1], qt[2]];
            let jt = &j[t * 15..(t + 1) * 15];
            if (0..3).any(|k| (jt[k] - palm_ref[k]).abs() > 1e-9) {
                break;
            }
            let fk = robot.forward_kinematics(qt);
            for (p, &bi) in idx.iter().enumerate() {
                let x = fk[bi].translation.vector;
                for k in 0..3 {
                    worst = worst.max((x[k] - jt[p * 3 + k]).abs());
                }
            }
            matched += 1;
        }
        assert!(matched >= 15, "{f:?}: only {matched} frames before the tail");
        frames += matched;
    }
    assert!(worst < 1e-6, "FK differs from robot_jpos by {worst} m");
    eprintln!("{} files, {frames} frames, worst FK error {worst:e} m", files.len());
}

fn allegro_ref(dir: &std::path::Path, name: &str) -> (Vec<Vec<f64>>, usize) {
    let a = read_npz(&dir.join("trajectories/allegro").join(name)).unwrap();
    let (qs, q) = numeric(&a["robot_qpos"]);
    let (_, p) = numeric(&a["pregrasp_step"]);
    ((0..qs[0]).map(|t| q[t * 22..(t + 1) * 22].to_vec()).collect(), p[0] as usize)
}

/// World pose of the reference palm for the scene's object start `offset` (module docs of ur5_allegro).
fn reference_palm(dir: &std::path::Path, q: &[f64], offset: [f64; 2]) -> rapier3d::na::Isometry3<f64> {
    let floating = ur5_allegro::load_floating(Some(dir)).unwrap();
    let palm = floating.body_index(ur5_allegro::PALM_BODY).unwrap();
    let mut p = floating.forward_kinematics(q)[palm];
    p.translation.vector.x += offset[0];
    p.translation.vector.y += offset[1];
    p
}

#[test]
fn twist_ik_follows_a_commanded_twist() {
    use rapier3d::na::Vector6;
    use vividex_core::model::ik;
    let Some(dir) = data_dir() else { return };
    let robot = ur5_allegro::load(Some(&dir)).unwrap();
    let palm = robot.body_index(ur5_allegro::PALM_BODY).unwrap();
    let q = ur5_allegro::initial_qpos(&robot);
    let dt = 0.05;
    // 0.1 m/s along a diagonal and 0.3 rad/s about z for 1 s (20 control steps), kinematically.
    let twist = Vector6::new(0.06, -0.05, 0.06, 0.0, 0.0, 0.3);
    // Realised twist per control step against the command, for the upstream damping and for a
    // nearly undamped solve (which isolates the Jacobian: the damping alone explains the rest).
    let run = |lambda: f64| {
        let mut q = q.clone();
        let (mut worst, mut worst_cos) = (0.0f64, 1.0f64);
        for _ in 0..20 {
            let before = robot.forward_kinematics(&q)[palm];
            let arm = ik::twist_to_targets(&robot, &q, palm, 0..6, &twist, dt, lambda, ik::MAX_JOINT_SPEED);
            q[..6].copy_from_slice(&arm);
            let after = robot.forward_kinematics(&q)[palm];
            let got = ik::pose_error(&before, &after) / dt;
            worst = worst.max((got - twist).norm() / twist.norm());
            worst_cos = worst_cos.min(got.dot(&twist) / (got.norm() * twist.norm()));
        }
        (worst, worst_cos)
    };
    let (err, cos) = run(ik::DLS_LAMBDA);
    eprintln!("twist IK over 1 s: lambda 0.05: worst relative error {err:.4}, cos {cos:.4}");
    // The damping costs speed along the weakest direction (smallest singular value 0.09 at the
    // upstream start pose: gain s^2 / (s^2 + lambda^2) = 0.78) but keeps the direction.
    assert!(err < 0.25 && cos > 0.97, "lambda 0.05: relative error {err}, cosine {cos}");
    // The Jacobian itself matches finite differences of the FK.
    let jac = ik::jacobian(&robot, &q, palm, 0..6);
    let p0 = robot.forward_kinematics(&q)[palm];
    for c in 0..6 {
        let mut q2 = q.clone();
        q2[c] += 1e-6;
        let fd = ik::pose_error(&p0, &robot.forward_kinematics(&q2)[palm]) / 1e-6;
        for r in 0..6 {
            assert!((fd[r] - jac[(r, c)]).abs() < 1e-5, "J[{r},{c}] = {} vs finite difference {}", jac[(r, c)], fd[r]);
        }
    }
}

#[test]
fn arm_reaches_the_reference_pregrasp_palm_pose() {
    use vividex_core::model::ik;
    let Some(dir) = data_dir() else { return };
    let robot = ur5_allegro::load(Some(&dir)).unwrap();
    let palm = robot.body_index(ur5_allegro::PALM_BODY).unwrap();
    for name in [
        "ycb-006_mustard_bottle-20200709-subject-01-20200709_143211.npz",
        "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853.npz",
        "ycb-004_sugar_box-20200918-subject-06-20200918_113441.npz",
    ] {
        let (q, p) = allegro_ref(&dir, name);
        let target = reference_palm(&dir, &q[p], [0.35, 0.35]);
        let q0 = ur5_allegro::initial_qpos(&robot);
        let (_, ep, ew) = ik::solve_pose(&robot, &q0, palm, 0..6, &target, 200);
        eprintln!("{name}: pre-grasp palm IK error {ep:.2e} m {ew:.2e} rad");
        assert!(ep < 1e-4 && ew < 1e-3, "{name}: {ep} m {ew} rad");
    }
}

#[test]
fn scene_holds_and_tracks_with_the_arm() {
    use std::sync::Arc;
    use vividex_core::sim::{Scene, SimConfig};
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(ur5_allegro::load(Some(&dir)).unwrap());
    let mut scene = Scene::new(robot.clone(), None, SimConfig::sapien()).unwrap();
    let mut q = ur5_allegro::initial_qpos(&robot);
    scene.set_qpos(&q).unwrap();
    let fk = robot.forward_kinematics(&q);
    for (i, b) in robot.bodies.iter().enumerate() {
        let err = (scene.body_pose(i).translation.vector - fk[i].translation.vector).norm();
        assert!(err < 2e-5, "body {} differs from FK by {err} m", b.name);
    }
    // Hold the start pose 2 s (gravity compensated), then track a new arm + finger target 2 s.
    scene.set_ctrl(&scene.ctrl_for_qpos(&q)).unwrap();
    for _ in 0..40 {
        scene.step();
    }
    let held = scene.qpos();
    let drift = held.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(drift < 1e-3, "start pose drifts {drift} rad");
    let limits = robot.joint_limits();
    for (k, qk) in q.iter_mut().take(6).enumerate() {
        *qk += 0.2 * if k % 2 == 0 { 1.0 } else { -1.0 };
    }
    for k in 6..22 {
        q[k] = limits[k].0 + 0.6 * (limits[k].1 - limits[k].0);
    }
    scene.set_ctrl(&scene.ctrl_for_qpos(&q)).unwrap();
    for _ in 0..40 {
        scene.step();
    }
    let got = scene.qpos();
    for (i, (a, b)) in q.iter().zip(&got).enumerate() {
        assert!((a - b).abs() < 0.01, "joint {} target {a} reached {b}", robot.joints[i].1.name);
    }
    assert!(scene.is_finite());
}

#[test]
fn twist_action_moves_the_simulated_palm_as_commanded() {
    use std::sync::Arc;
    use vividex_core::sim::{Scene, SimConfig};
    use vividex_core::tasks::arm_action::{ArmActionMode, ArmHandAction};
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(ur5_allegro::load(Some(&dir)).unwrap());
    let palm = robot.body_index(ur5_allegro::PALM_BODY).unwrap();
    let cfg = SimConfig::sapien();
    let mut scene = Scene::new(robot.clone(), None, cfg.clone()).unwrap();
    let q0 = ur5_allegro::initial_qpos(&robot);
    scene.set_qpos(&q0).unwrap();
    scene.set_ctrl(&scene.ctrl_for_qpos(&q0)).unwrap();
    let act = ArmHandAction { mode: ArmActionMode::Twist, arm_dof: 6, palm, dt: cfg.control_dt() };
    // 0.1 m/s along -x, 0.05 m/s up, 0.2 rad/s about z, for 1 s (20 control steps at 20 Hz),
    // fingers held at 0.
    let mut a = vec![0.0; 22];
    a[0] = -0.1;
    a[2] = 0.05;
    a[5] = 0.2;
    let limits = robot.joint_limits();
    for i in 6..22 {
        a[i] = (0.0f64.clamp(limits[i].0, limits[i].1) - 0.5 * (limits[i].0 + limits[i].1)) / (0.5 * (limits[i].1 - limits[i].0));
    }
    let start = scene.body_pose(palm);
    let mut cmd: Vec<f64> = q0.clone();
    for _ in 0..20 {
        // The targets integrate from the last targets (the drive lag would otherwise eat the motion).
        cmd = act.targets(&robot, &cmd, &a, None).unwrap();
        scene.set_ctrl(&scene.ctrl_for_qpos(&cmd)).unwrap();
        scene.step();
    }
    for _ in 0..10 {
        scene.step();
    }
    let moved = vividex_core::model::ik::pose_error(&start, &scene.body_pose(palm));
    let want = [-0.1, 0.0, 0.05, 0.0, 0.0, 0.2];
    let lin: f64 = (0..3).map(|k| (moved[k] - want[k]).powi(2)).sum::<f64>().sqrt();
    let ang: f64 = (3..6).map(|k| (moved[k] - want[k]).powi(2)).sum::<f64>().sqrt();
    eprintln!("twist action, 1 s + 0.5 s settle: palm moved {:?}; error {lin:.4} m, {ang:.4} rad", moved.as_slice());
    // Measured: 6.5 mm of the 112 mm path, 1.7 mrad (the DLS damping, the drives' lag).
    assert!(lin < 0.012 && ang < 0.01, "palm moved {moved:?}, wanted {want:?}");
}

#[test]
fn allegro_references_convert_to_arm_joints() {
    use vividex_core::reference::allegro::AllegroTrajectory;
    let Some(dir) = data_dir() else { return };
    let arm = ur5_allegro::load(Some(&dir)).unwrap();
    let floating = ur5_allegro::load_floating(Some(&dir)).unwrap();
    let tips: Vec<usize> = ur5_allegro::JPOS_BODIES.iter().map(|b| arm.body_index(b).unwrap()).collect();
    for name in [
        "ycb-006_mustard_bottle-20200709-subject-01-20200709_143211.npz",
        "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853.npz",
        "ycb-004_sugar_box-20200918-subject-06-20200918_113441.npz",
    ] {
        let r = AllegroTrajectory::load(&dir.join("trajectories/allegro").join(name)).unwrap();
        let (t, ep, ew) = r.to_arm(&arm, &floating, [0.35, 0.35]).unwrap();
        eprintln!("{name}: {} frames ({} with qpos), worst palm IK {ep:.1e} m {ew:.1e} rad", t.len(), r.qpos_frames);
        assert!(ep < 1e-4 && ew < 1e-3, "{name}: palm IK {ep} m {ew} rad");
        assert_eq!(t.robot_qpos[0].len(), 22);
        // On the frames with qpos, the arm's FK reproduces all five reference points.
        for f in 0..r.qpos_frames {
            let fk = arm.forward_kinematics(&t.robot_qpos[f]);
            for (k, &b) in tips.iter().enumerate() {
                let e = (fk[b].translation.vector - t.robot_jpos[f][k]).norm();
                assert!(e < 2e-4, "{name} frame {f} point {k}: {e} m");
            }
        }
        assert!((t.object_translation[0].x - 0.35).abs() < 1e-9);
    }
    // Bad input names the key.
    let err = AllegroTrajectory::load(&dir.join("trajectories/ycb/ycb-006_mustard_bottle-20200709-subject-01-20200709_143211.npz"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("robot_qpos") && err.contains("22"), "{err}");
}

#[test]
fn arm_scene_is_deterministic_and_restores_exactly() {
    use std::sync::Arc;
    use vividex_core::model::objects;
    use vividex_core::sim::{Scene, SimConfig};
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(ur5_allegro::load(Some(&dir)).unwrap());
    let run = |scene: &mut Scene| -> Vec<f64> {
        let mut q = ur5_allegro::initial_qpos(&robot);
        for k in 0..30 {
            q[k % 22] += 0.01;
            scene.set_ctrl(&scene.ctrl_for_qpos(&q)).unwrap();
            scene.step();
        }
        let mut out = scene.qpos();
        out.extend(scene.object_pose().unwrap().translation.vector.iter());
        out
    };
    let make = || {
        let mut spec = objects::load_from_data(&dir, "006_mustard_bottle").unwrap();
        vividex_core::model::hand::Hand::Allegro.adapt_object(&mut spec);
        let mut s = Scene::new(robot.clone(), Some(spec), SimConfig::sapien()).unwrap();
        s.set_qpos(&ur5_allegro::initial_qpos(&robot)).unwrap();
        s
    };
    let (mut a, mut b) = (make(), make());
    let snap = a.snapshot();
    let ra = run(&mut a);
    assert_eq!(ra, run(&mut b), "two identical scenes diverge");
    a.restore(&snap);
    assert_eq!(ra, run(&mut a), "restore is not exact");
}

#[test]
fn force_limited_drives_cap_the_servo_force_and_keep_tracking() {
    // `SimConfig::servo_force_limits` (spec section 3: arm 500 Nm, fingers 10 Nm): the servos
    // become joint motors whose drive force kp (target - q) + c (v_target - qdot) is clipped.
    use std::sync::Arc;
    use vividex_core::sim::{Scene, SimConfig};
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(ur5_allegro::load(Some(&dir)).unwrap());
    assert_eq!(robot.actuators[0].force_limit, Some(500.0));
    assert_eq!(robot.actuators[6].force_limit, Some(10.0));
    let limited = SimConfig { servo_force_limits: true, solver_iterations: 20, ..SimConfig::sapien() };
    let q0 = ur5_allegro::initial_qpos(&robot);
    // Worst lag of the arm joints behind a 0.2 rad/s ramp over 1 s, with or without the ramp's
    // velocity as the velocity target.
    let lag = |config: SimConfig, with_velocity: bool| {
        let mut scene = Scene::new(robot.clone(), None, config).unwrap();
        scene.set_qpos(&q0).unwrap();
        scene.set_ctrl(&scene.ctrl_for_qpos(&q0)).unwrap();
        scene.step();
        let (dt, speed) = (scene.config.control_dt(), 0.2);
        let mut worst: f64 = 0.0;
        for k in 1..=20 {
            let mut target = q0.clone();
            let mut vel = vec![0.0; 22];
            for i in 0..6 {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                target[i] += sign * speed * dt * k as f64;
                if with_velocity {
                    vel[i] = sign * speed;
                }
            }
            scene.set_ctrl_with_velocity(&scene.ctrl_for_qpos(&target), &vel).unwrap();
            scene.step();
            let got = scene.qpos();
            worst = worst.max((0..6).map(|i| (got[i] - target[i]).abs()).fold(0.0, f64::max));
        }
        assert!(scene.is_finite());
        worst
    };
    // With the velocity target the drive force stays small and the limit does not bind: the
    // motor-driven arm tracks the ramp as the spring servo does (free space; the limit binds in
    // contact, tests/test_allegro.py::test_force_limits_cap_the_squeeze).
    let (free, capped) = (lag(SimConfig::sapien(), true), lag(limited, true));
    assert!(free < 0.01 && capped < 0.01, "lag with velocity targets: {free} / {capped} rad");
    let without = lag(SimConfig::sapien(), false);
    assert!(without > 0.02, "without the velocity target the servo lags c / kp x speed, got {without} rad");
}

/// The URDF's mesh scale (only the attachment pieces are in mm).
fn scale_of(mesh: &str) -> rapier3d::na::Vector3<f64> {
    let s = if mesh.starts_with("support_meshes") { 0.001 } else { 1.0 };
    rapier3d::na::Vector3::new(s, s, s)
}

#[test]
fn arm_collision_meshes_become_small_convex_hulls() {
    use vividex_core::model::mjcf::GeomShape;
    let Some(dir) = data_dir() else { return };
    let robot = ur5_allegro::load(Some(&dir)).unwrap();
    let mut hulls = vec![];
    let mut worst_gap = 0.0f64;
    for b in &robot.bodies {
        for g in &b.geoms {
            assert!(!matches!(g.shape, GeomShape::Mesh { .. }), "{}: a collision mesh was kept as a mesh", b.name);
            if let GeomShape::Convex { name, points } = &g.shape {
                assert!(g.collides());
                assert!((4..=ur5_allegro::HULL_MAX_VERTICES).contains(&points.len()), "{}: hull of {} vertices", b.name, points.len());
                // The thinned hull is within 1 cm of the full hull: for convex sets the Hausdorff
                // distance is the largest gap of their support functions over unit directions.
                let mesh = vividex_core::model::objects::read_stl_points(&dir.join("robots/ur5_allegro").join(name), scale_of(name)).unwrap();
                let full = ur5_allegro::convex_hull_vertices(&mesh, usize::MAX).unwrap();
                let support = |pts: &[rapier3d::na::Point3<f64>], d: &rapier3d::na::Vector3<f64>| pts.iter().map(|p| p.coords.dot(d)).fold(f64::NEG_INFINITY, f64::max);
                let n = 2000;
                let gap = (0..n)
                    .map(|k| {
                        // Fibonacci sphere directions
                        let z = 1.0 - (2.0 * k as f64 + 1.0) / n as f64;
                        let (r, phi) = ((1.0 - z * z).sqrt(), k as f64 * 2.399963229728653);
                        let d = rapier3d::na::Vector3::new(r * phi.cos(), r * phi.sin(), z);
                        support(&full, &d) - support(points, &d)
                    })
                    .fold(0.0, f64::max);
                println!("{name}: {} of {} vertices, gap {:.1} mm", points.len(), full.len(), gap * 1e3);
                assert!(gap < 0.01, "{name}: the thinned hull is {gap} m inside the full hull");
                worst_gap = worst_gap.max(gap);
                hulls.push(b.name.as_str());
            }
        }
    }
    assert_eq!(hulls.len(), ur5_allegro::ARM_HULLS);
    println!("thinned hulls: worst gap to the full hull {:.2} mm", 1e3 * worst_gap);
    for link in ["right_shoulder_link", "right_upper_arm_link", "right_forearm_link", "right_wrist_1_link", "right_wrist_2_link", "right_wrist_3_link", "right_ft300_sensor", "right_gripper_ur5_attachment"] {
        assert!(hulls.contains(&link), "{link} has no hull");
    }
}

#[test]
fn arm_hulls_stop_the_arm_at_the_table() {
    // Swing the shoulder lift (joint 1) or the elbow (joint 2) 2 rad towards the table in 2 s:
    // with `ArmCollisions::All` the upper arm / wrist 2 rests on the table top (z = 0, rapier's
    // soft contact lets it in by a few mm); with the default (`Objects`: the arm collides with
    // objects only) it sweeps through the table.
    use std::sync::Arc;
    use vividex_core::sim::{ArmCollisions, Scene, SimConfig};
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(ur5_allegro::load(Some(&dir)).unwrap());
    let q0 = ur5_allegro::initial_qpos(&robot);
    assert_eq!(SimConfig::sapien().arm_collisions, ArmCollisions::Objects);
    let sweep = |joint: usize, sign: f64, arm_collisions: ArmCollisions| {
        let mut scene = Scene::new(robot.clone(), None, SimConfig { arm_collisions, ..SimConfig::sapien() }).unwrap();
        scene.set_qpos(&q0).unwrap();
        let mut lowest = (f64::INFINITY, String::new());
        for k in 1..=40 {
            let mut target = q0.clone();
            target[joint] += sign * 0.05 * k as f64;
            scene.set_ctrl(&scene.ctrl_for_qpos(&target)).unwrap();
            scene.step();
            let poses: Vec<_> = (0..robot.bodies.len()).map(|i| scene.body_pose(i)).collect();
            let low = common::lowest_arm_hull_point(&robot, &poses);
            if low.0 < lowest.0 {
                lowest = low;
            }
        }
        assert!(scene.is_finite());
        lowest
    };
    for (joint, sign, link) in [(1, -1.0, "right_upper_arm_link"), (2, 1.0, "right_wrist_2_link")] {
        let (with, link_with) = sweep(joint, sign, ArmCollisions::All);
        let (without, link_without) = sweep(joint, sign, ArmCollisions::Objects);
        assert!(with > -0.005, "joint {joint}: {link_with} went {with} m into the table");
        assert!(without < -0.03, "joint {joint}: without table collisions {link_without} only reached {without} m");
        assert_eq!(link_without, link, "joint {joint}");
    }
}
