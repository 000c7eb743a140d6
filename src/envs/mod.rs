//! Environments. Agents always act in [-1, 1]^act_dim; each task maps that to its own bounds.

pub mod lqr;
pub mod mujoco;
pub mod noise;
pub mod vehicle;

use candle_core::Tensor;
use rand_chacha::ChaCha12Rng;

use crate::{Error, Result};

pub use noise::{LEVEL_NAMES, LevelArg, NoiseKind, NoiseSpec, NoisyEnv};

/// One transition as the agent sees it.
#[derive(Debug, Clone)]
pub struct Step {
    pub obs: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    /// The step ended in a physics fault (MuJoCo: NaN/inf state or a solver warning); the
    /// episode is `terminated` there and training counts it (`physics_faults` in progress.csv).
    pub fault: bool,
}

/// A task. `true_state` is the full simulator state (never noisy); model-based algorithms
/// store it beside the observation.
pub trait Env: Send {
    fn name(&self) -> &str;
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    fn state_dim(&self) -> usize;
    fn max_steps(&self) -> usize;
    fn reset(&mut self, rng: &mut ChaCha12Rng) -> Vec<f64>;
    /// `action` is in [-1, 1]; values outside are clipped by the task.
    fn step(&mut self, action: &[f64]) -> Result<Step>;
    fn true_state(&self) -> Vec<f64>;
    /// Everything the next `step` depends on (simulator state, episode clock), so a run
    /// interrupted mid-episode continues exactly where it stopped.
    fn snapshot(&self) -> Vec<f64>;
    /// Put back what [`Env::snapshot`] returned (a snapshot of the same task).
    fn restore(&mut self, snap: &[f64]) -> Result<()>;
    /// Name and unit of true-state component `i`, for figure axes.
    fn state_label(&self, i: usize) -> String {
        format!("state[{i}]")
    }
    /// The true-state component figures show beside the actions by default.
    fn plot_state_index(&self) -> usize {
        0
    }
    /// Name of normalised action component `i`, for figure axes.
    fn action_label(&self, i: usize) -> String {
        format!("action[{i}]")
    }
}

/// The error for a snapshot of the wrong length.
pub(crate) fn bad_snapshot(env: &str, want: usize, got: usize) -> Error {
    Error::config(format!(
        "resume state: the {env} snapshot has {got} values, expected {want}; the checkpoint was made by another task"
    ))
}

/// Output of one batched model step.
pub struct ModelStep {
    pub state: Tensor,
    /// [B]
    pub reward: Tensor,
    /// [B], 1.0 where the step ended the episode.
    pub done: Tensor,
}

/// A differentiable, batched model of a task, on candle tensors (INFADP, MPC).
pub trait Model: Send + Sync {
    fn state_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// State [B, state_dim] and normalised action [B, act_dim] -> next state, reward, done.
    fn step(&self, state: &Tensor, action: &Tensor) -> candle_core::Result<ModelStep>;
    /// Noise-free observation of a batch of states.
    fn observe(&self, state: &Tensor) -> candle_core::Result<Tensor>;
}

/// Names accepted by `--env`.
/// MuJoCo tasks (Gymnasium v5) also accept their Gymnasium ids, e.g. "Walker2d-v5".
pub const ENV_NAMES: &[&str] = &[
    "lqr",
    "walker2d",
    "hopper",
    "humanoid",
    "ant",
    "reacher",
    "pusher",
    "inverted-double-pendulum",
    "half-cheetah",
    "inverted-pendulum",
    "swimmer",
    "vehicle-dlc",
    "vehicle-sine",
];

pub fn canonical_env(name: &str) -> Result<&'static str> {
    let lower = name.to_ascii_lowercase();
    ENV_NAMES
        .iter()
        .copied()
        .find(|n| *n == lower)
        .or_else(|| {
            mujoco::Task::from_name(&lower)
                .map(|t| t.name())
                .filter(|n| ENV_NAMES.contains(n))
        })
        .ok_or_else(|| Error::UnknownName {
            kind: "env",
            name: name.to_string(),
            valid: ENV_NAMES.join(", "),
        })
}

/// A task's two default observation-noise levels `[level1, level2]`, what `--noise level1` and
/// `--noise level2` mean for it (derivations beside each constant; docs/envs.md has the table).
pub fn noise_levels(env: &str) -> Result<[f64; 2]> {
    Ok(match canonical_env(env)? {
        "lqr" => lqr::NOISE_LEVELS,
        "vehicle-dlc" | "vehicle-sine" => vehicle::NOISE_LEVELS,
        other => mujoco::Task::from_name(other)
            .expect("canonical_env returns only known names")
            .noise_levels(),
    })
}

/// Default algorithm for each task.
pub fn default_algo(env: &str) -> &'static str {
    match env {
        "lqr" | "vehicle-dlc" | "vehicle-sine" => "infadp",
        e if mujoco::Task::from_name(e).is_some() => "dsac",
        _ => "infadp",
    }
}

pub fn make_env(name: &str, cfg: &crate::scenario::EnvConfig) -> Result<Box<dyn Env>> {
    match canonical_env(name)? {
        "lqr" => Ok(Box::new(lqr::Lqr::new(lqr::LqrConfig::from_env_config(
            cfg,
        )?))),
        "vehicle-dlc" => Ok(Box::new(vehicle::Vehicle::new(
            vehicle::VehicleConfig::from_env_config(vehicle::RefPath::DoubleLaneChange, cfg)?,
        ))),
        "vehicle-sine" => Ok(Box::new(vehicle::Vehicle::new(
            vehicle::VehicleConfig::from_env_config(vehicle::RefPath::Sine, cfg)?,
        ))),
        other => match mujoco::Task::from_name(other) {
            Some(task) => Ok(Box::new(mujoco::MjEnv::new(task)?)),
            None => unreachable!("canonical_env returns only known names"),
        },
    }
}

/// `n` environments of a task; MuJoCo tasks share one compiled model (read-only while
/// stepping), each environment owning its simulator data.
pub fn make_envs(
    name: &str,
    cfg: &crate::scenario::EnvConfig,
    n: usize,
) -> Result<Vec<Box<dyn Env>>> {
    if let Some(task) = mujoco::Task::from_name(canonical_env(name)?) {
        let model = mujoco::MjEnv::load_model(task)?;
        return (0..n)
            .map(|_| Ok(Box::new(mujoco::MjEnv::with_model(task, model.clone())?) as Box<dyn Env>))
            .collect();
    }
    (0..n).map(|_| make_env(name, cfg)).collect()
}

pub fn make_model(name: &str, cfg: &crate::scenario::EnvConfig) -> Result<Option<Box<dyn Model>>> {
    match canonical_env(name)? {
        "lqr" => Ok(Some(Box::new(lqr::LqrModel::new(
            lqr::LqrConfig::from_env_config(cfg)?,
        )))),
        "vehicle-dlc" => Ok(Some(Box::new(vehicle::VehicleModel::new(
            vehicle::VehicleConfig::from_env_config(vehicle::RefPath::DoubleLaneChange, cfg)?,
        )))),
        "vehicle-sine" => Ok(Some(Box::new(vehicle::VehicleModel::new(
            vehicle::VehicleConfig::from_env_config(vehicle::RefPath::Sine, cfg)?,
        )))),
        _ => Ok(None),
    }
}
