//! The two interfaces every task implements: [`Env`], stepped one environment at a time, and
//! [`Model`], its differentiable batched twin for model-based algorithms (INFADP, MPC).

use candle_core::Tensor;
use rand_chacha::ChaCha12Rng;

use crate::{Error, Result};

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
    /// Trailing observation entries that are not sensor readings (the agent's own previous
    /// action, say), to which observation noise is not added.
    fn clean_obs_tail(&self) -> usize {
        0
    }
    fn act_dim(&self) -> usize;
    fn state_dim(&self) -> usize;
    fn max_steps(&self) -> usize;
    fn reset(&mut self, rng: &mut ChaCha12Rng) -> Vec<f64>;
    /// `action` is in [-1, 1]; values outside are clipped by the task.
    fn step(&mut self, action: &[f64]) -> Result<Step>;
    /// The action the last `step` applied, where it differs from the one given (a filter
    /// inside the task); None: the given one. Fluctuation is measured on the applied action.
    fn last_applied_action(&self) -> Option<Vec<f64>> {
        None
    }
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
    /// Trailing columns of [`Model::observe`] that are not sensor readings (no noise on them).
    fn clean_obs_tail(&self) -> usize {
        0
    }
    /// State [B, state_dim] and normalised action [B, act_dim] -> next state, reward, done.
    fn step(&self, state: &Tensor, action: &Tensor) -> candle_core::Result<ModelStep>;
    /// Noise-free observation of a batch of states.
    fn observe(&self, state: &Tensor) -> candle_core::Result<Tensor>;
    /// What the policy sees of a (noisy) observation `obs` of `state`, and the state that
    /// remembers it: an observation filter inside the task acts here ([`crate::envs::filtered`]).
    /// By default the observation as it is.
    /// Whether [`Model::filter_observation`] changes anything (an observation filter's memory
    /// of past noise is in the state, so no noise-free twin of a rollout exists).
    fn filters_observations(&self) -> bool {
        false
    }
    fn filter_observation(
        &self,
        state: &Tensor,
        obs: Tensor,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        Ok((state.clone(), obs))
    }
}
