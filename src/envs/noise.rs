//! Observation noise (GOPS `noise_observation.py` semantics): added to every observation the agent
//! sees, at reset and at every step, never to the true state, rewards or termination.
//!
//! The paper calls its levels "variance"; GOPS passes them as the standard deviation of a normal
//! distribution (or as the half-width of a uniform one). smode does the same: `level` is the
//! standard deviation for `gaussian` and the bound σ of U[-σ, σ] for `uniform`.

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal, Uniform};
use serde::{Deserialize, Serialize};

use super::{Env, Step};
use crate::Result;

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    Gaussian,
    Uniform,
}

impl NoiseKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            NoiseKind::Gaussian => "gaussian",
            NoiseKind::Uniform => "uniform",
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSpec {
    pub kind: NoiseKind,
    /// Standard deviation (gaussian) or half-width (uniform), the same for every dimension.
    pub level: f64,
}

impl Default for NoiseSpec {
    fn default() -> Self {
        NoiseSpec {
            kind: NoiseKind::Gaussian,
            level: 0.0,
        }
    }
}

impl NoiseSpec {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !self.level.is_finite() || self.level < 0.0 {
            return Err(format!(
                "noise level must be a finite number >= 0 (got {}); use e.g. --noise 0.1",
                self.level
            ));
        }
        Ok(())
    }

    pub fn add(&self, obs: &mut [f64], rng: &mut StdRng) {
        if self.level == 0.0 {
            return;
        }
        match self.kind {
            NoiseKind::Gaussian => {
                let d = Normal::new(0.0, self.level).expect("level validated");
                obs.iter_mut().for_each(|o| *o += d.sample(rng));
            }
            NoiseKind::Uniform => {
                let d = Uniform::new_inclusive(-self.level, self.level).expect("level validated");
                obs.iter_mut().for_each(|o| *o += d.sample(rng));
            }
        }
    }
}

/// An env whose observations carry noise from the wrapper's own seeded generator.
pub struct NoisyEnv {
    pub inner: Box<dyn Env>,
    pub spec: NoiseSpec,
    rng: StdRng,
}

impl NoisyEnv {
    pub fn new(inner: Box<dyn Env>, spec: NoiseSpec, seed: u64) -> Self {
        NoisyEnv {
            inner,
            spec,
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// Restart the noise stream (evaluations reuse the same noise sequence each time).
    pub fn reseed_noise(&mut self, seed: u64) {
        self.rng = StdRng::seed_from_u64(seed);
    }

    pub fn reset(&mut self, rng: &mut StdRng) -> Vec<f64> {
        let mut obs = self.inner.reset(rng);
        self.spec.add(&mut obs, &mut self.rng);
        obs
    }

    pub fn step(&mut self, action: &[f64]) -> Result<Step> {
        let mut step = self.inner.step(action)?;
        self.spec.add(&mut step.obs, &mut self.rng);
        Ok(step)
    }
}

/// A noisy env is an env: what it observes is noisy, everything else is the inner task's.
impl Env for NoisyEnv {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }
    fn max_steps(&self) -> usize {
        self.inner.max_steps()
    }
    fn reset(&mut self, rng: &mut StdRng) -> Vec<f64> {
        NoisyEnv::reset(self, rng)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step> {
        NoisyEnv::step(self, action)
    }
    fn true_state(&self) -> Vec<f64> {
        self.inner.true_state()
    }
}
