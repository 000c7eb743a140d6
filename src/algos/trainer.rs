//! The loop every algorithm shares: collect environment steps with exploration, store them,
//! update every `env_steps_per_update` steps after warm-up, evaluate every `eval.interval` steps
//! (with the run's observation noise), log `progress.csv`, keep the last and best checkpoints.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

use super::infadp::{self, Infadp};
use super::replay::Replay;
use crate::checkpoint::{self, Header};
use crate::envs::NoisyEnv;
use crate::metrics::{Policy, evaluate};
use crate::params::sub_seed;
use crate::progress::Progress;
use crate::rundir::{CHECKPOINT_DIR, PROGRESS_FILE, write_atomic};
use crate::scenario::Scenario;
use crate::{Error, Result};

/// Seed purposes, so each random stream is independent of the others.
pub const SEED_WEIGHTS: u64 = 1;
pub const SEED_ENV: u64 = 2;
pub const SEED_TRAIN_NOISE: u64 = 3;
pub const SEED_EXPLORE: u64 = 4;
pub const SEED_REPLAY: u64 = 5;
pub const SEED_EVAL_ENV: u64 = 6;
pub const SEED_EVAL_NOISE: u64 = 7;

pub struct TrainOutcome {
    pub steps: u64,
    pub final_tar: f64,
    pub final_fluct: f64,
    pub best_tar: f64,
    pub wall_s: f64,
}

pub struct ProgressLog {
    path: PathBuf,
    rows: Vec<String>,
}

impl ProgressLog {
    fn new(dir: &Path, metric_names: &[&str]) -> Self {
        let mut header = vec!["step", "wall_s", "updates", "episodes", "train_return"];
        header.extend_from_slice(metric_names);
        header.extend_from_slice(&[
            "eval_tar",
            "eval_tar_std",
            "eval_fluctuation",
            "eval_fluctuation_std",
        ]);
        ProgressLog {
            path: dir.join(PROGRESS_FILE),
            rows: vec![header.join(",")],
        }
    }
    fn push(&mut self, fields: &[String]) -> Result<()> {
        self.rows.push(fields.join(","));
        let mut text = self.rows.join("\n");
        text.push('\n');
        write_atomic(&self.path, text.as_bytes())
    }
}

fn fmt(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        format!("{x}")
    }
}

/// Train with the scenario's algorithm. `dir` is the run directory (config already written).
pub fn train(sc: &Scenario, dir: &Path, quiet: bool) -> Result<TrainOutcome> {
    match super::canonical_algo(sc.algo_name())? {
        "infadp" => train_infadp(sc, dir, quiet),
        algo @ ("dsac" | "sac" | "td3") => super::offpolicy::train_offpolicy(sc, algo, dir, quiet),
        other => Err(Error::config(format!("algorithm {other} has no trainer"))),
    }
}

/// Train with INFADP on a model-based task. `dir` is the run directory.
pub fn train_infadp(sc: &Scenario, dir: &Path, quiet: bool) -> Result<TrainOutcome> {
    let cfg = &sc.infadp;
    let env = crate::envs::make_env(&sc.env, &sc.env_config)?;
    let (obs_dim, act_dim, state_dim) = (env.obs_dim(), env.act_dim(), env.state_dim());
    let model = crate::envs::make_model(&sc.env, &sc.env_config)?.ok_or_else(|| {
        Error::config(format!(
            "infadp needs a differentiable model; {} has none (use another --algo)",
            sc.env
        ))
    })?;
    let mut env = NoisyEnv::new(env, sc.noise.clone(), sub_seed(sc.seed, SEED_TRAIN_NOISE));
    let mut eval_env = NoisyEnv::new(
        crate::envs::make_env(&sc.env, &sc.env_config)?,
        sc.noise.clone(),
        0,
    );
    let mut agent = Infadp::new(
        cfg,
        &sc.net,
        &sc.nets,
        obs_dim,
        act_dim,
        model,
        sub_seed(sc.seed, SEED_WEIGHTS),
    )?;
    let mut replay = Replay::new(cfg.buffer_size, obs_dim, act_dim, state_dim);
    let mut env_rng = StdRng::seed_from_u64(sub_seed(sc.seed, SEED_ENV));
    let mut explore_rng = StdRng::seed_from_u64(sub_seed(sc.seed, SEED_EXPLORE));
    let mut replay_rng = StdRng::seed_from_u64(sub_seed(sc.seed, SEED_REPLAY));
    let explore = Normal::new(0.0, cfg.explore_std.max(1e-300)).expect("std validated");

    let ckpt_dir = dir.join(CHECKPOINT_DIR);
    std::fs::create_dir_all(&ckpt_dir).map_err(|source| Error::Write {
        path: ckpt_dir.clone(),
        source,
    })?;
    let mut log = ProgressLog::new(dir, infadp::METRICS);
    let mut progress = Progress::new(sc.steps, "train", quiet);
    let start = Instant::now();

    let mut header = Header {
        env: sc.env.clone(),
        net: sc.net.clone(),
        algo: "infadp".into(),
        obs_dim,
        act_dim,
        step: 0,
    };
    let mut obs = env.reset(&mut env_rng);
    let mut policy_state: Option<candle_core::Tensor> = None;
    let (mut ep_ret, mut last_ret, mut episodes, mut updates) = (0.0, f64::NAN, 0u64, 0u64);
    let mut last_metrics = [f64::NAN; 3];
    let (mut best_tar, mut final_tar, mut final_fluct) = (f64::NEG_INFINITY, f64::NAN, f64::NAN);
    let interval = if sc.eval.interval == 0 {
        sc.steps
    } else {
        sc.eval.interval
    };

    for t in 1..=sc.steps {
        // Act: the current deterministic policy plus Gaussian noise, carrying the recurrent state.
        let true_state = env.inner.true_state();
        let mut action = {
            let mut p = Policy::new(agent.actor.as_ref());
            if let Some(s) = policy_state.take() {
                p.set_state(s);
            }
            let a = p.act(&obs)?;
            policy_state = p.take_state();
            a
        };
        if cfg.explore_std > 0.0 {
            action
                .iter_mut()
                .for_each(|a| *a = (*a + explore.sample(&mut explore_rng)).clamp(-1.0, 1.0));
        }
        let step = env.step(&action)?;
        ep_ret += step.reward;
        replay.push(
            &obs,
            &true_state,
            &action,
            step.reward,
            &step.obs,
            step.terminated,
        );
        obs = step.obs;
        if step.terminated || step.truncated {
            last_ret = ep_ret;
            ep_ret = 0.0;
            episodes += 1;
            obs = env.reset(&mut env_rng);
            policy_state = None;
        }

        if t > cfg.warmup_steps && t % cfg.env_steps_per_update == 0 {
            let batch = replay.sample(cfg.batch_size, &mut replay_rng)?;
            agent.set_progress(t as f64 / sc.steps as f64);
            let m = agent.update(&batch)?;
            updates += 1;
            for (i, v) in m.iter().enumerate() {
                if !v.is_nan() {
                    if !v.is_finite() {
                        return Err(Error::Diverged(format!(
                            "{} became {v} at step {t}; the last good checkpoint is in {}",
                            infadp::METRICS[i],
                            ckpt_dir.display()
                        )));
                    }
                    last_metrics[i] = *v;
                }
            }
        }

        if t % interval == 0 || t == sc.steps {
            let mut rng = StdRng::seed_from_u64(sub_seed(sc.seed, SEED_EVAL_ENV));
            eval_env.reseed_noise(sub_seed(sc.seed, SEED_EVAL_NOISE));
            let ev = evaluate(
                agent.actor.as_ref(),
                &mut eval_env,
                sc.eval.episodes,
                &mut rng,
            )?;
            let mut row = vec![
                t.to_string(),
                format!("{:.3}", start.elapsed().as_secs_f64()),
                updates.to_string(),
                episodes.to_string(),
                fmt(last_ret),
            ];
            row.extend(last_metrics.iter().map(|v| fmt(*v)));
            row.extend([
                fmt(ev.tar),
                fmt(ev.tar_std),
                fmt(ev.fluct),
                fmt(ev.fluct_std),
            ]);
            header.step = t;
            let tensors = agent.tensors()?;
            checkpoint::save(&ckpt_dir.join("last.safetensors"), &header, &tensors)?;
            if ev.tar > best_tar {
                best_tar = ev.tar;
                checkpoint::save(&ckpt_dir.join("best.safetensors"), &header, &tensors)?;
            }
            log.push(&row)?;
            final_tar = ev.tar;
            final_fluct = ev.fluct;
        }
        if t % 200 == 0 || t == sc.steps {
            progress.set(
                t,
                &format!(
                    "return {} eval {}",
                    fmt_short(last_ret),
                    fmt_short(final_tar)
                ),
            );
        }
    }
    progress.finish(&format!("eval TAR {}", fmt_short(final_tar)));
    Ok(TrainOutcome {
        steps: sc.steps,
        final_tar,
        final_fluct,
        best_tar,
        wall_s: start.elapsed().as_secs_f64(),
    })
}

fn fmt_short(x: f64) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.2}")
    }
}
