//! vividex-core: the simulation core of vividex-envs.
//!
//! Data path: [`reference`] (trajectories, augmentation) -> [`sim`] (scene, step) ->
//! [`tasks`] (reward, observation, evaluation) -> [`batch`] (vectorised stepping).
//! [`model`] reads robots and objects; [`error`] is the one error type.

pub mod error;
pub mod math;
pub mod model;
pub mod sim;

pub use error::{Result, VividexError};
