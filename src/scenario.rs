//! The scenario: one YAML file holds everything a run needs (env, net, algorithm, all
//! hyperparameters, noise, seed, step budget). CLI flags and `--set key.path=value` override it.
//! Unknown keys are errors, so a typo never silently falls back to a default.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_yaml_ng::Value;

use crate::algos::AlgoKind;
use crate::algos::caps::CapsConfig;
use crate::algos::dsac::DsacConfig;
use crate::algos::infadp::InfadpConfig;
use crate::algos::sac::SacConfig;
use crate::algos::settings::LoopConfig;
use crate::algos::td3::Td3Config;
use crate::envs::mujoco::Task;
use crate::envs::vehicle::RefPath;
use crate::envs::{EnvKind, NoiseSpec};
use crate::kind::Kind;
use crate::nets::{NetKind, NetsConfig};
use crate::{Error, Result};

pub use crate::envs::EnvConfig;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub env: EnvKind,
    pub net: NetKind,
    /// Unset (written as ''): the task's default algorithm ([`AlgoKind::default_for`]).
    #[serde(with = "algo_or_default")]
    pub algo: Option<AlgoKind>,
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
    /// CAPS' temporal and spatial smoothness terms on the actor loss, for every algorithm
    /// (off by default; written to config.yaml only when set).
    #[serde(skip_serializing_if = "CapsConfig::is_default")]
    pub caps: CapsConfig,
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
            env: EnvKind::Lqr,
            net: NetKind::Mlp,
            algo: None,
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
            caps: CapsConfig::default(),
            eval: EvalConfig::default(),
            preset: Preset::Default,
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
    /// policy that zero-state updates train), in progress.csv's `*_stateless` columns. The carried-state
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
        let mut value = match EnvKind::parse(&env).ok().and_then(builtin) {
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
            let inner = plain_type_error(&e.into_inner().to_string());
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
    ///
    /// A saved file is complete: a key missing from it would silently take the task's default,
    /// so one cut short (or not written by `smode train`) is refused (`check_saved_complete`).
    pub fn load_saved(path: &Path, overrides: &[(String, String)]) -> Result<Scenario> {
        // smode wrote this file: damage to it is fixed by restoring it, not by editing.
        let saved = read_yaml(path).map_err(|e| match e {
            Error::Config(msg) => {
                Error::config(format!("{msg}; restore the run's config.yaml or retrain"))
            }
            e => e,
        })?;
        check_saved_complete(&saved).map_err(|key| {
            Error::config(format!(
                "{} lacks `{key}`: it is cut short or was not written by smode train; restore the run's config.yaml or retrain",
                path.display()
            ))
        })?;
        let has_preset = saved.get("preset").is_some();
        if has_preset || overrides.iter().any(|(k, _)| k == "preset") {
            return Scenario::load(Some(path), overrides);
        }
        let mut all = vec![("preset".to_string(), "literal".to_string())];
        all.extend(overrides.iter().cloned());
        Scenario::load(Some(path), &all)
    }

    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.algo().needs_model() && !self.env.has_model() {
            return Err(format!(
                "{} needs a differentiable model of the task and {} has none; use --algo dsac, sac or td3",
                self.algo(),
                self.env
            ));
        }
        // A setting the task does not read would be silently ignored: say so instead.
        self.env_config.check_used_by(self.env)?;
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
        if self.algo() == AlgoKind::Infadp {
            crate::algos::infadp::check_loop_noise(
                self.infadp.loop_noise_penalty,
                self.infadp.loop_motion_penalty,
                self.noise.level,
                self.env_config.obs_filter.is_some(),
            )?;
        }
        self.caps.validate()?;
        self.dsac.validate()?;
        self.sac.validate()?;
        self.td3.validate()?;
        Ok(())
    }

    /// The algorithm this run uses (the task's default when unset).
    pub fn algo(&self) -> AlgoKind {
        self.algo.unwrap_or_else(|| AlgoKind::default_for(self.env))
    }

    /// The training loop's settings of the run's algorithm.
    pub fn loop_config(&self) -> LoopConfig {
        match self.algo() {
            AlgoKind::Infadp => self.infadp.loop_config(),
            AlgoKind::Dsac => self.dsac.loop_,
            AlgoKind::Sac => self.sac.loop_,
            AlgoKind::Td3 => self.td3.loop_,
        }
    }

    /// The first setting (as a dotted key) in which two scenarios differ, other than `steps`
    /// (`train --resume` may change only the budget), as (key, this value, the other's).
    pub fn first_difference(&self, other: &Scenario) -> Option<(String, String, String)> {
        let (a, b) = (self, other);
        fn flatten(prefix: &str, v: &serde_yaml_ng::Value, out: &mut Vec<(String, String)>) {
            match v {
                serde_yaml_ng::Value::Mapping(m) => {
                    for (k, v) in m {
                        let k = k.as_str().unwrap_or_default();
                        let key = if prefix.is_empty() {
                            k.to_string()
                        } else {
                            format!("{prefix}.{k}")
                        };
                        flatten(&key, v, out);
                    }
                }
                other => out.push((
                    prefix.to_string(),
                    serde_yaml_ng::to_string(other)
                        .unwrap_or_default()
                        .trim()
                        .to_string(),
                )),
            }
        }
        let parse = |s: &Scenario| {
            let mut out = Vec::new();
            let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&s.to_yaml()).unwrap_or_default();
            flatten("", &v, &mut out);
            out
        };
        let (fa, fb) = (parse(a), parse(b));
        for ((ka, va), (kb, vb)) in fa.iter().zip(&fb) {
            if ka != kb {
                return Some((ka.clone(), va.clone(), format!("(missing; {kb} = {vb})")));
            }
            if ka != "steps" && va != vb {
                return Some((ka.clone(), va.clone(), vb.clone()));
            }
        }
        None
    }

    pub fn to_yaml(&self) -> String {
        serde_yaml_ng::to_string(self).expect("a Scenario always serialises")
    }
}

/// Set `a.b.c` in a YAML mapping to a scalar parsed as YAML (so `0.1`, `true`, `[64, 64]` work).
pub fn set_path(root: &mut Value, key: &str, raw: &str) -> Result<()> {
    // YAML reads an empty value as null, which would reset a whole section to the code's
    // defaults (`--set infadp=`): almost always a typo, so it takes an explicit `null`.
    if raw.trim().is_empty() {
        return Err(Error::config(format!(
            "--set {key}= has no value; give one after '=' (e.g. --set {key}=0.1), or `null` to clear it"
        )));
    }
    // YAML spells them .nan and .inf; read the plain spellings as numbers too, so the setting's
    // own range check names the problem instead of a type error.
    let raw = match raw.trim().to_ascii_lowercase().as_str() {
        "nan" => ".nan",
        "inf" | "+inf" => ".inf",
        "-inf" => "-.inf",
        _ => raw,
    };
    let parsed: Value = serde_yaml_ng::from_str(raw).map_err(|e| {
        // YAML reads integers beyond 64 bits as 128-bit ones, which no setting holds.
        let e = e.to_string();
        if e.contains(" as u128") || e.contains(" as i128") {
            Error::config(format!(
                "--set {key}={raw}: the number is beyond what any setting holds; give a smaller value"
            ))
        } else {
            Error::config(format!("--set {key}={raw}: value is not valid YAML: {e}"))
        }
    })?;
    let mut cur = root;
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(Error::config(format!(
            "--set {key}: empty key segment; give KEY=VALUE with a dotted key, e.g. infadp.actor_lr=3e-4"
        )));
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

/// serde's type errors in the words of a scenario file: `null` for its "unit value", "a
/// section" for a struct's Rust name, "a number" for `f64`.
fn plain_type_error(msg: &str) -> String {
    let mut out = msg.replace("unit value", "null");
    if let Some(i) = out.find("expected struct ") {
        let end = out[i + 16..]
            .find(|c: char| !c.is_alphanumeric() && c != '_')
            .map_or(out.len(), |j| i + 16 + j);
        out.replace_range(i..end, "expected a section of key: value pairs");
    }
    for (rust, plain) in [
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected usize", "expected a whole number ≥ 0"),
        ("expected u32", "expected a whole number ≥ 0"),
    ] {
        out = out.replace(rust, plain);
    }
    out
}

/// `noise.level` is a number or the name of one of the task's default levels (`level1`,
/// `level2`: `envs::noise_levels`). Names are resolved here, once every layer is merged and the
/// task is final: the number replaces the name, and the name is recorded in `noise.level_name`,
/// so a run's config.yaml holds both and loads back to the same number. A number keeps a
/// recorded name only while it still equals that level of this task: a later `--noise 0.3`, or
/// the config reused for another task, does not leave a stale name behind.
fn resolve_noise_level(value: &mut Value) -> std::result::Result<(), String> {
    let env = match value.get("env") {
        // An unknown name: validation reports it, with the valid ones.
        Some(Value::String(e)) => match EnvKind::parse(e) {
            Ok(k) => k,
            Err(_) => return Ok(()),
        },
        Some(_) => return Ok(()), // serde reports the wrong type
        None => EnvKind::Lqr,
    };
    let Some(noise) = value.get_mut("noise").and_then(Value::as_mapping_mut) else {
        return Ok(());
    };
    let mut spec = NoiseSpec::default();
    match noise.get("level") {
        Some(Value::String(s)) => spec.set_level(s, env)?,
        level @ (Some(Value::Number(_)) | None) => {
            let n = level
                .and_then(Value::as_f64)
                .unwrap_or(NoiseSpec::default().level);
            let Some(name) = noise.get("level_name").and_then(Value::as_str) else {
                return Ok(());
            };
            spec.set_level(name, env).map_err(|_| {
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
            spec.set_level(&text.trim().replace('\n', " "), env)?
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
pub fn builtin(env: EnvKind) -> Option<(&'static str, &'static str)> {
    macro_rules! file {
        ($name:literal) => {
            Some((
                concat!("scenarios/", $name),
                include_str!(concat!("../scenarios/", $name)),
            ))
        };
    }
    match env {
        EnvKind::Lqr => file!("lqr-infadp.yaml"),
        EnvKind::Vehicle(RefPath::DoubleLaneChange) => file!("vehicle-dlc-infadp.yaml"),
        EnvKind::Vehicle(RefPath::Sine) => file!("vehicle-sine-infadp.yaml"),
        EnvKind::Mujoco(task) => match task {
            Task::Walker2d => file!("walker2d-dsac.yaml"),
            // The other MuJoCo tasks of the paper (App. E, Table 11): Table 10's DSAC-T
            // settings with each task's λ1, λ2 and SmODE neurons.
            Task::Humanoid => file!("humanoid-dsac.yaml"),
            Task::Pusher => file!("pusher-dsac.yaml"),
            Task::Hopper => file!("hopper-dsac.yaml"),
            Task::Reacher => file!("reacher-dsac.yaml"),
            Task::Ant => file!("ant-dsac.yaml"),
            Task::InvertedDoublePendulum => file!("inverted-double-pendulum-dsac.yaml"),
            Task::HalfCheetah | Task::InvertedPendulum | Task::Swimmer => None,
        },
    }
}

/// The sections every `config.yaml` smode has written contains, in the order written (every
/// committed run's under docs/results, the oldest included), and the keys of the last one,
/// `eval`, that every one has, so that a file cut at a line before `eval.episodes` lacks one.
const SAVED_SECTIONS: [&str; 14] = [
    "env",
    "net",
    "algo",
    "seed",
    "steps",
    "num_envs",
    "noise",
    "env_config",
    "nets",
    "infadp",
    "dsac",
    "sac",
    "td3",
    "eval",
];
const SAVED_EVAL_KEYS: [&str; 2] = ["interval", "episodes"];

/// The first key a saved run's settings lack, as a dotted path. `eval.stateless` and `preset`,
/// written last, came later than the rest, and no other key tells a file written before them
/// from one cut just before them, so such a cut is read as an older run's (which is how those
/// runs trained: the literal preset).
fn check_saved_complete(v: &Value) -> std::result::Result<(), String> {
    if let Some(k) = SAVED_SECTIONS.iter().find(|k| v.get(**k).is_none()) {
        return Err(k.to_string());
    }
    let eval = v.get("eval").expect("checked above");
    match SAVED_EVAL_KEYS.iter().find(|k| eval.get(**k).is_none()) {
        Some(k) => Err(format!("eval.{k}")),
        None => Ok(()),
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
            "{}: a scenario must be a YAML mapping of keys to values (lines such as `env: lqr`)",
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

/// `algo: ''` (or absent) is the task's default algorithm, as in configs written before the
/// field was typed.
mod algo_or_default {
    use serde::{Deserialize, Deserializer, Serializer};

    use crate::algos::AlgoKind;
    use crate::kind::Kind;

    pub fn serialize<S: Serializer>(v: &Option<AlgoKind>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(v.map(|a| a.name()).unwrap_or(""))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<AlgoKind>, D::Error> {
        let s = String::deserialize(d)?;
        if s.trim().is_empty() {
            return Ok(None);
        }
        AlgoKind::parse(&s)
            .map(Some)
            .map_err(serde::de::Error::custom)
    }
}
