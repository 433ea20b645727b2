//! Cameras, rasterisation, point-cloud observations and RGB images of a [`crate::sim::Scene`].
//!
//! [`camera`] (pinhole cameras, the upstream three, the SAPIEN scene's), [`mesh`] (triangle meshes from files and
//! primitives), [`geometry`] (what the cameras see, labelled and coloured), [`raster`] (software
//! z-buffer), [`pointcloud`] (fused, cropped, sampled point clouds with frame features) and
//! [`rgb`] (Lambert-shaded colour images).

pub mod camera;
pub mod geometry;
pub mod mesh;
pub mod pointcloud;
pub mod raster;
pub mod rgb;

pub use camera::{sapien_cameras, upstream_camera, upstream_cameras, Camera};
pub use geometry::{HandGeometry, Label, SceneGeometry};
pub use pointcloud::{FrameFeatures, ObsMode, PointCloudConfig, PointCloudObserver, Sampling};
pub use rgb::RgbRenderer;
