//! The scenario: one YAML file holds everything a run needs (env, net, algorithm, all
//! hyperparameters, noise, seed, step budget). CLI flags and `--set key.path=value` override it.
//! Unknown keys are errors, so a typo never silently falls back to a default.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_yaml_ng::Value;

use crate::algos::dsac::DsacConfig;
use crate::algos::infadp::InfadpConfig;
use crate::algos::sac::SacConfig;
use crate::algos::td3::Td3Config;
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
    /// Environment steps to train for (summed over all environments).
    pub steps: u64,
    /// Environments stepped in parallel while training (`--num-envs`); each iteration steps all
    /// of them once, so one iteration is `num_envs` environment steps.
    pub num_envs: usize,
    pub noise: NoiseSpec,
    pub env_config: EnvConfig,
    pub nets: NetsConfig,
    pub infadp: InfadpConfig,
    pub dsac: DsacConfig,
    pub sac: SacConfig,
    pub td3: Td3Config,
    pub eval: EvalConfig,
    /// A named set of settings applied under the file and the overrides (`preset: literal`: the
    /// paper's recurrent-state protocol read literally, docs/networks.md).
    pub preset: Preset,
}

/// Named groups of settings for the readings the paper leaves open.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// smode's defaults: state-consistent training (docs/results/smode-readings.md).
    #[default]
    Default,
    /// The paper read literally, smode's defaults before the readings comparison: SmODE's
    /// Δt = 1 per unfold (`elapsed_time: 6`), and the zero state in every update
    /// (INFADP `rollout_state: zero` without rollout noise; DSAC-T/SAC/TD3 `actor_state: zero`).
    Literal,
}

impl Preset {
    /// The settings this preset stands for, as a scenario fragment.
    fn values(&self) -> &'static str {
        match self {
            Preset::Default => "{}",
            Preset::Literal => {
                "{nets: {smode: {elapsed_time: 6.0}}, \
                 infadp: {rollout_state: zero, rollout_noise: false, burn_in: 0}, \
                 dsac: {actor_state: zero, burn_in: 0}, sac: {actor_state: zero, burn_in: 0}, \
                 td3: {actor_state: zero, burn_in: 0}}"
            }
        }
    }
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            env: "lqr".into(),
            net: "mlp".into(),
            algo: String::new(),
            seed: 0,
            steps: 80_000,
            num_envs: 1,
            noise: NoiseSpec::default(),
            env_config: EnvConfig::default(),
            nets: NetsConfig::default(),
            infadp: InfadpConfig::default(),
            dsac: DsacConfig::default(),
            sac: SacConfig::default(),
            td3: Td3Config::default(),
            eval: EvalConfig::default(),
            preset: Preset::Default,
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
    /// vehicle-dlc / vehicle-sine: overrides of the vehicle task's settings
    /// (`envs::vehicle::VehicleConfig`; unset fields keep their defaults). Other tasks ignore it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<crate::envs::vehicle::VehicleConfig>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        // GOPS s2a1 train_space: mean 0 ± 1·std with std 1.
        EnvConfig {
            init_low: vec![-1.0, -1.0],
            init_high: vec![1.0, 1.0],
            vehicle: None,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Evaluate every this many environment steps (0: only at the end).
    pub interval: u64,
    pub episodes: usize,
    /// SmODE and LTC: also evaluate with the ODE state zeroed at every step (the memoryless
    /// policy the actor updates train), in progress.csv's `*_stateless` columns. The carried-state
    /// evaluation stays the run's TAR and picks the best checkpoint.
    pub stateless: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            interval: 8_000,
            episodes: 10,
            stateless: true,
        }
    }
}

impl Scenario {
    /// Resolve a scenario: the task's built-in scenario (its paper settings, embedded from
    /// `scenarios/`), then the file, then `key.path=value` overrides; unknown keys are errors.
    pub fn load(path: Option<&Path>, overrides: &[(String, String)]) -> Result<Scenario> {
        let file = match path {
            Some(p) => Some((p.display().to_string(), read_yaml(p)?)),
            None => None,
        };
        // Which task's defaults to start from: the last word on `env` wins.
        let env = overrides
            .iter()
            .rev()
            .find(|(k, _)| k == "env")
            .and_then(|(_, v)| serde_yaml_ng::from_str::<String>(v).ok())
            .or_else(|| {
                file.as_ref()
                    .and_then(|(_, v)| v.get("env").and_then(|e| e.as_str().map(str::to_string)))
            })
            .unwrap_or_else(|| "lqr".to_string());
        let mut value = match builtin(&env) {
            Some((name, text)) => serde_yaml_ng::from_str(text)
                .map_err(|e| Error::config(format!("built-in {name}: {e}")))?,
            None => Value::Mapping(Default::default()),
        };
        // A preset sits between the task's defaults and the file, so either can still override
        // a single value of it; the last word on `preset` wins, as for `env`.
        let preset = overrides
            .iter()
            .rev()
            .find(|(k, _)| k == "preset")
            .map(|(_, v)| v.clone())
            .or_else(|| {
                file.as_ref().and_then(|(_, v)| {
                    v.get("preset")
                        .map(|p| serde_yaml_ng::to_string(p).unwrap_or_default())
                })
            });
        if let Some(raw) = preset {
            let p: Preset = serde_yaml_ng::from_str(&raw).map_err(|_| {
                Error::config(format!(
                    "preset must be default or literal (got {})",
                    raw.trim()
                ))
            })?;
            let v: Value = serde_yaml_ng::from_str(p.values()).expect("preset YAML is valid");
            merge(&mut value, v);
        }
        if let Some((_, v)) = &file {
            merge(&mut value, v.clone());
        }
        for (key, raw) in overrides {
            set_path(&mut value, key, raw)?;
        }
        let origin = file
            .as_ref()
            .map(|(n, _)| n.clone())
            .unwrap_or_else(|| "command line".into());
        resolve_noise_level(&mut value).map_err(|e| Error::config(format!("{origin}: {e}")))?;
        let sc: Scenario = serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            if path == "." {
                Error::config(format!("{origin}: {inner}"))
            } else {
                Error::config(format!("{origin}: {path}: {inner}"))
            }
        })?;
        sc.validate()
            .map_err(|e| Error::config(format!("{origin}: {e}")))?;
        Ok(sc)
    }

    /// A run's own `config.yaml` (resume, eval). One written before presets existed lacks
    /// `preset` and the settings added with it (`infadp.rollout_noise`, `<algo>.actor_state`);
    /// those runs trained under the literal protocol, so it fills them in.
    pub fn load_saved(path: &Path, overrides: &[(String, String)]) -> Result<Scenario> {
        let has_preset = read_yaml(path)?.get("preset").is_some();
        if has_preset || overrides.iter().any(|(k, _)| k == "preset") {
            return Scenario::load(Some(path), overrides);
        }
        let mut all = vec![("preset".to_string(), "literal".to_string())];
        all.extend(overrides.iter().cloned());
        Scenario::load(Some(path), &all)
    }

    pub fn validate(&self) -> std::result::Result<(), String> {
        crate::envs::canonical_env(&self.env).map_err(|e| e.to_string())?;
        crate::nets::canonical_net(&self.net).map_err(|e| e.to_string())?;
        if !self.algo.is_empty() {
            crate::algos::canonical_algo(&self.algo).map_err(|e| e.to_string())?;
        } else if crate::algos::canonical_algo(self.algo_name()).is_err() {
            return Err(format!(
                "{} trains with {} by default, which smode does not implement yet (available: {}); \
                 MuJoCo tasks can be replayed with `smode rollout` but not trained yet",
                self.env,
                self.algo_name(),
                crate::algos::ALGO_NAMES.join(", ")
            ));
        }
        if crate::algos::canonical_algo(self.algo_name()).ok() == Some("infadp")
            && crate::envs::make_model(&self.env, &self.env_config)
                .map_err(|e| e.to_string())?
                .is_none()
        {
            return Err(format!(
                "infadp needs a differentiable model of the task and {} has none; use --algo dsac, sac or td3",
                self.env
            ));
        }
        // A setting the task does not read would be silently ignored: say so instead.
        let env = crate::envs::canonical_env(&self.env).map_err(|e| e.to_string())?;
        let d = EnvConfig::default();
        if env != "lqr"
            && (self.env_config.init_low != d.init_low || self.env_config.init_high != d.init_high)
        {
            return Err(format!(
                "env_config.init_low/init_high are LQR's initial-state box and {env} does not use \
                 them; remove them"
            ));
        }
        if !env.starts_with("vehicle") && self.env_config.vehicle.is_some() {
            return Err(format!(
                "env_config.vehicle holds the vehicle tasks' settings and {env} does not use \
                 them; remove it"
            ));
        }
        if self.steps == 0 {
            return Err("steps must be at least 1".into());
        }
        if self.num_envs == 0 || self.num_envs > 256 {
            return Err(format!(
                "num_envs must be between 1 and 256 (got {}); use e.g. --num-envs 4",
                self.num_envs
            ));
        }
        // Episode results are preallocated: an absurd count must fail here, not abort on OOM
        // after the run directory exists.
        if self.eval.episodes == 0 || self.eval.episodes > 1_000_000 {
            return Err(format!(
                "eval.episodes must be between 1 and 1000000 (got {})",
                self.eval.episodes
            ));
        }
        self.noise.validate()?;
        self.nets.validate()?;
        self.infadp.validate()?;
        self.dsac.validate()?;
        self.sac.validate()?;
        self.td3.validate()?;
        if self.env_config.init_low.len() != self.env_config.init_high.len()
            || self
                .env_config
                .init_low
                .iter()
                .zip(&self.env_config.init_high)
                // The box is sampled uniformly: its width must be finite too.
                .any(|(l, h)| !(l <= h) || !(h - l).is_finite())
        {
            return Err(
                "env_config.init_low and init_high must be finite, of equal length, low <= high, with a finite width"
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

/// `noise.level` is a number or the name of one of the task's default levels (`level1`,
/// `level2`: `envs::noise_levels`). Names are resolved here, once every layer is merged and the
/// task is final: the number replaces the name, and the name is recorded in `noise.level_name`,
/// so a run's config.yaml holds both and loads back to the same number. A number keeps a
/// recorded name only while it still equals that level of this task: a later `--noise 0.3`, or
/// the config reused for another task, does not leave a stale name behind.
fn resolve_noise_level(value: &mut Value) -> std::result::Result<(), String> {
    let env = match value.get("env") {
        Some(Value::String(e)) => e.clone(),
        Some(_) => return Ok(()), // serde reports the wrong type
        None => "lqr".to_string(),
    };
    let Some(noise) = value.get_mut("noise").and_then(Value::as_mapping_mut) else {
        return Ok(());
    };
    let mut spec = NoiseSpec::default();
    match noise.get("level") {
        Some(Value::String(s)) => spec.set_level(s, &env)?,
        level @ (Some(Value::Number(_)) | None) => {
            let n = level
                .and_then(Value::as_f64)
                .unwrap_or(NoiseSpec::default().level);
            let Some(name) = noise.get("level_name").and_then(Value::as_str) else {
                return Ok(());
            };
            if crate::envs::canonical_env(&env).is_err() {
                return Ok(()); // validation names the unknown env
            }
            spec.set_level(name, &env).map_err(|_| {
                format!(
                    "noise.level_name '{name}' must be {}; select a level by name with noise.level",
                    crate::envs::LEVEL_NAMES.join(" or ")
                )
            })?;
            if spec.level_name.is_none() || n != spec.level {
                noise.remove("level_name");
            }
            return Ok(());
        }
        // A list, mapping or null: the same error as a bad string, naming the choices.
        Some(other) => {
            let text = serde_yaml_ng::to_string(other).unwrap_or_default();
            spec.set_level(&text.trim().replace('\n', " "), &env)?
        }
    }
    noise.insert("level".into(), Value::Number(spec.level.into()));
    match spec.level_name {
        Some(name) => noise.insert("level_name".into(), Value::String(name)),
        None => noise.remove("level_name"),
    };
    Ok(())
}

/// The built-in scenario of a task (the paper's settings for it), if it has one.
pub fn builtin(env: &str) -> Option<(&'static str, &'static str)> {
    match crate::envs::canonical_env(env).ok()? {
        "lqr" => Some((
            "scenarios/lqr-infadp.yaml",
            include_str!("../scenarios/lqr-infadp.yaml"),
        )),
        "vehicle-dlc" => Some((
            "scenarios/vehicle-dlc-infadp.yaml",
            include_str!("../scenarios/vehicle-dlc-infadp.yaml"),
        )),
        "vehicle-sine" => Some((
            "scenarios/vehicle-sine-infadp.yaml",
            include_str!("../scenarios/vehicle-sine-infadp.yaml"),
        )),
        "walker2d" => Some((
            "scenarios/walker2d-dsac.yaml",
            include_str!("../scenarios/walker2d-dsac.yaml"),
        )),
        // The other MuJoCo tasks of the paper (App. E, Table 11): Table 10's DSAC-T settings
        // with each task's λ1, λ2 and SmODE neurons.
        "humanoid" => Some((
            "scenarios/humanoid-dsac.yaml",
            include_str!("../scenarios/humanoid-dsac.yaml"),
        )),
        "pusher" => Some((
            "scenarios/pusher-dsac.yaml",
            include_str!("../scenarios/pusher-dsac.yaml"),
        )),
        "hopper" => Some((
            "scenarios/hopper-dsac.yaml",
            include_str!("../scenarios/hopper-dsac.yaml"),
        )),
        "reacher" => Some((
            "scenarios/reacher-dsac.yaml",
            include_str!("../scenarios/reacher-dsac.yaml"),
        )),
        "ant" => Some((
            "scenarios/ant-dsac.yaml",
            include_str!("../scenarios/ant-dsac.yaml"),
        )),
        "inverted-double-pendulum" => Some((
            "scenarios/inverted-double-pendulum-dsac.yaml",
            include_str!("../scenarios/inverted-double-pendulum-dsac.yaml"),
        )),
        _ => None,
    }
}

/// The built-in grid of `smode ablate --env <env> --what <what>`, if there is one.
pub fn builtin_ablation(
    env: &str,
    what: crate::ablation::What,
) -> Option<(&'static str, &'static str)> {
    use crate::ablation::What;
    match (crate::envs::canonical_env(env).ok()?, what) {
        // Paper §4.4 / Fig. 3 and Table 4: one LQR grid serves both SmODE ablations.
        ("lqr", What::Regularisers | What::SpectralNorm) => Some((
            "scenarios/ablation-lqr.yaml",
            include_str!("../scenarios/ablation-lqr.yaml"),
        )),
        // Paper Table 4: spectral normalisation on and off, Walker2d and Humanoid.
        ("walker2d", What::SpectralNorm) => Some((
            "scenarios/ablation-walker2d-sn.yaml",
            include_str!("../scenarios/ablation-walker2d-sn.yaml"),
        )),
        ("humanoid", What::SpectralNorm) => Some((
            "scenarios/ablation-humanoid-sn.yaml",
            include_str!("../scenarios/ablation-humanoid-sn.yaml"),
        )),
        // Paper §4.2 / Table 1: the four networks on the double lane change.
        ("vehicle-dlc", What::Nets) => Some((
            "scenarios/table1-vehicle.yaml",
            include_str!("../scenarios/table1-vehicle.yaml"),
        )),
        _ => None,
    }
}

fn read_yaml(p: &Path) -> Result<Value> {
    let text = std::fs::read_to_string(p).map_err(|source| Error::Read {
        path: p.to_path_buf(),
        source,
    })?;
    let mut v: Value = serde_yaml_ng::from_str(&text)
        .map_err(|e| Error::config(format!("{}: malformed YAML: {e}", p.display())))?;
    v.apply_merge()
        .map_err(|e| Error::config(format!("{}: bad YAML merge key: {e}", p.display())))?;
    if v.is_null() {
        v = Value::Mapping(Default::default());
    }
    if !v.is_mapping() {
        return Err(Error::config(format!(
            "{}: a scenario must be a YAML mapping of keys to values",
            p.display()
        )));
    }
    Ok(v)
}

/// Deep-merge `top` into `base`: mappings merge key by key, anything else replaces.
fn merge(base: &mut Value, top: Value) {
    match (base, top) {
        (Value::Mapping(b), Value::Mapping(t)) => {
            for (k, v) in t {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, t) => *b = t,
    }
}
