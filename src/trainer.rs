//! The loop every algorithm shares: collect environment steps with exploration, store them,
//! update every `env_steps_per_update` steps after warm-up, evaluate every `eval.interval` steps
//! (with the run's observation noise), log `progress.csv`, keep the last and best checkpoints.
//! The same loop trains every algorithm (INFADP, DSAC-T, SAC, TD3): what differs is the agent's
//! [`OffPolicyAgent`](super::offpolicy::OffPolicyAgent) implementation.
//!
//! Resume: `last.safetensors` holds, beside every tensor of the agent (weights, optimiser
//! moments), the loop's exact state as JSON in its metadata (key `resume`): step and update
//! counters, every random generator's position, every environment's simulator snapshot,
//! observation and running return, the best TAR so far. It is written after each evaluation
//! and when SIGINT/SIGTERM stops the run. With `--save-buffer` the replay buffer goes to
//! `checkpoints/replay-<step>.safetensors` first, so the pair is consistent whenever
//! `last.safetensors` names it. A resumed run is then bit-identical to an uninterrupted one.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use candle_core::Tensor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use serde_json::{Value, json};

use crate::algos::collect::Envs;
use crate::algos::AlgoKind;
use crate::algos::dsac::Dsac;
use crate::algos::infadp::Infadp;
use crate::algos::metrics::Metrics;
use crate::algos::offpolicy::{OffPolicyAgent, explore_action};
use crate::algos::sac::Sac;
use crate::algos::td3::Td3;
use crate::algos::offpolicy::burn_in;
use crate::algos::replay::{Record, Replay, ReplayMeta};
use crate::algos::saved::finite;
use crate::algos::settings::{ActorState, LoopConfig};
use crate::checkpoint::{self, Header};
use crate::envs::NoisyEnv;
use crate::metrics::{evaluate, evaluate_with};
use crate::params::{
    SEED_EVAL_ENV, SEED_EVAL_NOISE, SEED_EXPLORE, SEED_REPLAY, SEED_UPDATE_NOISE, SEED_WEIGHTS,
    rng_from_json, rng_to_json, sub_seed,
};
use crate::progress::Progress;
use crate::rundir::{CHECKPOINT_DIR, PROGRESS_FILE, write_atomic};
use crate::scenario::Scenario;
use crate::{Error, Result};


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
    /// The rows carry the four `*_stateless` evaluation columns.
    stateless: bool,
}

/// progress.csv's extra columns for nets with an ODE state ([`crate::scenario::EvalConfig`]).
pub const STATELESS_COLUMNS: [&str; 4] = [
    "eval_tar_stateless",
    "eval_tar_stateless_std",
    "eval_fluctuation_stateless",
    "eval_fluctuation_stateless_std",
];

impl ProgressLog {
    fn header(metric_names: &[&str], stateless: bool) -> String {
        let mut header = vec![
            "step",
            "wall_s",
            "updates",
            "episodes",
            "physics_faults",
            "train_return",
        ];
        header.extend_from_slice(metric_names);
        header.extend_from_slice(&[
            "eval_tar",
            "eval_tar_std",
            "eval_fluctuation",
            "eval_fluctuation_std",
        ]);
        if stateless {
            header.extend_from_slice(&STATELESS_COLUMNS);
        }
        header.join(",")
    }

    fn new(dir: &Path, metric_names: &[&str], stateless: bool) -> Self {
        ProgressLog {
            path: dir.join(PROGRESS_FILE),
            rows: vec![Self::header(metric_names, stateless)],
            stateless,
        }
    }

    /// The rows of an interrupted run up to `step`; later rows (evaluated after the checkpoint
    /// the run resumes from) are dropped, so no step appears twice. A file written with or
    /// without the stateless columns keeps its own layout (runs from before they existed resume).
    fn resume(dir: &Path, metric_names: &[&str], step: u64, stateless: bool) -> Result<Self> {
        let path = dir.join(PROGRESS_FILE);
        let mut stateless = stateless;
        let mut header = Self::header(metric_names, stateless);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(source) => return Err(Error::Read { path, source }),
        };
        let mut lines = text.lines();
        if let Some(first) = lines.next()
            && first != header
        {
            let other = Self::header(metric_names, !stateless);
            if first == other {
                (header, stateless) = (other, !stateless);
            } else {
                return Err(Error::config(format!(
                    "{} has another header than this run writes; it belongs to another algorithm",
                    path.display()
                )));
            }
        }
        let mut rows = vec![header];
        for line in lines {
            let s: Option<u64> = line.split(',').next().and_then(|v| v.parse().ok());
            match s {
                Some(s) if s <= step => rows.push(line.to_string()),
                Some(_) => {}
                None => {
                    return Err(Error::config(format!(
                        "{} has a malformed row '{line}'",
                        path.display()
                    )));
                }
            }
        }
        Ok(ProgressLog {
            path,
            rows,
            stateless,
        })
    }
    fn push(&mut self, fields: &[String]) -> Result<()> {
        self.rows.push(fields.join(","));
        let mut text = self.rows.join("\n");
        text.push('\n');
        write_atomic(&self.path, text.as_bytes())?;
        self.plot()
    }

    /// `progress.png` beside the CSV, redrawn at every evaluation ([`crate::curves`]).
    fn plot(&self) -> Result<()> {
        let text = self.rows.join("\n");
        let origin = self.path.display().to_string();
        let curves = crate::curves::run_curves("eval", &text, &origin, false)?;
        crate::curves::draw(&curves, &self.path.with_file_name("progress.png"))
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
    /// Training steps that ended in a physics fault so far.
    pub faults: u64,
    /// Return of the last finished training episode (NaN before the first).
    pub last_return: f64,
}

impl Recorder {
    /// `stateless`: also evaluate with the recurrent state zeroed every step (nets with a state).
    pub fn new(dir: &Path, metric_names: &[&str], header: Header, stateless: bool) -> Result<Self> {
        let ckpt_dir = dir.join(CHECKPOINT_DIR);
        std::fs::create_dir_all(&ckpt_dir).map_err(|source| Error::Write {
            path: ckpt_dir.clone(),
            source,
        })?;
        Ok(Recorder {
            log: ProgressLog::new(dir, metric_names, stateless),
            ckpt_dir,
            header,
            start: Instant::now(),
            best_tar: f64::NEG_INFINITY,
            final_tar: f64::NAN,
            final_fluct: f64::NAN,
        })
    }

    /// Continue an interrupted run: its rows up to `step`, its best TAR and its clock.
    pub fn resume(
        dir: &Path,
        metric_names: &[&str],
        header: Header,
        stateless: bool,
        step: u64,
        best_tar: f64,
        wall_s: f64,
    ) -> Result<Self> {
        let mut rec = Recorder::new(dir, metric_names, header, stateless)?;
        rec.log = ProgressLog::resume(dir, metric_names, step, stateless)?;
        rec.best_tar = best_tar;
        rec.start = Instant::now()
            .checked_sub(Duration::from_secs_f64(wall_s.max(0.0)))
            .unwrap_or_else(Instant::now);
        Ok(rec)
    }

    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    pub fn best_tar(&self) -> f64 {
        self.best_tar
    }

    /// Write `last.safetensors` at `step` with the loop's resume state in its metadata.
    pub fn save_last(
        &mut self,
        step: u64,
        tensors: &HashMap<String, Tensor>,
        resume: &Value,
    ) -> Result<PathBuf> {
        self.header.step = step;
        let path = self.ckpt_dir.join("last.safetensors");
        let meta = HashMap::from([("resume".to_string(), resume.to_string())]);
        checkpoint::save_with_meta(&path, &self.header, tensors, &meta)?;
        Ok(path)
    }

    pub fn checkpoint_dir(&self) -> &Path {
        &self.ckpt_dir
    }

    pub fn last_tar(&self) -> f64 {
        self.final_tar
    }

    /// Evaluate `actor`, write the row and, on a new best TAR, `best.safetensors` (`tensors` is
    /// every tensor of the run). `last.safetensors` is the loop's, see [`Recorder::save_last`].
    pub fn evaluate(
        &mut self,
        sc: &Scenario,
        c: &Counters,
        metrics: &Metrics,
        actor: &dyn crate::nets::Actor,
        tensors: &std::collections::HashMap<String, candle_core::Tensor>,
        eval_env: &mut NoisyEnv,
    ) -> Result<()> {
        let mut rng = ChaCha12Rng::seed_from_u64(sub_seed(sc.seed, SEED_EVAL_ENV));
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
            c.faults.to_string(),
            fmt(c.last_return),
        ];
        row.extend(metrics.iter().map(|(_, v)| fmt(v)));
        row.extend([
            fmt(ev.tar),
            fmt(ev.tar_std),
            fmt(ev.fluct),
            fmt(ev.fluct_std),
        ]);
        if self.log.stateless {
            // The same episodes (seeds), so the two columns differ only by the state protocol.
            let mut rng = ChaCha12Rng::seed_from_u64(sub_seed(sc.seed, SEED_EVAL_ENV));
            eval_env.reseed_noise(sub_seed(sc.seed, SEED_EVAL_NOISE));
            let st = evaluate_with(actor, eval_env, sc.eval.episodes, &mut rng, false)?;
            row.extend([
                fmt(st.tar),
                fmt(st.tar_std),
                fmt(st.fluct),
                fmt(st.fluct_std),
            ]);
        }
        // The row first: a crash before the checkpoints are written resumes from the previous
        // checkpoint, which drops this row and evaluates again; never the other way round.
        self.log.push(&row)?;
        self.header.step = c.step;
        if ev.tar > self.best_tar {
            self.best_tar = ev.tar;
            checkpoint::save(
                &self.ckpt_dir.join("best.safetensors"),
                &self.header,
                tensors,
            )?;
        }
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

/// How a training run is driven (everything that is not the scenario).
#[derive(Default, Clone)]
pub struct TrainOptions {
    pub quiet: bool,
    /// Continue the run in `dir` from its `last.safetensors`.
    pub resume: bool,
    /// Also save the replay buffer with each checkpoint (and so resume bit for bit).
    pub save_buffer: bool,
    /// Set by a signal handler: finish the current step, checkpoint, return
    /// [`Error::Interrupted`].
    pub stop: Option<Arc<AtomicBool>>,
}

/// Train with the scenario's algorithm. `dir` is the run directory (config already written).
pub fn train(sc: &Scenario, dir: &Path, quiet: bool) -> Result<TrainOutcome> {
    train_with(
        sc,
        dir,
        &TrainOptions {
            quiet,
            ..TrainOptions::default()
        },
    )
}

/// The loop state read back from `last.safetensors` of an interrupted run.
struct ResumePoint {
    tensors: HashMap<String, Tensor>,
    state: Value,
    step: u64,
}

fn read_resume_point(dir: &Path, header: &Header) -> Result<ResumePoint> {
    let path = dir.join(CHECKPOINT_DIR).join("last.safetensors");
    if !path.is_file() {
        return Err(Error::config(format!(
            "{} is missing: the run stopped before its first checkpoint; start it again without --resume",
            path.display()
        )));
    }
    let loaded = checkpoint::load(&path)?;
    checkpoint::check_header(
        &path,
        &loaded.meta,
        &[
            ("env", header.env.clone()),
            ("net", header.net.clone()),
            ("algo", header.algo.clone()),
            ("obs_dim", header.obs_dim.to_string()),
            ("act_dim", header.act_dim.to_string()),
        ],
    )?;
    let text = loaded.meta.get("resume").ok_or_else(|| Error::Checkpoint {
        path: path.clone(),
        msg: "holds no resume state (written by an smode without resume); it can be evaluated but not continued".into(),
    })?;
    let state: Value = serde_json::from_str(text).map_err(|e| Error::Checkpoint {
        path: path.clone(),
        msg: format!("resume state is not valid JSON: {e}"),
    })?;
    let step = state["step"].as_u64().ok_or_else(|| Error::Checkpoint {
        path: path.clone(),
        msg: "resume state lacks its step".into(),
    })?;
    Ok(ResumePoint {
        tensors: loaded.tensors,
        state,
        step,
    })
}

fn replay_file(step: u64) -> String {
    format!("replay-{step}.safetensors")
}

/// Build the scenario's agent for a task of these sizes, with its loop settings.
pub fn make_agent(
    sc: &Scenario,
    obs_dim: usize,
    act_dim: usize,
) -> Result<(Box<dyn OffPolicyAgent>, LoopConfig)> {
    let seed = sub_seed(sc.seed, SEED_WEIGHTS);
    let noise_seed = sub_seed(sc.seed, SEED_UPDATE_NOISE);
    Ok(match sc.algo() {
        AlgoKind::Infadp => {
            let model = crate::envs::make_model(sc.env, &sc.env_config)?.ok_or_else(|| {
                Error::config(format!(
                    "infadp needs a differentiable model; {} has none (use another --algo)",
                    sc.env
                ))
            })?;
            let a = Infadp::new(
                &sc.infadp, sc.net, &sc.nets, obs_dim, act_dim, model, &sc.noise, seed, noise_seed,
            )?;
            (Box::new(a), sc.infadp.loop_config())
        }
        AlgoKind::Dsac => {
            let a = Dsac::new(&sc.dsac, sc.net, &sc.nets, obs_dim, act_dim, seed, noise_seed)?;
            (Box::new(a), sc.dsac.loop_)
        }
        AlgoKind::Sac => {
            let a = Sac::new(&sc.sac, sc.net, &sc.nets, obs_dim, act_dim, seed, noise_seed)?;
            (Box::new(a), sc.sac.loop_)
        }
        AlgoKind::Td3 => {
            let a = Td3::new(&sc.td3, sc.net, &sc.nets, obs_dim, act_dim, seed, noise_seed)?;
            (Box::new(a), sc.td3.loop_)
        }
    })
}


/// Train with the scenario's algorithm, as `opts` says.
pub fn train_with(sc: &Scenario, dir: &Path, opts: &TrainOptions) -> Result<TrainOutcome> {
    let mut envs = Envs::new(sc.env, &sc.env_config, &sc.noise, sc.seed, sc.num_envs)?;
    let (obs_dim, act_dim) = (envs.obs_dim(), envs.act_dim());
    let mut eval_env = NoisyEnv::new(
        crate::envs::make_env(sc.env, &sc.env_config)?,
        sc.noise.clone(),
        0,
    );
    let (mut agent, lc) = make_agent(sc, obs_dim, act_dim)?;
    let mut last_metrics = agent.metric_columns();
    let column_names = last_metrics.names();
    let names = &column_names[..];
    let head = agent.actor().head();
    let stateless = sc.eval.stateless && agent.actor().state_dim() > 0;
    // Model-free algorithms do not store the true simulator state (state_dim 0).
    let state_dim = if agent.needs_true_state() {
        envs.state_dim()
    } else {
        0
    };
    let hid_dim = match lc.actor_state {
        ActorState::Stored => agent.actor().state_dim(),
        ActorState::Zero => 0,
    };
    let mut replay = Replay::with_hidden(lc.buffer_size, obs_dim, act_dim, state_dim, hid_dim);
    let mut explore_rng = ChaCha12Rng::seed_from_u64(sub_seed(sc.seed, SEED_EXPLORE));
    let mut replay_rng = ChaCha12Rng::seed_from_u64(sub_seed(sc.seed, SEED_REPLAY));
    let header = Header {
        env: sc.env.to_string(),
        net: sc.net.to_string(),
        algo: sc.algo().to_string(),
        obs_dim,
        act_dim,
        step: 0,
    };

    let (mut t, mut updates) = (0u64, 0u64);
    // Updates wait until the buffer holds this many transitions (more after a resume without
    // the saved buffer: it refills first, like a fresh warm-up).
    let mut min_replay = 1usize;
    let mut rec = if opts.resume {
        let r = read_resume_point(dir, &header)?;
        let s = &r.state;
        agent.restore(&r.tensors, &s["agent"])?;
        envs.restore(&s["envs"], &r.tensors)?;
        let rng = |k: &str| rng_from_json(&s[k], k).map_err(Error::config);
        explore_rng = rng("explore_rng")?;
        replay_rng = rng("replay_rng")?;
        t = r.step;
        updates = s["updates"].as_u64().unwrap_or(0);
        let saved: Vec<Option<f64>> = serde_json::from_value(s["last_metrics"].clone())
            .map_err(|e| Error::config(format!("resume state: last_metrics: {e}")))?;
        last_metrics.restore(&saved).map_err(Error::config)?;
        match s["replay"].as_object() {
            Some(o) => {
                let file = dir.join(CHECKPOINT_DIR).join(replay_file(t));
                let saved = checkpoint::load(&file)?;
                let meta: ReplayMeta = serde_json::from_value(Value::Object(o.clone()))
                    .map_err(|e| Error::config(format!("resume state: replay: {e}")))?;
                replay
                    .restore(&saved.tensors, &meta)
                    .map_err(|msg| Error::Checkpoint { path: file, msg })?;
            }
            None => {
                min_replay = lc
                    .batch_size
                    .max(lc.warmup_steps as usize)
                    .min(lc.buffer_size);
                if !opts.quiet {
                    eprintln!(
                        "smode: the replay buffer was not saved (--save-buffer); it refills with {min_replay} transitions before updates resume"
                    );
                }
            }
        }
        if t >= sc.steps {
            return Err(Error::config(format!(
                "the run already reached step {t} of {}; pass a larger --steps to train further",
                sc.steps
            )));
        }
        let best = s["best_tar"].as_f64().unwrap_or(f64::NEG_INFINITY);
        let wall = s["wall_s"].as_f64().unwrap_or(0.0);
        Recorder::resume(dir, names, header, stateless, t, best, wall)?
    } else {
        if !opts.save_buffer && !opts.quiet && sc.steps > 100_000 {
            eprintln!(
                "smode: checkpoints leave out the replay buffer ({:.0} MB at capacity); --save-buffer keeps it so a resumed run is bit-identical",
                replay.bytes_at_capacity() as f64 / 1e6
            );
        }
        Recorder::new(dir, names, header, stateless)?
    };

    let ckpt_dir = rec.checkpoint_dir().to_path_buf();
    let diverged = |what: &str, v: f64, t: u64| {
        Error::Diverged(format!(
            "{what} became {v} at step {t}; the last good checkpoint is in {}",
            ckpt_dir.display()
        ))
    };
    let interval = if sc.eval.interval == 0 {
        sc.steps
    } else {
        sc.eval.interval
    };
    let n_envs = envs.len() as u64;
    let mut progress = Progress::new(sc.steps, "train", opts.quiet);
    progress.start_at(t, updates);

    while t < sc.steps {
        // The last iteration steps only as many environments as the budget has left.
        let k = n_envs.min(sc.steps - t) as usize;
        let actions: Vec<Vec<f64>> = if t < lc.random_steps {
            (0..envs.len())
                .map(|_| {
                    (0..act_dim)
                        .map(|_| explore_rng.random_range(-1.0..=1.0))
                        .collect()
                })
                .collect()
        } else {
            let params = envs.policy_params(agent.actor())?;
            params
                .iter()
                .map(|p| explore_action(head, p, agent.explore_std(), &mut explore_rng))
                .collect()
        };
        if let Some(v) = actions.iter().flatten().find(|v| !v.is_finite()) {
            return Err(diverged("the policy's action", *v, t + 1));
        }
        for (env, tr) in envs.step(&actions, k, state_dim > 0)?.iter().enumerate() {
            replay.push_record(&Record {
                obs: &tr.obs,
                state: &tr.true_state,
                act: &tr.action,
                rew: tr.reward,
                next_obs: &tr.next_obs,
                done: tr.terminated,
                hid: &tr.hid,
                next_hid: &tr.next_hid,
                env,
                episode_start: tr.episode_start,
            });
        }
        let t0 = t;
        t += k as u64;

        for s in t0 + 1..=t {
            if s <= lc.warmup_steps || s % lc.env_steps_per_update != 0 || replay.len() < min_replay
            {
                continue;
            }
            agent.set_progress(s as f64 / sc.steps as f64);
            let idx = replay.sample_indices(lc.batch_size, &mut replay_rng);
            let mut batch = replay.gather(&idx)?;
            if lc.burn_in > 0 && hid_dim > 0 {
                burn_in(agent.actor(), &mut batch, &replay.history(&idx, lc.burn_in)?)?;
            }
            let m = agent.update(&batch)?;
            updates += 1;
            last_metrics
                .keep_latest(&m)
                .map_err(|(name, v)| diverged(name, v, s))?;
        }

        let eval_due = t0 / interval != t / interval || t == sc.steps;
        let stop = opts.stop.as_ref().is_some_and(|f| f.load(Ordering::SeqCst));
        if eval_due {
            let counters = Counters {
                step: t,
                updates,
                episodes: envs.episodes,
                faults: envs.faults,
                last_return: envs.last_return,
            };
            let tensors = agent.tensors()?;
            rec.evaluate(
                sc,
                &counters,
                &last_metrics,
                agent.actor(),
                &tensors,
                &mut eval_env,
            )?;
        }
        if eval_due || stop {
            let mut tensors = agent.tensors()?;
            let envs_state = envs.save(&mut tensors);
            let replay_state = if opts.save_buffer {
                let (rt, meta) = replay.to_tensors()?;
                let mut h = rec.header.clone();
                h.step = t;
                checkpoint::save(&ckpt_dir.join(replay_file(t)), &h, &rt)?;
                json!(meta)
            } else {
                Value::Null
            };
            let state = json!({
                "version": 1,
                "step": t,
                "updates": updates,
                "wall_s": rec.elapsed_s(),
                "best_tar": finite(rec.best_tar()),
                "last_metrics": last_metrics.saved(),
                "explore_rng": rng_to_json(&explore_rng),
                "replay_rng": rng_to_json(&replay_rng),
                "agent": agent.extra_state(),
                "envs": envs_state,
                "replay": replay_state,
            });
            let path = rec.save_last(t, &tensors, &state)?;
            remove_stale_replays(&ckpt_dir, opts.save_buffer.then_some(t));
            if stop {
                return Err(Error::Interrupted {
                    step: t,
                    checkpoint: path,
                    run: dir.to_path_buf(),
                });
            }
        }
        if t0 / 200 != t / 200 || t == sc.steps {
            progress.set(
                t,
                Some(updates),
                &format!(
                    "return {} eval {}",
                    fmt_short(envs.last_return),
                    fmt_short(rec.last_tar())
                ),
            );
        }
    }
    progress.finish(&format!("eval TAR {}", fmt_short(rec.last_tar())));
    Ok(rec.outcome(sc.steps))
}

/// Delete replay files other than the one `last.safetensors` names (best effort: a leftover
/// file is only disk space).
fn remove_stale_replays(ckpt_dir: &Path, keep: Option<u64>) {
    let keep = keep.map(replay_file);
    let Ok(entries) = std::fs::read_dir(ckpt_dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("replay-")
            && name.ends_with(".safetensors")
            && Some(&name) != keep.as_ref()
        {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

pub fn fmt_short(x: f64) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.2}")
    }
}
