//! Reference trajectories: npz io, splitting and canonicalisation, per-episode augmentation.

pub mod allegro;
pub mod augment;
pub mod npz;
pub mod trajectory;

pub use trajectory::{Reference, Trajectory};
