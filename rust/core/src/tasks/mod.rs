//! Tasks: the trajectory-guided imitation task and its per-task constants.

pub mod arm_action;
pub mod builder;
pub mod imitation;
pub mod params;

pub use imitation::{ActionMode, ImitationTask, Mode, TaskConfig};
