//! How often the kinematic replay of `retarget::pregrasp` finds the `pregrasp_step` stored in the
//! real references, for several touch margins: histogram of (ours - stored) over all sequences.
//!
//! `VIVIDEX_DATA=../shared/vividex-data cargo run --release -p vividex-core --example pregrasp_agreement`

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use vividex_core::model::{adroit, objects};
use vividex_core::reference::Trajectory;
use vividex_core::retarget::pregrasp::{kinematic_pregrasp_with_margin, CONTACT_MARGIN};

fn main() {
    let d = PathBuf::from(std::env::var("VIVIDEX_DATA").unwrap_or_else(|_| "../shared/vividex-data".into()));
    let robot = Arc::new(adroit::load_upstream(&d).expect("Adroit model in the data directory"));
    let mut files: Vec<_> = std::fs::read_dir(d.join("trajectories/ycb")).expect("trajectories/ycb").map(|e| e.unwrap().path()).collect();
    files.sort();
    let margins = [0.0, 0.002, CONTACT_MARGIN, 0.004];
    let mut hist = vec![BTreeMap::<i64, usize>::new(); margins.len()];
    for f in &files {
        let t = Trajectory::load(f).unwrap();
        let obj = objects::load_from_data(&d, &t.object_name).unwrap();
        let poses: Vec<_> = t
            .object_translation
            .iter()
            .zip(&t.object_orientation)
            .map(|(p, q)| rapier3d::na::Isometry3::from_parts((*p).into(), *q))
            .collect();
        for (k, &m) in margins.iter().enumerate() {
            let r = kinematic_pregrasp_with_margin(robot.clone(), obj.clone(), &t.robot_qpos, &poses, m).unwrap();
            *hist[k].entry(r.pregrasp_step as i64 - t.pregrasp_step as i64).or_default() += 1;
        }
    }
    println!("{} sequences; histogram of pregrasp_step (ours - stored)", files.len());
    for (k, m) in margins.iter().enumerate() {
        let exact = hist[k].get(&0).copied().unwrap_or(0);
        let near: usize = (-1..=1).map(|o| hist[k].get(&o).copied().unwrap_or(0)).sum();
        println!("margin {:.1} mm: exact {exact}, within 1 frame {near}: {:?}", m * 1e3, hist[k]);
    }
}
