//! The UR5 + Allegro robot read from the data's URDF: kinematics against the Allegro references
//! and the public UR5 geometry.

use std::path::PathBuf;
use vividex_core::model::ur5_allegro;
use vividex_core::reference::npz::{read_npz, NpyArray};

fn data_dir() -> Option<PathBuf> {
    let p = std::env::var("VIVIDEX_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/vividex-data")));
    p.is_dir().then_some(p)
}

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
    // Only the hand's primitives collide: palm box, 16 link boxes, 4 tip spheres.
    let n: usize = robot.bodies.iter().map(|b| b.geoms.len()).sum();
    assert_eq!(n, 21);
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
    let fk = robot.forward_kinematics(&vec![0.0; 22]);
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
