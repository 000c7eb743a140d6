//! Classical controllers that run on a task's differentiable model (baselines for the learned
//! policies).

pub mod mpc;
