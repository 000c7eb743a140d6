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

/// What every training loop does at an evaluation: evaluate with the run's evaluation seeds,
/// append the `progress.csv` row, keep the last and best checkpoints; and the final outcome.
pub struct Recorder {
    log: ProgressLog,
    ckpt_dir: PathBuf,
    header: Header,
    start: Instant,
    best_tar: f64,
    final_tar: f64,
    final_fluct: f64,
}

/// Counters a loop reports with each evaluation row.
pub struct Counters {
    pub step: u64,
    pub updates: u64,
    pub episodes: u64,
    /// Return of the last finished training episode (NaN before the first).
    pub last_return: f64,
}

impl Recorder {
    pub fn new(dir: &Path, metric_names: &[&str], header: Header) -> Result<Self> {
        let ckpt_dir = dir.join(CHECKPOINT_DIR);
        std::fs::create_dir_all(&ckpt_dir).map_err(|source| Error::Write {
            path: ckpt_dir.clone(),
            source,
        })?;
        Ok(Recorder {
            log: ProgressLog::new(dir, metric_names),
            ckpt_dir,
            header,
            start: Instant::now(),
            best_tar: f64::NEG_INFINITY,
            final_tar: f64::NAN,
            final_fluct: f64::NAN,
        })
    }

    pub fn checkpoint_dir(&self) -> &Path {
        &self.ckpt_dir
    }

    pub fn last_tar(&self) -> f64 {
        self.final_tar
    }

    /// Evaluate `actor`, write the row and the checkpoints (`tensors` is every tensor of the run).
    pub fn evaluate(
        &mut self,
        sc: &Scenario,
        c: &Counters,
        metrics: &[f64],
        actor: &dyn crate::nets::Actor,
        tensors: &std::collections::HashMap<String, candle_core::Tensor>,
        eval_env: &mut NoisyEnv,
    ) -> Result<()> {
        let mut rng = StdRng::seed_from_u64(sub_seed(sc.seed, SEED_EVAL_ENV));
        eval_env.reseed_noise(sub_seed(sc.seed, SEED_EVAL_NOISE));
        let ev = evaluate(actor, eval_env, sc.eval.episodes, &mut rng)?;
        if !ev.tar.is_finite() {
            return Err(Error::Diverged(format!(
                "the evaluation return became {} at step {}; the last good checkpoint is in {}",
                ev.tar,
                c.step,
                self.ckpt_dir.display()
            )));
        }
        let mut row = vec![
            c.step.to_string(),
            format!("{:.3}", self.start.elapsed().as_secs_f64()),
            c.updates.to_string(),
            c.episodes.to_string(),
            fmt(c.last_return),
        ];
        row.extend(metrics.iter().map(|v| fmt(*v)));
        row.extend([
            fmt(ev.tar),
            fmt(ev.tar_std),
            fmt(ev.fluct),
            fmt(ev.fluct_std),
        ]);
        self.header.step = c.step;
        checkpoint::save(
            &self.ckpt_dir.join("last.safetensors"),
            &self.header,
            tensors,
        )?;
        if ev.tar > self.best_tar {
            self.best_tar = ev.tar;
            checkpoint::save(
                &self.ckpt_dir.join("best.safetensors"),
                &self.header,
                tensors,
            )?;
        }
        self.log.push(&row)?;
        self.final_tar = ev.tar;
        self.final_fluct = ev.fluct;
        Ok(())
    }

    pub fn outcome(&self, steps: u64) -> TrainOutcome {
        TrainOutcome {
            steps,
            final_tar: self.final_tar,
            final_fluct: self.final_fluct,
            best_tar: self.best_tar,
            wall_s: self.start.elapsed().as_secs_f64(),
        }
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

    let header = Header {
        env: sc.env.clone(),
        net: sc.net.clone(),
        algo: "infadp".into(),
        obs_dim,
        act_dim,
        step: 0,
    };
    let mut rec = Recorder::new(dir, infadp::METRICS, header)?;
    let mut progress = Progress::new(sc.steps, "train", quiet);
    let mut obs = env.reset(&mut env_rng);
    let mut policy_state: Option<candle_core::Tensor> = None;
    let (mut ep_ret, mut last_ret, mut episodes, mut updates) = (0.0, f64::NAN, 0u64, 0u64);
    let mut last_metrics = [f64::NAN; 3];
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
                            rec.checkpoint_dir().display()
                        )));
                    }
                    last_metrics[i] = *v;
                }
            }
        }

        if t % interval == 0 || t == sc.steps {
            let counters = Counters {
                step: t,
                updates,
                episodes,
                last_return: last_ret,
            };
            let tensors = agent.tensors()?;
            rec.evaluate(
                sc,
                &counters,
                &last_metrics,
                agent.actor.as_ref(),
                &tensors,
                &mut eval_env,
            )?;
        }
        if t % 200 == 0 || t == sc.steps {
            progress.set(
                t,
                &format!(
                    "return {} eval {}",
                    fmt_short(last_ret),
                    fmt_short(rec.last_tar())
                ),
            );
        }
    }
    progress.finish(&format!("eval TAR {}", fmt_short(rec.last_tar())));
    Ok(rec.outcome(sc.steps))
}

pub fn fmt_short(x: f64) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.2}")
    }
}
