//! Retargeting human hand keypoints to robot joint trajectories (the paper's Eq. 1) and turning a
//! human demonstration (DexYCB hand joints + object pose) into a reference trajectory.
//!
//! * [`optimizer`]: the per-frame projected Levenberg-Marquardt for Eq. 1 (generic over `Robot`).
//! * [`correspondence`]: which robot body follows which MANO keypoint, one table per hand.
//! * [`robots`]: robots by name; the one place a new robot is registered.
//! * [`pregrasp`]: `pregrasp_step` from a kinematic replay in our simulator.
//! * [`demo`]: a whole demonstration to a [`crate::reference::Trajectory`] (npz format of
//!   `trajectories/ycb`).

pub mod correspondence;
pub mod demo;
pub mod optimizer;
pub mod pregrasp;
pub mod robots;

pub use optimizer::{RetargetConfig, RetargetOutput, Retargeter, ALPHA};
