//! Re-solving an Adroit reference's root within the slides' ranges (`reference::root_fit`) on a
//! real reference pushed past the range: slides in range, fingers and in-range frames untouched,
//! the hand kept near where the unclipped frames put it (much nearer than clipping does).

use rapier3d::na::Vector3;
use vividex_core::model::adroit;
use vividex_core::model::robot::Robot;
use vividex_core::reference::augment::EpisodeReference;
use vividex_core::reference::root_fit::{fit_root_in_range, ROOT_JOINTS};
use vividex_core::reference::Trajectory;

mod common;
use common::data_dir;

const SEQ: &str = "ycb-025_mug-20200709-subject-01-20200709_150949";

/// Mean distance (m) over the palm and fingertips between the hands of two joint vectors.
fn hand_distance(robot: &Robot, a: &[f64], b: &[f64]) -> f64 {
    let (pa, pb) = (robot.forward_kinematics(a), robot.forward_kinematics(b));
    let bodies: Vec<usize> = adroit::JPOS_BODIES.iter().map(|n| robot.body_index(n).unwrap()).collect();
    bodies.iter().map(|&i| (pa[i].translation.vector - pb[i].translation.vector).norm()).sum::<f64>() / bodies.len() as f64
}

#[test]
fn root_fit_keeps_the_slides_in_range_and_the_hand_where_the_reference_puts_it() {
    let Some(d) = data_dir() else { return };
    let robot = adroit::load_upstream(&d).unwrap();
    let t = Trajectory::load(&d.join("trajectories/ycb").join(format!("{SEQ}.npz"))).unwrap();
    let limits = robot.joint_limits();
    let x_hi = limits[0].1;
    // The last 20 frames as the manipulation part, their root pushed linearly up to 15 cm past the
    // ARTx limit (what a far goal does to the moved reference); 10 frames before as the pre-grasp.
    let n = t.robot_qpos.len();
    let pre: Vec<Vec<f64>> = t.robot_qpos[n - 30..n - 20].to_vec();
    let mut manip: Vec<Vec<f64>> = t.robot_qpos[n - 20..].to_vec();
    for (k, q) in manip.iter_mut().enumerate() {
        q[0] = x_hi - 0.05 + 0.2 * k as f64 / 19.0;
    }
    let original = manip.clone();
    let frame = |q: &Vec<Vec<f64>>| q.iter().map(|_| vec![Vector3::zeros(); 6]).collect::<Vec<_>>();
    let mut episode = EpisodeReference {
        pre_jpos: frame(&pre),
        jpos: frame(&manip),
        pre_qpos: pre.clone(),
        qpos: manip,
        object_pos: vec![Vector3::zeros(); 20],
        object_quat: vec![Default::default(); 20],
        goal: Vector3::zeros(),
    };
    let bodies: Vec<String> = adroit::JPOS_BODIES.iter().map(|s| s.to_string()).collect();
    let fit = fit_root_in_range(&robot, &bodies, &mut episode).unwrap();

    let outside = original.iter().filter(|q| q[0] > x_hi).count();
    assert!(outside >= 14, "the test pushes most frames out ({outside})");
    assert_eq!(fit.frames, outside, "every frame past the range and no other is re-solved");
    assert_eq!(episode.pre_qpos, pre, "pre-grasp frames inside the range are kept");
    let mut worst_clip = 0.0f64;
    for (k, (q, q0)) in episode.qpos.iter().zip(&original).enumerate() {
        for &i in &ROOT_JOINTS {
            assert!(q[i] >= limits[i].0 - 1e-12 && q[i] <= limits[i].1 + 1e-12, "frame {k} joint {i} = {} outside {:?}", q[i], limits[i]);
        }
        assert_eq!(q[ROOT_JOINTS.len()..], q0[ROOT_JOINTS.len()..], "frame {k}: the fingers are the reference's");
        if q0[0] <= x_hi {
            assert_eq!(q, q0, "frame {k} inside the range is kept");
            continue;
        }
        let mut clipped = q0.clone();
        clipped[0] = x_hi;
        let (err, clip) = (hand_distance(&robot, q, q0), hand_distance(&robot, &clipped, q0));
        worst_clip = worst_clip.max(clip);
        assert!(err <= 0.5 * clip + 1e-4, "frame {k}: re-solved hand {err} m off, clipped {clip} m");
        assert!(err <= fit.worst_error + 1e-9, "frame {k}: {err} m above the reported worst {}", fit.worst_error);
    }
    assert!(worst_clip > 0.14, "the last frame is 15 cm past the range ({worst_clip})");
    assert!(fit.worst_error < 0.04, "re-solved hands stay within 4 cm ({})", fit.worst_error);
    // Consecutive re-solved frames stay continuous (warm start, temporal term).
    let jump = episode.qpos.windows(2).map(|w| (0..6).map(|i| (w[0][i] - w[1][i]).abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
    assert!(jump < 0.1, "largest root change between frames {jump}");
}
