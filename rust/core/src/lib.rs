//! vividex-core: the simulation core of vividex-envs.
//!
//! Data path: [`reference`] (trajectories, augmentation) -> [`sim`] (scene, step) ->
//! [`tasks`] (reward, observation, evaluation) -> [`batch`] (vectorised stepping).
//! [`model`] reads robots and objects; [`error`] is the one error type.

pub mod builtin;
pub mod error;
pub mod math;
pub mod model;
pub mod reference;
pub mod render;
pub mod sim;
pub mod tasks;

pub use error::{Result, VividexError};
