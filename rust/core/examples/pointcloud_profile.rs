//! Times the stages of one point-cloud observation on the upstream scene (needs the data dir).
//! `cargo run --release -p vividex-core --example pointcloud_profile`
use rapier3d::na::{Isometry3, Vector3};
use std::sync::Arc;
use std::time::Instant;
use vividex_core::model::{adroit, objects};
use vividex_core::render::raster::{Frame, Rasterizer};
use vividex_core::render::{Label, PointCloudConfig, PointCloudObserver};
use vividex_core::sim::{Scene, SimConfig};

/// Median of `n` timings of `f` (ms): robust on a shared machine.
fn median_ms(n: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..n)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    t[n / 2]
}

fn main() {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "../shared/vividex-data".into()));
    let robot = Arc::new(adroit::load_upstream(&dir).unwrap());
    let spec = objects::load_from_data(&dir, "006_mustard_bottle").unwrap();
    let mut scene = Scene::new(robot, Some(spec), SimConfig::default()).unwrap();
    scene.set_object_pose(&Isometry3::translation(-0.0625, 0.0, 0.0865));
    let mut o = PointCloudObserver::new(PointCloudConfig::default(), &scene, 0).unwrap();
    for p in &o.geometry.parts {
        println!("{:24} {:?} tris {:6} closed {} oriented {} vol {:.3e}", p.name, p.label, p.mesh.triangles.len(), p.mesh.closed, p.mesh.oriented, p.mesh.signed_volume());
    }
    for cell in [0.0015, 0.002, 0.003] {
        let m = &o.geometry.parts[0].mesh;
        let sm = m.simplified(cell);
        let hand: usize = o.geometry.parts.iter().filter(|p| p.label == Label::Hand).map(|p| p.mesh.triangles.len()).sum();
        println!("object cell {cell}: {} -> {} triangles (hand now {hand})", m.triangles.len(), sm.triangles.len());
    }
    let n = 51;
    let goal = Vector3::zeros();
    for (cell, err, par) in [(0.003, 0.0, false), (0.003, 0.00025, false), (0.0, 0.00025, false), (0.0, 0.0005, true), (0.0, 0.0005, false)] {
        let cfg = PointCloudConfig { hand_mesh_cell: cell, mesh_error: err, parallel_cameras: par, ..PointCloudConfig::default() };
        let mut ob = PointCloudObserver::new(cfg, &scene, 0).unwrap();
        let tris = |l: Label| -> usize { ob.geometry.parts.iter().filter(|p| p.label == l).map(|p| p.mesh.triangles.len()).sum() };
        let (to, th) = (tris(Label::Object), tris(Label::Hand));
        let ms = median_ms(n, || { ob.observe(&scene, &goal); });
        println!("hand cell {cell} mesh_error {err} parallel {par}: object {to} + hand {th} triangles, observe {ms:.3} ms");
    }
    println!("observe: {:.3} ms", median_ms(n, || { o.observe(&scene, &goal); }));
    let g = o.geometry.clone();
    let poses = g.poses(&scene);
    let mut r = Rasterizer::default();
    let mut f = Frame::default();
    let cams = o.config.cameras.clone();
    for label in [Label::Object, Label::Hand] {
        let ms = median_ms(n, || {
            for c in &cams {
                f.clear(c.width, c.height);
                r.draw(c, &g, &poses, |p| p.label == label, &mut f);
            }
        });
        println!("raster {label:?} x3: {ms:.3} ms");
    }
    let mut frames = vec![Frame::default(), Frame::default(), Frame::default()];
    let ms = median_ms(n, || {
        for (ci, c) in cams.iter().enumerate() {
            frames[ci].clear(c.width, c.height);
            r.draw(c, &g, &poses, |p| matches!(p.label, Label::Object | Label::Hand), &mut frames[ci]);
        }
    });
    println!("raster both x3 (3 frames): {ms:.3} ms");
    println!("fuse: {:.3} ms", median_ms(n, || { o.fuse(&scene); }));
    println!("observe again: {:.3} ms", median_ms(n, || { o.observe(&scene, &goal); }));
    println!("control step: {:.3} ms", median_ms(n, || scene.step()));
    println!("observe after steps: {:.3} ms", median_ms(n, || { o.observe(&scene, &goal); }));
}
