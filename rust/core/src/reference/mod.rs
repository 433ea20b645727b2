//! Reference trajectories: npz io, splitting and canonicalisation, per-episode augmentation, the root
//! refit within the slides' ranges.

pub mod allegro;
pub mod augment;
pub mod npz;
pub mod root_fit;
pub mod trajectory;

pub use trajectory::{Reference, Trajectory};
