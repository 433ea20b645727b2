//! Point clouds and RGB images of the upstream scene: points on the object's surface, crop,
//! marker never seen, seeded sampling, frame features.

use std::sync::Arc;
use vividex_core::model::{adroit, objects};
use vividex_core::render::pointcloud::PointSource;
use vividex_core::render::{FrameFeatures, HandGeometry, PointCloudConfig, PointCloudObserver, RgbRenderer, Sampling};
use vividex_core::sim::{Scene, SimConfig};
use rapier3d::na::{Isometry3, Vector3};

mod common;
use common::data_dir;

fn sugar_box_scene(dir: &std::path::Path) -> Scene {
    let robot = Arc::new(adroit::load_upstream(dir).unwrap());
    let spec = objects::builtin("004_sugar_box").unwrap();
    let mut scene = Scene::new(robot, Some(spec), SimConfig::default()).unwrap();
    scene.set_object_pose(&Isometry3::translation(-0.0625, 0.0, 0.0875));
    scene.set_marker(&Vector3::new(0.15, 0.1, 0.2));
    scene
}

#[test]
fn object_points_lie_on_the_box_and_nothing_else_is_seen() {
    let Some(dir) = data_dir() else { return };
    let scene = sugar_box_scene(&dir);
    let cfg = PointCloudConfig { num_points: 2048, ..Default::default() };
    let mut obs = PointCloudObserver::new(cfg, &scene, 3).unwrap();
    assert_eq!(obs.geometry.hand, HandGeometry::Visual);
    let (pts, src) = obs.fuse(&scene);
    let (pts, src) = (pts.to_vec(), src.to_vec());
    assert!(pts.len() > 2048, "only {} points fused", pts.len());
    let half = Vector3::new(0.019f32, 0.0445, 0.0875);
    let centre = Vector3::new(-0.0625f32, 0.0, 0.0875);
    let mut n_obj = 0;
    for (p, s) in pts.iter().zip(&src) {
        assert!(p.z > 0.0012, "table point {p:?}");
        assert!((p.coords - Vector3::new(0.15, 0.1, 0.2)).norm() > 0.02, "marker point {p:?}");
        if *s == PointSource::Object {
            n_obj += 1;
            let q = (p.coords - centre).abs() - half; // <= 0 inside
            let outside = q.map(|x| x.max(0.0)).norm();
            let dist = if outside > 0.0 { outside } else { -q.max() };
            assert!(dist < 5e-4, "object point {p:?} is {dist} m off the box surface");
        }
    }
    assert!(n_obj > 500, "{n_obj} object points");
    let o = obs.observe(&scene, &Vector3::new(0.0, 0.0, 0.2));
    assert_eq!(o.len(), 2048 * 3);
    assert_eq!(obs.valid_points(), 2048);
}

#[test]
fn sampling_is_seeded_and_features_have_their_channels() {
    let Some(dir) = data_dir() else { return };
    let scene = sugar_box_scene(&dir);
    let goal = Vector3::new(0.0, 0.0, 0.2);
    for sampling in [Sampling::Uniform, Sampling::Farthest] {
        let cfg = PointCloudConfig { num_points: 512, sampling, features: FrameFeatures::All, ..Default::default() };
        let mut a = PointCloudObserver::new(cfg.clone(), &scene, 7).unwrap();
        let mut b = PointCloudObserver::new(cfg.clone(), &scene, 7).unwrap();
        let mut c = PointCloudObserver::new(cfg, &scene, 8).unwrap();
        let (oa, ob, oc) = (a.observe(&scene, &goal), b.observe(&scene, &goal), c.observe(&scene, &goal));
        assert_eq!(oa.len(), 512 * 24);
        assert_eq!(oa, ob, "{sampling:?} not deterministic");
        assert_ne!(oa, oc, "{sampling:?} ignores the seed");
        // p - goal channels
        for row in oa.chunks(24) {
            assert!((row[3] - (row[0] - 0.0)).abs() < 1e-6 && (row[5] - (row[2] - 0.2)).abs() < 1e-6);
        }
    }
}

#[test]
fn depth_noise_moves_points_and_too_few_points_are_padded() {
    let Some(dir) = data_dir() else { return };
    let scene = sugar_box_scene(&dir);
    let goal = Vector3::zeros();
    let tiny = vividex_core::render::Camera::from_pos_quat("front", [0.0, -0.8, 0.8], [0.924, 0.383, 0.0, 0.0], 16, 16, 45.0).unwrap();
    let cfg = PointCloudConfig { cameras: vec![tiny], num_points: 512, ..Default::default() };
    let mut o = PointCloudObserver::new(cfg, &scene, 1).unwrap();
    let pts = o.observe(&scene, &goal);
    let valid = o.valid_points();
    assert!(valid > 0 && valid < 512, "{valid}");
    assert!(pts[valid * 3..].iter().all(|&x| x == 1.0), "padding is (1, 1, 1)");
    let noisy = PointCloudConfig { depth_noise_std: 0.01, num_points: 100000, ..Default::default() };
    let clean = PointCloudConfig { num_points: 100000, ..Default::default() };
    let a = PointCloudObserver::new(clean, &scene, 1).unwrap().observe(&scene, &goal);
    let b = PointCloudObserver::new(noisy, &scene, 1).unwrap().observe(&scene, &goal);
    assert_ne!(a, b);
}

#[test]
fn rgb_image_shows_the_object_colour() {
    let Some(dir) = data_dir() else { return };
    let scene = sugar_box_scene(&dir);
    let mut r = RgbRenderer::new(&scene, HandGeometry::Visual).unwrap();
    let cam = vividex_core::render::upstream_camera("front").unwrap();
    let img = r.render(&scene, &cam, true);
    assert_eq!(img.len(), 256 * 256 * 3);
    let distinct: std::collections::HashSet<[u8; 3]> = img.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    assert!(distinct.len() > 20, "flat image ({} colours)", distinct.len());
}

#[test]
fn timing_of_one_observation() {
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(adroit::load_upstream(&dir).unwrap());
    let spec = objects::load_from_data(&dir, "006_mustard_bottle").unwrap();
    let mut scene = Scene::new(robot, Some(spec), SimConfig::default()).unwrap();
    scene.set_object_pose(&Isometry3::translation(-0.0625, 0.0, 0.0865));
    let mut o = PointCloudObserver::new(PointCloudConfig::default(), &scene, 0).unwrap();
    assert!(o.geometry.object_visual_mesh);
    let goal = Vector3::zeros();
    let _ = o.observe(&scene, &goal);
    let t = std::time::Instant::now();
    for _ in 0..20 {
        let _ = o.observe(&scene, &goal);
    }
    let fused = o.fuse(&scene).0.len();
    eprintln!("observation: {:.3} ms, {} fused points, {} triangles", t.elapsed().as_secs_f64() * 50.0, fused, o.geometry.triangle_count());
    let t = std::time::Instant::now();
    scene.step();
    eprintln!("one control step: {:.3} ms", t.elapsed().as_secs_f64() * 1e3);
}

/// The UR5 + Allegro in the SAPIEN scene: its camera and crop box (`PointCloudConfig::sapien`),
/// the object seen on its surface, the hand drawn from its collision shapes, hand-frame features
/// over the palm and the 4 fingertips.
#[test]
fn allegro_point_cloud_in_the_sapien_scene() {
    let Some(dir) = data_dir() else { return };
    let robot = Arc::new(vividex_core::model::ur5_allegro::load(Some(&dir)).unwrap());
    let q0 = vividex_core::model::ur5_allegro::initial_qpos(&robot);
    let mut scene = Scene::new(robot, Some(objects::builtin("004_sugar_box").unwrap()), SimConfig::sapien()).unwrap();
    scene.set_qpos(&q0).unwrap(); // the UR5 start pose: palm at (0.65, 0.33, 0.17)
    let centre = Vector3::new(0.35f32, 0.35, 0.0875);
    scene.set_object_pose(&Isometry3::translation(0.35, 0.35, 0.0875));
    let cfg = PointCloudConfig { features: FrameFeatures::Hand, ..PointCloudConfig::sapien() };
    let mut obs = PointCloudObserver::new(cfg, &scene, 0).unwrap();
    assert_eq!(obs.geometry.hand, HandGeometry::Collision, "the URDF's visual meshes are not loaded");
    assert_eq!(obs.channels(), 18);
    let (pts, src) = obs.fuse(&scene);
    let (pts, src) = (pts.to_vec(), src.to_vec());
    let half = Vector3::new(0.019f32, 0.0445, 0.0875);
    let (mut n_obj, mut n_hand) = (0, 0);
    for (p, s) in pts.iter().zip(&src) {
        assert!(p.x > 0.0 && p.x < 1.125 && p.y.abs() < 0.5 && p.z > 0.005 && p.z < 1.0, "outside the [SP] crop box: {p:?}");
        match s {
            PointSource::Object => {
                n_obj += 1;
                let q = (p.coords - centre).abs() - half;
                let outside = q.map(|x| x.max(0.0)).norm();
                let dist = if outside > 0.0 { outside } else { -q.max() };
                assert!(dist < 5e-4, "object point {p:?} is {dist} m off the box surface");
            }
            PointSource::Hand => n_hand += 1,
        }
    }
    assert!(n_obj > 500 && n_hand > 500, "{n_obj} object and {n_hand} hand points");
    assert_eq!(obs.observe(&scene, &Vector3::new(0.35, 0.35, 0.2)).len(), 2048 * 18);
}
