//! Retargeting (Eq. 1) on real references: accuracy, limits, couplings, kinematic pre-grasp.

use std::sync::Arc;
use vividex_core::model::{adroit, objects};
use vividex_core::reference::Trajectory;
use vividex_core::retarget::pregrasp::kinematic_pregrasp;
use vividex_core::retarget::{RetargetConfig, Retargeter};

mod common;
use common::data_dir;

const SEQS: [&str; 3] = [
    "ycb-006_mustard_bottle-20200709-subject-01-20200709_143211",
    "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853",
    "ycb-025_mug-20200709-subject-01-20200709_150949",
];

#[test]
fn retargeting_reproduces_real_keypoints_within_limits_and_couplings() {
    let Some(d) = data_dir() else { return };
    let robot = adroit::load_upstream(&d).unwrap();
    let links: Vec<String> = adroit::JPOS_BODIES.iter().map(|s| s.to_string()).collect();
    let solver = Retargeter::new(&robot, &links, RetargetConfig::default()).unwrap();
    let limits = robot.joint_limits();
    for seq in SEQS {
        let t = Trajectory::load(&d.join("trajectories/ycb").join(format!("{seq}.npz"))).unwrap();
        let start = std::time::Instant::now();
        let out = solver.retarget(&t.robot_jpos, None).unwrap();
        let el = start.elapsed().as_secs_f64();
        let mean = out.keypoint_error.iter().sum::<f64>() / out.keypoint_error.len() as f64;
        let max = out.keypoint_error.iter().cloned().fold(0.0, f64::max);
        let jump = out.qpos.windows(2).map(|w| w[0].iter().zip(&w[1]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
        let ref_jump = t.robot_qpos.windows(2).map(|w| w[0].iter().zip(&w[1]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
        eprintln!(
            "{seq}: T {} mean {:.2} mm max {:.2} mm, frame0 {:.2} mm iters0 {} mean iters {:.1}, max jump {jump:.3} (ref {ref_jump:.3}), {:.0} frames/s",
            t.len(), mean * 1e3, max * 1e3, out.keypoint_error[0] * 1e3, out.iterations[0],
            out.iterations.iter().sum::<usize>() as f64 / t.len() as f64, t.len() as f64 / el
        );
        assert!(mean <= 0.005, "{seq}: mean keypoint error {mean}");
        for q in &out.qpos {
            for (i, (&x, &(lo, hi))) in q.iter().zip(&limits).enumerate() {
                assert!(x >= lo && x <= hi, "joint {i} = {x} outside [{lo}, {hi}]");
            }
            for c in &robot.couplings {
                assert!((q[c.follower] - c.coeff * q[c.leader]).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn kinematic_replay_of_real_references_finds_their_pregrasp_step() {
    let Some(d) = data_dir() else { return };
    let robot = Arc::new(adroit::load_upstream(&d).unwrap());
    for seq in SEQS {
        let t = Trajectory::load(&d.join("trajectories/ycb").join(format!("{seq}.npz"))).unwrap();
        let obj = objects::load_from_data(&d, &t.object_name).unwrap();
        let poses: Vec<_> = t
            .object_translation
            .iter()
            .zip(&t.object_orientation)
            .map(|(p, q)| rapier3d::na::Isometry3::from_parts((*p).into(), *q))
            .collect();
        let r = kinematic_pregrasp(robot.clone(), obj, &t.robot_qpos, &poses).unwrap();
        eprintln!("{seq}: stored pregrasp {} ours {} (first contact {:?})", t.pregrasp_step, r.pregrasp_step, r.first_contact);
        assert_eq!(r.first_contact, Some(r.pregrasp_step + 1));
        assert!((r.pregrasp_step as i64 - t.pregrasp_step as i64).abs() <= 1, "{seq}: ours {} stored {}", r.pregrasp_step, t.pregrasp_step);
    }
}
