//! The rapier3d scene: table, robot multibody, object; stepping, contacts and snapshots.

pub mod scene;

pub use scene::{ArmCollisions, Scene, SimConfig, Snapshot};
