//! The action low-pass filter as part of the task the agent learns in (the smoothing methods'
//! training mode; [`crate::lowpass`] has the deployment-only filter): the task receives
//!
//!   ā_t = β·ā_{t−1} + (1 − β)·clip(a_t),   ā_0 = clip(a_0)
//!
//! for the agent's action a_t, so every algorithm trains against the filter's lag. The filter's
//! memory ā_{t−1} and a first-step flag join the true state, so a model-based algorithm rolls
//! the same filter through its model ([`FilteredModel`]), and a checkpoint resumes mid-episode.
//! With `in_obs`, ā_{t−1} is appended to the observation (zeros at an episode's first step),
//! so the task stays Markov for the critic and the actor. The appended part is the agent's own
//! action, known exactly: observation noise is not added to it ([`Env::clean_obs_tail`]).
//!
//! The observation filter ō_t = β·ō_{t−1} + (1 − β)·(o_t + n_t) acts after the noise, so it
//! lives in [`super::NoisyEnv`]; its model twin is [`FilteredObsModel`], whose state carries
//! ō and which filters the noisy predicted observation INFADP hands it
//! ([`Model::filter_observation`]).

use candle_core::{D, Tensor};
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};

use super::env::{Env, Model, ModelStep, Step, bad_snapshot};
use crate::Result;
use crate::lowpass::{LowPass, check_beta};

/// `env_config.action_filter`: the training-mode action filter.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActionFilterConfig {
    /// β ∈ [0, 1): 0 passes the action through; the time constant is −1/ln β steps.
    pub beta: f64,
    /// Append the previous filtered action to the observation (default true).
    #[serde(default = "yes")]
    pub in_obs: bool,
}

fn yes() -> bool {
    true
}

impl ActionFilterConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_beta("env_config.action_filter.beta", self.beta)
    }
}

/// `env_config.obs_filter`: the training-mode observation filter (after the noise,
/// [`super::NoisyEnv::with_obs_filter`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObsFilterConfig {
    /// β ∈ [0, 1): 0 passes the observation through.
    pub beta: f64,
}

impl ObsFilterConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_beta("env_config.obs_filter.beta", self.beta)
    }
}

/// A task whose actions pass through the filter first.
pub struct FilteredEnv {
    inner: Box<dyn Env>,
    cfg: ActionFilterConfig,
    filter: LowPass,
    /// ā_{t−1}; None at an episode's first step.
    prev: Option<Vec<f64>>,
}

impl FilteredEnv {
    pub fn new(inner: Box<dyn Env>, cfg: ActionFilterConfig) -> Self {
        FilteredEnv {
            inner,
            cfg,
            filter: LowPass::new(cfg.beta),
            prev: None,
        }
    }

    fn observation(&self, mut obs: Vec<f64>) -> Vec<f64> {
        if self.cfg.in_obs {
            let a = self.inner.act_dim();
            obs.extend(self.prev.clone().unwrap_or_else(|| vec![0.0; a]));
        }
        obs
    }

    /// [ā_{t−1} or zeros, 1 at an episode's first step else 0].
    fn memory(&self) -> Vec<f64> {
        let mut m = self
            .prev
            .clone()
            .unwrap_or_else(|| vec![0.0; self.inner.act_dim()]);
        m.push(if self.prev.is_none() { 1.0 } else { 0.0 });
        m
    }

    fn set_memory(&mut self, m: &[f64]) {
        let a = self.inner.act_dim();
        self.prev = (m[a] == 0.0).then(|| m[..a].to_vec());
        self.filter.reset();
        if let Some(p) = &self.prev {
            // A reset filter passes its first input through: this seeds its memory with ā_{t−1}.
            self.filter.apply(p);
        }
    }
}

impl Env for FilteredEnv {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
            + if self.cfg.in_obs {
                self.inner.act_dim()
            } else {
                0
            }
    }
    fn clean_obs_tail(&self) -> usize {
        self.inner.clean_obs_tail()
            + if self.cfg.in_obs {
                self.inner.act_dim()
            } else {
                0
            }
    }
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }
    fn state_dim(&self) -> usize {
        self.inner.state_dim() + self.inner.act_dim() + 1
    }
    fn max_steps(&self) -> usize {
        self.inner.max_steps()
    }
    fn reset(&mut self, rng: &mut ChaCha12Rng) -> Vec<f64> {
        self.prev = None;
        self.filter.reset();
        let obs = self.inner.reset(rng);
        self.observation(obs)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step> {
        let clipped: Vec<f64> = action.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
        let applied = self.filter.apply(&clipped);
        let mut step = self.inner.step(&applied)?;
        self.prev = Some(applied);
        step.obs = self.observation(std::mem::take(&mut step.obs));
        Ok(step)
    }
    fn last_applied_action(&self) -> Option<Vec<f64>> {
        self.prev.clone()
    }
    fn true_state(&self) -> Vec<f64> {
        let mut s = self.inner.true_state();
        s.extend(self.memory());
        s
    }
    fn snapshot(&self) -> Vec<f64> {
        let mut s = self.inner.snapshot();
        s.extend(self.memory());
        s
    }
    fn restore(&mut self, snap: &[f64]) -> Result<()> {
        let m = self.inner.act_dim() + 1;
        if snap.len() < m {
            return Err(bad_snapshot(self.inner.name(), m, snap.len()));
        }
        let (inner, memory) = snap.split_at(snap.len() - m);
        self.inner.restore(inner)?;
        self.set_memory(memory);
        Ok(())
    }
    fn state_label(&self, i: usize) -> String {
        self.inner.state_label(i)
    }
    fn action_label(&self, i: usize) -> String {
        self.inner.action_label(i)
    }
    fn plot_state_index(&self) -> usize {
        self.inner.plot_state_index()
    }
}

/// The filter inside a task's differentiable model: the state is [s, ā_{t−1}, first].
pub struct FilteredModel {
    inner: Box<dyn Model>,
    cfg: ActionFilterConfig,
}

impl FilteredModel {
    pub fn new(inner: Box<dyn Model>, cfg: ActionFilterConfig) -> Self {
        FilteredModel { inner, cfg }
    }

    /// (s, ā_{t−1}, first [B, 1]) of a batch of filtered states.
    fn split(&self, state: &Tensor) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        let (n, a) = (self.inner.state_dim(), self.inner.act_dim());
        Ok((
            state.narrow(D::Minus1, 0, n)?,
            state.narrow(D::Minus1, n, a)?,
            state.narrow(D::Minus1, n + a, 1)?,
        ))
    }
}

impl Model for FilteredModel {
    fn state_dim(&self) -> usize {
        self.inner.state_dim() + self.inner.act_dim() + 1
    }
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }
    fn clean_obs_tail(&self) -> usize {
        self.inner.clean_obs_tail()
            + if self.cfg.in_obs {
                self.inner.act_dim()
            } else {
                0
            }
    }
    fn step(&self, state: &Tensor, action: &Tensor) -> candle_core::Result<ModelStep> {
        let (s, prev, first) = self.split(state)?;
        let a = action.clamp(-1.0, 1.0)?;
        let b = self.cfg.beta;
        let filtered = ((&prev * b)? + (&a * (1.0 - b))?)?;
        // first·a + (1 − first)·filtered: the first step of an episode passes through.
        let applied = (first.broadcast_mul(&a)? + (1.0 - &first)?.broadcast_mul(&filtered)?)?;
        let st = self.inner.step(&s, &applied)?;
        let next = Tensor::cat(&[&st.state, &applied, &first.zeros_like()?], D::Minus1)?;
        Ok(ModelStep {
            state: next,
            reward: st.reward,
            done: st.done,
        })
    }
    fn observe(&self, state: &Tensor) -> candle_core::Result<Tensor> {
        let (s, prev, _) = self.split(state)?;
        let o = self.inner.observe(&s)?;
        if self.cfg.in_obs {
            Tensor::cat(&[&o, &prev], D::Minus1)
        } else {
            Ok(o)
        }
    }
}

/// The observation filter inside a model: the state is [s, ō] with ō the filter's last output
/// (the sensor part of the observation), and INFADP passes each noisy predicted observation
/// through [`Model::filter_observation`].
pub struct FilteredObsModel {
    inner: Box<dyn Model>,
    beta: f64,
    /// Sensor entries of the inner model's observation (its clean tail excluded).
    sensor: usize,
}

impl FilteredObsModel {
    pub fn new(inner: Box<dyn Model>, beta: f64) -> candle_core::Result<Self> {
        let probe = Tensor::zeros(
            (1, inner.state_dim()),
            candle_core::DType::F32,
            &candle_core::Device::Cpu,
        )?;
        let sensor = inner.observe(&probe)?.dim(1)? - inner.clean_obs_tail();
        Ok(FilteredObsModel {
            inner,
            beta,
            sensor,
        })
    }
}

impl Model for FilteredObsModel {
    fn state_dim(&self) -> usize {
        self.inner.state_dim() + self.sensor
    }
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }
    fn clean_obs_tail(&self) -> usize {
        self.inner.clean_obs_tail()
    }
    fn step(&self, state: &Tensor, action: &Tensor) -> candle_core::Result<ModelStep> {
        let n = self.inner.state_dim();
        let st = self.inner.step(&state.narrow(D::Minus1, 0, n)?, action)?;
        let memory = state.narrow(D::Minus1, n, self.sensor)?;
        Ok(ModelStep {
            state: Tensor::cat(&[&st.state, &memory], D::Minus1)?,
            reward: st.reward,
            done: st.done,
        })
    }
    /// The clean observation; the filter acts in [`Model::filter_observation`], after noise.
    fn observe(&self, state: &Tensor) -> candle_core::Result<Tensor> {
        self.inner
            .observe(&state.narrow(D::Minus1, 0, self.inner.state_dim())?)
    }
    fn filters_observations(&self) -> bool {
        true
    }
    fn filter_observation(
        &self,
        state: &Tensor,
        obs: Tensor,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let n = self.inner.state_dim();
        let (s, memory) = (
            state.narrow(D::Minus1, 0, n)?,
            state.narrow(D::Minus1, n, self.sensor)?,
        );
        let (state, obs) = self.inner.filter_observation(&s, obs)?;
        let sensor = obs.narrow(D::Minus1, 0, self.sensor)?;
        let filtered = ((&memory * self.beta)? + (&sensor * (1.0 - self.beta))?)?;
        let cols = obs.dim(D::Minus1)?;
        let obs = if cols > self.sensor {
            let tail = obs.narrow(D::Minus1, self.sensor, cols - self.sensor)?;
            Tensor::cat(&[&filtered, &tail], D::Minus1)?
        } else {
            filtered.clone()
        };
        Ok((Tensor::cat(&[&state, &filtered], D::Minus1)?, obs))
    }
}
