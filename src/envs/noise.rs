//! Observation noise (GOPS `noise_observation.py` semantics): added to every observation the agent
//! sees, at reset and at every step, never to the true state, rewards or termination.
//!
//! The paper calls its levels "variance"; GOPS passes them as the standard deviation of a normal
//! distribution (or as the half-width of a uniform one). smode does the same: `level` is the
//! standard deviation for `gaussian` and the bound σ of U[-σ, σ] for `uniform`.

use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, Normal, Uniform};
use serde::{Deserialize, Serialize};

use super::env::{Env, Step, bad_snapshot};
use super::kind::EnvKind;
use crate::Result;
use crate::kind::Kind;
use crate::lowpass::LowPass;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NoiseKind {
    Gaussian,
    Uniform,
}

impl Kind for NoiseKind {
    const WHAT: &'static str = "noise kind";

    fn all() -> &'static [NoiseKind] {
        // No wildcard: a new variant fails to compile here until it is listed below too.
        match NoiseKind::Gaussian {
            NoiseKind::Gaussian | NoiseKind::Uniform => {}
        }
        &[NoiseKind::Gaussian, NoiseKind::Uniform]
    }

    fn name(self) -> &'static str {
        match self {
            NoiseKind::Gaussian => "gaussian",
            NoiseKind::Uniform => "uniform",
        }
    }
}

crate::impl_kind!(NoiseKind);

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSpec {
    pub kind: NoiseKind,
    /// Standard deviation (gaussian) or half-width (uniform), the same for every dimension.
    pub level: f64,
    /// `level1` or `level2` when the level was chosen by name: a record of the name beside the
    /// number it stood for on the run's task (the number is what is used). Kept only while the
    /// number still equals that level (see `scenario::Scenario::load`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level_name: Option<String>,
}

impl Default for NoiseSpec {
    fn default() -> Self {
        NoiseSpec {
            kind: NoiseKind::Gaussian,
            level: 0.0,
            level_name: None,
        }
    }
}

/// The names a noise level may be given by besides a number; `LEVEL_NAMES[i]` is
/// `envs::noise_levels(task)[i]`.
pub const LEVEL_NAMES: [&str; 2] = ["level1", "level2"];

/// A noise level as written on the command line or in a scenario: a number, or one of the
/// task's two default levels by name (resolved once the task is known).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LevelArg {
    Value(f64),
    /// Index into the task's `[level1, level2]`.
    Named(usize),
}

/// A number, or the name `level1`/`level2` (grid files' `levels:`).
impl Serialize for LevelArg {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            LevelArg::Value(x) => s.serialize_f64(*x),
            LevelArg::Named(i) => s.serialize_str(LEVEL_NAMES[*i]),
        }
    }
}

impl<'de> Deserialize<'de> for LevelArg {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Number(f64),
            Name(String),
        }
        let text = match Raw::deserialize(d)? {
            Raw::Number(x) => x.to_string(),
            Raw::Name(s) => s,
        };
        LevelArg::parse(&text).map_err(serde::de::Error::custom)
    }
}

impl std::fmt::Display for LevelArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LevelArg::Value(x) => write!(f, "{x}"),
            LevelArg::Named(i) => f.write_str(LEVEL_NAMES[*i]),
        }
    }
}

impl LevelArg {
    /// `level1`/`level2` (any case) or a finite number >= 0.
    pub fn parse(s: &str) -> std::result::Result<LevelArg, String> {
        let t = s.trim();
        if let Some(i) = LEVEL_NAMES.iter().position(|n| n.eq_ignore_ascii_case(t)) {
            return Ok(LevelArg::Named(i));
        }
        match t.parse::<f64>() {
            // + 0.0 turns -0 into 0, so "-0" names the same directory as "0".
            Ok(x) if x.is_finite() && x >= 0.0 => Ok(LevelArg::Value(x + 0.0)),
            _ => Err(level_error(t, None)),
        }
    }
}

/// The one error line for a bad level, naming every valid choice (with the task's numbers when
/// the task is known).
fn level_error(got: &str, task: Option<(EnvKind, [f64; 2])>) -> String {
    let names = match task {
        Some((env, l)) => format!("level1 ({} for {env}) or level2 ({} for {env})", l[0], l[1]),
        None => "level1 or level2 (the task's default levels)".to_string(),
    };
    format!(
        "noise level must be a finite number >= 0, {names} (got '{got}'); use e.g. 0.1 or level2"
    )
}

/// The largest noise level smode takes: observations are O(1)-scaled and GOPS' and the
/// paper's levels are at most 0.6, so a level beyond this is a typo, and one near f64's range
/// turns every observation, and then the policy's action, into inf or NaN.
pub const MAX_LEVEL: f64 = 1e6;

impl NoiseSpec {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !self.level.is_finite() || self.level < 0.0 {
            return Err(level_error(&self.level.to_string(), None));
        }
        if self.level > MAX_LEVEL {
            return Err(format!(
                "noise level {:e} is beyond any observation's scale (at most {MAX_LEVEL:e}); use e.g. 0.1 or level2",
                self.level
            ));
        }
        Ok(())
    }

    /// Set the level from a number or a level name (`--noise`, `noise.level`), resolving names
    /// against `env`'s default levels and recording the name in `level_name`.
    pub fn set_level(&mut self, s: &str, env: EnvKind) -> std::result::Result<(), String> {
        let levels = env.noise_levels();
        let arg = LevelArg::parse(s).map_err(|_| level_error(s.trim(), Some((env, levels))))?;
        match arg {
            LevelArg::Value(x) => {
                self.level = x;
                self.level_name = None;
            }
            LevelArg::Named(i) => {
                self.level = levels[i];
                self.level_name = Some(LEVEL_NAMES[i].to_string());
            }
        }
        Ok(())
    }

    /// This spec with a command line's `--noise-kind` and `--noise` applied (a level name
    /// resolved against `env`), validated.
    pub fn with_overrides(
        &self,
        kind: Option<NoiseKind>,
        level: Option<&str>,
        env: EnvKind,
    ) -> std::result::Result<NoiseSpec, String> {
        let mut n = self.clone();
        if let Some(k) = kind {
            n.kind = k;
        }
        if let Some(l) = level {
            n.set_level(l, env)?;
        }
        n.validate()?;
        Ok(n)
    }

    /// The noise's standard deviation per dimension: the level for gaussian, level/√3 for
    /// U[-level, level].
    pub fn std(&self) -> f64 {
        match self.kind {
            NoiseKind::Gaussian => self.level,
            NoiseKind::Uniform => self.level / 3f64.sqrt(),
        }
    }

    pub fn add(&self, obs: &mut [f64], rng: &mut ChaCha12Rng) {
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

/// An env whose observations carry noise from the wrapper's own seeded generator and,
/// optionally, then pass a low-pass filter (the training-mode observation filter,
/// `env_config.obs_filter`): ō_t = β·ō_{t−1} + (1 − β)·(o_t + n_t), ō_0 = o_0 + n_0, on the
/// sensor part of the observation (not on a clean tail such as the previous action). The
/// filter's memory ō_t joins the true state and the snapshot, so a model-based algorithm
/// rolls the same filter and a run resumes mid-episode exactly.
pub struct NoisyEnv {
    pub inner: Box<dyn Env>,
    pub spec: NoiseSpec,
    rng: ChaCha12Rng,
    filter: Option<LowPass>,
    /// ō_t, the filter's last output (sensor part), once an episode has started.
    memory: Option<Vec<f64>>,
}

impl NoisyEnv {
    pub fn new(inner: Box<dyn Env>, spec: NoiseSpec, seed: u64) -> Self {
        NoisyEnv {
            inner,
            spec,
            rng: ChaCha12Rng::seed_from_u64(seed),
            filter: None,
            memory: None,
        }
    }

    /// The same env with the observation filter of β `beta` after the noise (None: none).
    pub fn with_obs_filter(mut self, beta: Option<f64>) -> Self {
        self.filter = beta.map(LowPass::new);
        self
    }

    /// β of the observation filter, if the env has one.
    pub fn obs_filter_beta(&self) -> Option<f64> {
        self.filter.as_ref().map(LowPass::beta)
    }

    /// Sensor entries of the observation (all but the task's clean tail).
    fn sensor_dim(&self) -> usize {
        self.inner.obs_dim() - self.inner.clean_obs_tail()
    }

    /// Filter the sensor part of `obs` in place and remember it.
    fn filter_obs(&mut self, obs: &mut [f64]) {
        let n = self.sensor_dim();
        if let Some(f) = &mut self.filter {
            let y = f.apply(&obs[..n]);
            obs[..n].copy_from_slice(&y);
            self.memory = Some(y);
        }
    }

    /// Restart the noise stream (evaluations reuse the same noise sequence each time).
    pub fn reseed_noise(&mut self, seed: u64) {
        self.rng = ChaCha12Rng::seed_from_u64(seed);
    }

    /// The noise generator, for saving and restoring a run's exact position.
    pub fn noise_rng(&self) -> &ChaCha12Rng {
        &self.rng
    }

    pub fn set_noise_rng(&mut self, rng: ChaCha12Rng) {
        self.rng = rng;
    }

    pub fn reset(&mut self, rng: &mut ChaCha12Rng) -> Vec<f64> {
        let mut obs = self.inner.reset(rng);
        self.add_noise(&mut obs);
        if let Some(f) = &mut self.filter {
            f.reset();
        }
        self.filter_obs(&mut obs);
        obs
    }

    pub fn step(&mut self, action: &[f64]) -> Result<Step> {
        let mut step = self.inner.step(action)?;
        self.add_noise(&mut step.obs);
        self.filter_obs(&mut step.obs);
        Ok(step)
    }

    /// The filter's memory, or zeros before an episode has started.
    fn memory_or_zeros(&self) -> Vec<f64> {
        self.memory
            .clone()
            .unwrap_or_else(|| vec![0.0; self.sensor_dim()])
    }

    /// Noise on the sensor part of `obs` (all of it but the task's clean tail).
    fn add_noise(&mut self, obs: &mut [f64]) {
        let n = obs.len().saturating_sub(self.inner.clean_obs_tail());
        self.spec.add(&mut obs[..n], &mut self.rng);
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
    fn clean_obs_tail(&self) -> usize {
        self.inner.clean_obs_tail()
    }
    fn last_applied_action(&self) -> Option<Vec<f64>> {
        self.inner.last_applied_action()
    }
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
            + if self.filter.is_some() {
                self.sensor_dim()
            } else {
                0
            }
    }
    fn max_steps(&self) -> usize {
        self.inner.max_steps()
    }
    fn reset(&mut self, rng: &mut ChaCha12Rng) -> Vec<f64> {
        NoisyEnv::reset(self, rng)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step> {
        NoisyEnv::step(self, action)
    }
    fn true_state(&self) -> Vec<f64> {
        let mut s = self.inner.true_state();
        if self.filter.is_some() {
            s.extend(self.memory_or_zeros());
        }
        s
    }
    fn snapshot(&self) -> Vec<f64> {
        let mut s = self.inner.snapshot();
        if self.filter.is_some() {
            s.extend(self.memory_or_zeros());
        }
        s
    }
    fn restore(&mut self, snap: &[f64]) -> Result<()> {
        if self.filter.is_none() {
            return self.inner.restore(snap);
        }
        let m = self.sensor_dim();
        if snap.len() < m {
            return Err(bad_snapshot(self.inner.name(), m, snap.len()));
        }
        let (inner, memory) = snap.split_at(snap.len() - m);
        self.inner.restore(inner)?;
        // A reset filter passes its first input through: this seeds it with ō_t.
        if let Some(f) = &mut self.filter {
            f.reset();
            f.apply(memory);
        }
        self.memory = Some(memory.to_vec());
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// `std()` is the spread `add` draws: the level for gaussian, level/√3 for uniform (a
    /// half-width read as a std would overstate the noise by √3).
    #[test]
    fn std_is_the_standard_deviation_of_the_added_noise() {
        for kind in [NoiseKind::Gaussian, NoiseKind::Uniform] {
            let spec = NoiseSpec {
                kind,
                level: 0.3,
                level_name: None,
            };
            let mut v = vec![0.0; 200_000];
            spec.add(&mut v, &mut ChaCha12Rng::seed_from_u64(5));
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
            let rel = (var.sqrt() / spec.std() - 1.0).abs();
            assert!(
                rel < 0.01,
                "{kind}: sample std {} vs {}",
                var.sqrt(),
                spec.std()
            );
        }
    }
}
