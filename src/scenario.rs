//! The scenario: one YAML file holds everything a run needs (env, net, algorithm, all
//! hyperparameters, noise, seed, step budget). CLI flags and `--set key.path=value` override it.
//! Unknown keys are errors, so a typo never silently falls back to a default.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_yaml_ng::Value;

use crate::algos::infadp::InfadpConfig;
use crate::envs::NoiseSpec;
use crate::nets::NetsConfig;
use crate::{Error, Result};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub env: String,
    pub net: String,
    /// Empty: the env's default algorithm.
    pub algo: String,
    pub seed: u64,
    /// Environment steps to train for.
    pub steps: u64,
    pub noise: NoiseSpec,
    pub env_config: EnvConfig,
    pub nets: NetsConfig,
    pub infadp: InfadpConfig,
    pub eval: EvalConfig,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            env: "lqr".into(),
            net: "mlp".into(),
            algo: String::new(),
            seed: 0,
            steps: 80_000,
            noise: NoiseSpec::default(),
            env_config: EnvConfig::default(),
            nets: NetsConfig::default(),
            infadp: InfadpConfig::default(),
            eval: EvalConfig::default(),
        }
    }
}

/// Task options. Fields a task does not use are ignored by it (documented per task).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// LQR: lower corner of the uniform initial-state box.
    pub init_low: Vec<f64>,
    /// LQR: upper corner of the uniform initial-state box.
    pub init_high: Vec<f64>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        // GOPS s2a1 train_space: mean 0 ± 1·std with std 1.
        EnvConfig {
            init_low: vec![-1.0, -1.0],
            init_high: vec![1.0, 1.0],
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Evaluate every this many environment steps (0: only at the end).
    pub interval: u64,
    pub episodes: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            interval: 8_000,
            episodes: 10,
        }
    }
}

impl Scenario {
    /// Read a scenario file, apply `key.path=value` overrides, validate.
    pub fn load(path: Option<&Path>, overrides: &[(String, String)]) -> Result<Scenario> {
        let mut value = match path {
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| Error::Read {
                    path: p.to_path_buf(),
                    source,
                })?;
                let mut v: Value = serde_yaml_ng::from_str(&text)
                    .map_err(|e| Error::config(format!("{}: malformed YAML: {e}", p.display())))?;
                v.apply_merge().map_err(|e| {
                    Error::config(format!("{}: bad YAML merge key: {e}", p.display()))
                })?;
                if v.is_null() {
                    v = Value::Mapping(Default::default());
                }
                if !v.is_mapping() {
                    return Err(Error::config(format!(
                        "{}: a scenario must be a YAML mapping of keys to values",
                        p.display()
                    )));
                }
                v
            }
            None => Value::Mapping(Default::default()),
        };
        for (key, raw) in overrides {
            set_path(&mut value, key, raw)?;
        }
        let origin = path
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| "command line".into());
        let sc: Scenario = serde_yaml_ng::from_value(value)
            .map_err(|e| Error::config(format!("{origin}: {e}")))?;
        sc.validate()
            .map_err(|e| Error::config(format!("{origin}: {e}")))?;
        Ok(sc)
    }

    pub fn validate(&self) -> std::result::Result<(), String> {
        crate::envs::canonical_env(&self.env).map_err(|e| e.to_string())?;
        crate::nets::canonical_net(&self.net).map_err(|e| e.to_string())?;
        if !self.algo.is_empty() {
            crate::algos::canonical_algo(&self.algo).map_err(|e| e.to_string())?;
        }
        if self.steps == 0 {
            return Err("steps must be at least 1".into());
        }
        if self.eval.episodes == 0 {
            return Err("eval.episodes must be at least 1".into());
        }
        self.noise.validate()?;
        self.nets.validate()?;
        self.infadp.validate()?;
        if self.env_config.init_low.len() != self.env_config.init_high.len()
            || self
                .env_config
                .init_low
                .iter()
                .zip(&self.env_config.init_high)
                .any(|(l, h)| !(l <= h) || !l.is_finite() || !h.is_finite())
        {
            return Err(
                "env_config.init_low and init_high must be finite, of equal length, low <= high"
                    .into(),
            );
        }
        Ok(())
    }

    /// The algorithm this run uses (the env's default when unset).
    pub fn algo_name(&self) -> &str {
        if self.algo.is_empty() {
            crate::envs::default_algo(&self.env)
        } else {
            &self.algo
        }
    }

    pub fn to_yaml(&self) -> String {
        serde_yaml_ng::to_string(self).expect("a Scenario always serialises")
    }
}

/// Set `a.b.c` in a YAML mapping to a scalar parsed as YAML (so `0.1`, `true`, `[64, 64]` work).
pub fn set_path(root: &mut Value, key: &str, raw: &str) -> Result<()> {
    let parsed: Value = serde_yaml_ng::from_str(raw)
        .map_err(|e| Error::config(format!("--set {key}={raw}: value is not valid YAML: {e}")))?;
    let mut cur = root;
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(Error::config(format!("--set {key}: empty key segment")));
    }
    for (i, part) in parts.iter().enumerate() {
        if !cur.is_mapping() {
            if cur.is_null() {
                *cur = Value::Mapping(Default::default());
            } else {
                return Err(Error::config(format!(
                    "--set {key}: '{}' is not a section",
                    parts[..i].join(".")
                )));
            }
        }
        let map = cur.as_mapping_mut().expect("checked above");
        let k = Value::String((*part).to_string());
        if i + 1 == parts.len() {
            map.insert(k, parsed);
            return Ok(());
        }
        cur = map.entry(k).or_insert(Value::Null);
    }
    Ok(())
}
