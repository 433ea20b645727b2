//! Times scene steps of a relocate task (reference replay) to find where the time goes.
use std::path::PathBuf;
use std::time::Instant;
use vividex_core::tasks::builder::{build_assets, EnvSpec};
use vividex_core::tasks::Mode;

fn main() {
    let data = std::env::var("VIVIDEX_DATA").map(PathBuf::from).ok();
    let iters: usize = std::env::var("SOLVER_ITERS").ok().and_then(|s| s.parse().ok()).unwrap_or(4);
    let substeps: usize = std::env::var("SUBSTEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(10);
    let mut spec = EnvSpec { data_dir: data, mode: Mode::Test, ..Default::default() };
    spec.sim.solver_iterations = iters;
    spec.sim.substeps = substeps;
    spec.sim.timestep = 0.025 / substeps as f64;
    let assets = build_assets(&spec).unwrap();
    let mut task = assets.instantiate(0).unwrap();
    let acts = task.reference_actions();
    let n = 5;
    let t0 = Instant::now();
    let mut steps = 0;
    for ep in 0..n {
        task.reset(Some(ep));
        for a in &acts {
            task.step(a).unwrap();
            steps += 1;
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    println!("ms per control step: {:.3} (iters {iters}, substeps {substeps})", dt / steps as f64 * 1e3);
    let t0 = Instant::now();
    for _ in 0..200 {
        let _ = task.observation();
    }
    println!("ms per observation: {:.4}", t0.elapsed().as_secs_f64() / 200.0 * 1e3);
    let t0 = Instant::now();
    for _ in 0..200 {
        let _ = task.evaluate();
    }
    println!("ms per evaluate: {:.4}", t0.elapsed().as_secs_f64() / 200.0 * 1e3);
}
