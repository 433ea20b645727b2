//! Tasks: the trajectory-guided imitation task, its per-task constants and the task-specific
//! scenes of pour and place inside.

pub mod arm_action;
pub mod builder;
pub mod imitation;
pub mod kind;
pub mod params;
pub mod place_inside;
pub mod pour;

pub use imitation::{ActionMode, ImitationTask, Mode, TaskConfig};
pub use kind::{TaskKind, TaskOptions};
