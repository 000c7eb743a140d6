//! Training algorithms and what they share; the loop that drives them is [`crate::trainer`].
//!
//! * [`infadp`]: model-based (LQR, vehicle); [`dsac`] (DSAC-T), [`sac`], [`td3`]: model-free.
//!   Each file is one algorithm, top to bottom: config and defaults, loss formulas, update.
//! * [`offpolicy`]: the building blocks DSAC-T, SAC and TD3 share (twin critic, TanhGauss
//!   sample, actor optimisers, checkpoint tensors) and [`offpolicy::OffPolicyAgent`], the
//!   interface the trainer calls.
//! * [`settings`]: the loop settings every config embeds ([`settings::LoopConfig`]) and the
//!   validation helpers; [`temperature`]: the automatic entropy α of SAC and DSAC-T;
//!   [`metrics`]: named update metrics (progress.csv columns).
//! * [`vars`]: variables by name (target copies, saving and restoring variables and Adam
//!   state); [`saved`]: the typed non-tensor resume state.
//! * [`collect`]: the environments a run acts in; [`replay`]: the replay buffer.
//! * [`caps`]: the CAPS smoothness terms any algorithm adds to its actor loss.
//! * [`kind`]: the algorithm names.

pub mod caps;
pub mod collect;
pub mod dsac;
pub mod infadp;
pub mod kind;
pub mod metrics;
pub mod offpolicy;
pub mod replay;
pub mod sac;
pub mod saved;
pub mod settings;
pub mod td3;
pub mod temperature;
pub mod vars;

pub use kind::AlgoKind;
