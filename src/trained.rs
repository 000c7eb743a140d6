//! A trained run read back from its directory: the scenario it was trained under and its actor
//! with the checkpoint's weights, for evaluation and figures.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::DType;
use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;

use crate::checkpoint::{check_header, load, load_into};
use crate::envs::{EnvKind, NoiseSpec, NoisyEnv};
use crate::nets::Actor;
use crate::params::{SEED_EVAL_ENV, SEED_EVAL_NOISE, sub_seed};
use crate::rundir;
use crate::scenario::Scenario;
use crate::{Error, Result};

/// A trained policy read back from a run directory.
pub struct TrainedRun {
    pub dir: std::path::PathBuf,
    pub scenario: Scenario,
    pub actor: Box<dyn Actor>,
    pub header: HashMap<String, String>,
    _vars: VarMap,
}

/// Load `<dir>/config.yaml` and `<dir>/checkpoints/<which>.safetensors` into a fresh actor.
pub fn load_run(dir: &Path, which: &str) -> Result<TrainedRun> {
    load_run_with(dir, which, &[])
}

/// The path of a run directory's config.yaml, once `dir` is a directory holding that file.
fn run_config(dir: &Path) -> Result<PathBuf> {
    if !dir.is_dir() {
        let what = if dir.exists() {
            "is not a directory"
        } else {
            "does not exist"
        };
        return Err(Error::config(format!(
            "run directory {} {what}; pass --run <dir> of a trained run",
            dir.display()
        )));
    }
    let path = dir.join(rundir::CONFIG_FILE);
    if path.exists() && !path.is_file() {
        return Err(Error::config(format!(
            "{} is not a file (a directory?); restore the run's config.yaml or retrain",
            path.display()
        )));
    }
    if !path.is_file() {
        return Err(Error::config(format!(
            "{} has no {}; it is not an smode run directory",
            dir.display(),
            rundir::CONFIG_FILE
        )));
    }
    Ok(path)
}

/// [`load_run`] with `--set`-style overrides applied on top of the run's config.yaml, for
/// settings that change how the same weights act (e.g. `nets.smode.reset_state_every_step`).
/// An override that changes a shape fails the checkpoint load with its usual message.
pub fn load_run_with(
    dir: &Path,
    which: &str,
    overrides: &[(String, String)],
) -> Result<TrainedRun> {
    if which != "last" && which != "best" {
        return Err(Error::config(format!(
            "--checkpoint {which}: use last or best"
        )));
    }
    let scenario = Scenario::load_saved(&run_config(dir)?, overrides)?;
    let path = dir
        .join(rundir::CHECKPOINT_DIR)
        .join(format!("{which}.safetensors"));
    if path.is_dir() {
        return Err(Error::config(format!(
            "{} is a directory, not a checkpoint file",
            path.display()
        )));
    }
    if !path.is_file() {
        // A run writes progress.csv's first row at its first evaluation and its checkpoints
        // right after: with rows there, the file was removed (or the run died in between).
        let evaluated = std::fs::read_to_string(dir.join(rundir::PROGRESS_FILE))
            .is_ok_and(|t| t.lines().nth(1).is_some());
        let why = match evaluated {
            true => {
                "though progress.csv has rows (the file was removed, or the run died writing it); restore it from a copy, or retrain"
            }
            false => "the run has not reached its first evaluation yet; train it that far first",
        };
        return Err(Error::config(format!(
            "{} is missing; {why}",
            path.display()
        )));
    }
    let loaded = load(&path)?;
    let env = crate::envs::make_env(scenario.env, &scenario.env_config)?;
    let algo = scenario.algo();
    check_header(
        &path,
        &loaded.meta,
        &[
            ("env", scenario.env.to_string()),
            ("net", scenario.net.to_string()),
            ("algo", algo.to_string()),
            ("obs_dim", env.obs_dim().to_string()),
            ("act_dim", env.act_dim().to_string()),
        ],
    )?;
    let vars = VarMap::new();
    let vb = crate::params::seeded_var_builder(&vars, 0, DType::F32);
    let actor = crate::nets::build_actor(
        scenario.net,
        &scenario.nets,
        env.obs_dim(),
        env.act_dim(),
        algo.head(),
        vb.pp("actor"),
    )?;
    load_into(&path, &vars, &loaded.tensors, "actor.")?;
    Ok(TrainedRun {
        dir: dir.to_path_buf(),
        scenario,
        actor,
        header: loaded.meta,
        _vars: vars,
    })
}

impl TrainedRun {
    /// This run's task under `noise`, seeded as training's evaluations are from `seed`
    /// (`SEED_EVAL_NOISE` for the noise, `SEED_EVAL_ENV` for the initial states): the
    /// environment, the generator of initial states, and the noise seed.
    pub fn eval_env(&self, noise: NoiseSpec, seed: u64) -> Result<(NoisyEnv, ChaCha12Rng, u64)> {
        let sc = &self.scenario;
        let inner = crate::envs::make_env(sc.env, &sc.env_config)?;
        let noise_seed = sub_seed(seed, SEED_EVAL_NOISE);
        let env = sc.env_config.noisy(inner, noise, noise_seed);
        let rng = ChaCha12Rng::seed_from_u64(sub_seed(seed, SEED_EVAL_ENV));
        Ok((env, rng, noise_seed))
    }

    /// The optimal return from an initial observation, where it is known in closed form
    /// (LQR: the discrete Riccati solution over the episode).
    pub fn optimal_return(&self) -> Result<Option<impl Fn(&[f64]) -> f64 + use<>>> {
        let sc = &self.scenario;
        if sc.env != EnvKind::Lqr {
            return Ok(None);
        }
        let c = sc.env_config.lqr()?;
        Ok(Some(move |x0: &[f64]| {
            crate::riccati::optimal_return(&c, [x0[0], x0[1]], c.max_steps)
        }))
    }
}
