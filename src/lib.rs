//! smode: train and evaluate smooth RL policies (SmODE and its baselines) in candle.
//!
//! The library is organised around three traits that meet in one training loop
//! (see docs/architecture.md): [`envs::Env`] (+ [`envs::Model`] for model-based tasks),
//! [`nets::Actor`], and the algorithms in [`algos`]. No algorithm knows which network it trains.

pub mod ablation;
pub mod algos;
pub mod checkpoint;
pub mod control;
pub mod curves;
pub mod envs;
pub mod error;
pub mod fluctuation;
pub mod kind;
pub mod lowpass;
pub mod metrics;
pub mod nets;
pub mod optim;
pub mod params;
pub mod plot;
pub mod progress;
pub mod response;
pub mod riccati;
pub mod rundir;
pub mod scenario;
pub mod trained;
pub mod trainer;

pub use error::{Error, Result};
