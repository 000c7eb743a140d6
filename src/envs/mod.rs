//! Environments. Agents always act in [-1, 1]^act_dim; each task maps that to its own bounds.
//! This module composes the tasks: [`EnvKind`] names them, [`EnvConfig`] is the scenario's
//! `env_config:` section, and [`make_env`] / [`make_model`] build them. The tasks import only
//! [`env`] (the traits), never this module.

pub mod env;
pub mod filtered;
pub mod kind;
pub mod lqr;
pub mod mujoco;
pub mod noise;
pub mod vehicle;

use serde::{Deserialize, Serialize};

use crate::Result;

pub use env::{Env, Model, ModelStep, Step};
pub use kind::EnvKind;
pub use noise::{LEVEL_NAMES, LevelArg, NoiseKind, NoiseSpec, NoisyEnv};

/// Task options (the scenario's `env_config:`). Fields a task does not use are rejected by the
/// scenario's validation, so a setting never silently does nothing.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// LQR: lower corner of the uniform initial-state box.
    pub init_low: Vec<f64>,
    /// LQR: upper corner of the uniform initial-state box.
    pub init_high: Vec<f64>,
    /// vehicle-dlc / vehicle-sine: overrides of the vehicle task's settings
    /// ([`vehicle::VehicleConfig`]; unset fields keep their defaults). Other tasks ignore it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<vehicle::VehicleConfig>,
    /// Every task: the action low-pass filter as part of the task the agent trains and is
    /// evaluated in ([`filtered`]); unset: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub action_filter: Option<filtered::ActionFilterConfig>,
    /// Every task: the observation low-pass filter after the noise, in training and
    /// evaluation ([`NoisyEnv::with_obs_filter`]); unset: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obs_filter: Option<filtered::ObsFilterConfig>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        // GOPS s2a1 train_space: mean 0 ± 1·std with std 1.
        EnvConfig {
            init_low: vec![-1.0, -1.0],
            init_high: vec![1.0, 1.0],
            vehicle: None,
            action_filter: None,
            obs_filter: None,
        }
    }
}

impl EnvConfig {
    /// The LQR task's settings: the initial-state box from here, the rest GOPS' s2a1.
    pub fn lqr(&self) -> Result<lqr::LqrConfig> {
        lqr::LqrConfig::with_init_box(&self.init_low, &self.init_high)
    }

    /// The vehicle task's settings along `path`, with this section's overrides.
    pub fn vehicle(&self, path: vehicle::RefPath) -> Result<vehicle::VehicleConfig> {
        vehicle::VehicleConfig::with_path(path, self.vehicle.clone().unwrap_or_default())
    }

    /// A setting `env` does not read, as the error line that says so.
    pub fn check_used_by(&self, env: EnvKind) -> std::result::Result<(), String> {
        if let Some(f) = &self.action_filter {
            f.validate()?;
        }
        if let Some(f) = &self.obs_filter {
            f.validate()?;
        }
        let d = EnvConfig::default();
        if env != EnvKind::Lqr && (self.init_low != d.init_low || self.init_high != d.init_high) {
            return Err(format!(
                "env_config.init_low/init_high are LQR's initial-state box and {env} does not use \
                 them; remove them"
            ));
        }
        if !env.is_vehicle() && self.vehicle.is_some() {
            return Err(format!(
                "env_config.vehicle holds the vehicle tasks' settings and {env} does not use \
                 them; remove it"
            ));
        }
        if self.init_low.len() != self.init_high.len()
            || self
                .init_low
                .iter()
                .zip(&self.init_high)
                // The box is sampled uniformly: its width must be finite too (a NaN bound
                // makes it NaN).
                .any(|(l, h)| l > h || !(h - l).is_finite())
        {
            return Err(
                "env_config.init_low and init_high must be finite, of equal length, low <= high, with a finite width"
                    .into(),
            );
        }
        Ok(())
    }
}

pub fn make_env(kind: EnvKind, cfg: &EnvConfig) -> Result<Box<dyn Env>> {
    let env: Box<dyn Env> = match kind {
        EnvKind::Lqr => Box::new(lqr::Lqr::new(cfg.lqr()?)),
        EnvKind::Vehicle(path) => Box::new(vehicle::Vehicle::new(cfg.vehicle(path)?)),
        EnvKind::Mujoco(task) => Box::new(mujoco::MjEnv::new(task)?),
    };
    Ok(cfg.wrap_env(env))
}

impl EnvConfig {
    /// The task with this section's training-mode action filter around it, if any.
    fn wrap_env(&self, env: Box<dyn Env>) -> Box<dyn Env> {
        match self.action_filter {
            Some(f) => Box::new(filtered::FilteredEnv::new(env, f)),
            None => env,
        }
    }

    fn wrap_model(&self, model: Box<dyn Model>) -> Result<Box<dyn Model>> {
        let model: Box<dyn Model> = match self.action_filter {
            Some(f) => Box::new(filtered::FilteredModel::new(model, f)),
            None => model,
        };
        Ok(match self.obs_filter {
            Some(f) => Box::new(filtered::FilteredObsModel::new(model, f.beta)?),
            None => model,
        })
    }

    /// The task under `noise` from a noise generator seeded with `seed`, with this section's
    /// observation filter after the noise: every environment a run trains or is evaluated in.
    pub fn noisy(&self, env: Box<dyn Env>, noise: NoiseSpec, seed: u64) -> NoisyEnv {
        NoisyEnv::new(env, noise, seed).with_obs_filter(self.obs_filter.map(|f| f.beta))
    }
}

/// `n` environments of a task; MuJoCo tasks share one compiled model (read-only while
/// stepping), each environment owning its simulator data.
pub fn make_envs(kind: EnvKind, cfg: &EnvConfig, n: usize) -> Result<Vec<Box<dyn Env>>> {
    if let EnvKind::Mujoco(task) = kind {
        let model = mujoco::MjEnv::load_model(task)?;
        return (0..n)
            .map(|_| {
                let env = Box::new(mujoco::MjEnv::with_model(task, model.clone())?);
                Ok(cfg.wrap_env(env))
            })
            .collect();
    }
    (0..n).map(|_| make_env(kind, cfg)).collect()
}

/// The task's differentiable model, where it has one ([`EnvKind::has_model`]).
pub fn make_model(kind: EnvKind, cfg: &EnvConfig) -> Result<Option<Box<dyn Model>>> {
    let model: Option<Box<dyn Model>> = match kind {
        EnvKind::Lqr => Some(Box::new(lqr::LqrModel::new(cfg.lqr()?))),
        EnvKind::Vehicle(path) => Some(Box::new(vehicle::VehicleModel::new(cfg.vehicle(path)?))),
        EnvKind::Mujoco(_) => None,
    };
    model.map(|m| cfg.wrap_model(m)).transpose()
}
