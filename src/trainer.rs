//! The loop every algorithm shares, as the methods of one [`Trainer`]: `collect` environment
//! steps with exploration and store them, `update` every `env_steps_per_update` steps after
//! warm-up, `evaluate` every `eval.interval` steps (with the run's observation noise) and log
//! `progress.csv`, `checkpoint` the last and best checkpoints. The same loop trains every algorithm (INFADP, DSAC-T, SAC,
//! TD3): what differs is the agent's
//! [`OffPolicyAgent`](crate::algos::offpolicy::OffPolicyAgent) implementation.
//!
//! Resume: `last.safetensors` holds, beside every tensor of the agent (weights, optimiser
//! moments), the loop's exact state as JSON in its metadata (key `resume`, a
//! [`resume::ResumeState`]): step and update counters, every random generator's position, every
//! environment's simulator snapshot, observation and running return, the best TAR so far. It
//! is written after each evaluation and when SIGINT/SIGTERM stops the run. With `--save-buffer`
//! the replay buffer goes to `checkpoints/replay-<step>.safetensors` first, so the pair is
//! consistent whenever `last.safetensors` names it. A resumed run ([`Trainer::resume`]) is then
//! bit-identical to an uninterrupted one, and goes on saving the buffer with or without the flag.
//!
//! [`record`]: the progress.csv rows and the best/last checkpoint files; [`resume`]: the resume
//! state and the replay-buffer files.

pub mod record;
pub mod resume;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;

use crate::algos::AlgoKind;
use crate::algos::collect::Envs;
use crate::algos::dsac::Dsac;
use crate::algos::infadp::Infadp;
use crate::algos::metrics::Metrics;
use crate::algos::offpolicy::{OffPolicyAgent, burn_in, explore_action};
use crate::algos::replay::{Record, Replay, ReplayMeta};
use crate::algos::sac::Sac;
use crate::algos::saved::{RngState, finite};
use crate::algos::settings::{ActorState, LoopConfig};
use crate::algos::td3::Td3;
use crate::checkpoint::{self, Header};
use crate::envs::NoisyEnv;
use crate::params::{SEED_EXPLORE, SEED_REPLAY, SEED_UPDATE_NOISE, SEED_WEIGHTS, sub_seed};
use crate::progress::Progress;
use crate::scenario::Scenario;
use crate::{Error, Result};
use record::{Counters, EvalsDue, Recorder, fmt_short};
use resume::{ResumePoint, ResumeState, remove_stale_replays, replay_file};

/// progress.csv's `*_stateless` columns (defined with the rest of the file's layout).
pub use record::STATELESS_COLUMNS;

pub struct TrainOutcome {
    pub steps: u64,
    pub final_tar: f64,
    pub final_fluct: f64,
    pub best_tar: f64,
    pub wall_s: f64,
}

/// How a training run is driven (everything that is not the scenario).
#[derive(Default, Clone)]
pub struct TrainOptions {
    pub quiet: bool,
    /// Continue the run in `dir` from its `last.safetensors`.
    pub resume: bool,
    /// Also save the replay buffer with each checkpoint (and so resume bit for bit). A resumed
    /// run saves it anyway when the checkpoint it continues from has one.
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

/// Train with the scenario's algorithm, as `opts` says. The caller holds `dir`'s
/// [`crate::rundir::DirLock`], so no other process trains in it meanwhile.
pub fn train_with(sc: &Scenario, dir: &Path, opts: &TrainOptions) -> Result<TrainOutcome> {
    prepare(sc, dir, opts)?.run()
}

/// The run, built (or continued, as `opts.resume` says) with every check of its files done, and
/// nothing trained yet: `smode train` says what it starts only once this stands, so a refused
/// resume prints its error alone.
pub fn prepare<'a>(sc: &'a Scenario, dir: &'a Path, opts: &'a TrainOptions) -> Result<Trainer<'a>> {
    Ok(if opts.resume {
        let t = Trainer::resume(sc, dir, opts)?;
        // `train --resume --steps` may raise the budget: the run's config says so only once
        // every check of the checkpoint and progress.csv has passed, so a refused resume
        // leaves the directory as it was.
        let cfg = dir.join(crate::rundir::CONFIG_FILE);
        if Scenario::load_saved(&cfg, &[])?.steps != sc.steps {
            crate::rundir::write_atomic(&cfg, sc.to_yaml().as_bytes())?;
        }
        t
    } else {
        Trainer::new(sc, dir, opts)?
    })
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
            )?
            .with_caps(sc.caps);
            (Box::new(a), sc.infadp.loop_config())
        }
        AlgoKind::Dsac => {
            let a = Dsac::new(
                &sc.dsac, sc.net, &sc.nets, obs_dim, act_dim, seed, noise_seed,
            )?
            .with_caps(sc.caps);
            (Box::new(a), sc.dsac.loop_)
        }
        AlgoKind::Sac => {
            let a = Sac::new(
                &sc.sac, sc.net, &sc.nets, obs_dim, act_dim, seed, noise_seed,
            )?
            .with_caps(sc.caps);
            (Box::new(a), sc.sac.loop_)
        }
        AlgoKind::Td3 => {
            let a = Td3::new(
                &sc.td3, sc.net, &sc.nets, obs_dim, act_dim, seed, noise_seed,
            )?
            .with_caps(sc.caps);
            (Box::new(a), sc.td3.loop_)
        }
    })
}

/// One training run: the environments, the agent, its buffer and every counter and generator
/// the loop advances.
pub struct Trainer<'a> {
    sc: &'a Scenario,
    dir: &'a Path,
    opts: &'a TrainOptions,
    agent: Box<dyn OffPolicyAgent>,
    lc: LoopConfig,
    envs: Envs,
    /// The evaluation environment (reseeded at every evaluation).
    eval_env: NoisyEnv,
    replay: Replay,
    explore_rng: ChaCha12Rng,
    replay_rng: ChaCha12Rng,
    rec: Recorder,
    /// Environment steps and gradient updates so far.
    step: u64,
    updates: u64,
    /// The latest computed value of each update metric (NaN before it is first computed).
    last_metrics: Metrics,
    /// Updates wait until the buffer holds this many transitions (more after a resume without
    /// the saved buffer: it refills first, like a fresh warm-up).
    min_replay: usize,
    /// Floats of true simulator state stored per transition: model-based algorithms only
    /// (model-free ones do not store it, 0).
    state_dim: usize,
    /// Floats of recurrent actor state stored per transition (0: none stored).
    hid_dim: usize,
    /// Checkpoints save the replay buffer: with `--save-buffer`, and on resume whenever the
    /// checkpoint resumed from has one, so continuing a run never drops what it kept.
    save_buffer: bool,
    /// Warnings about how the run is set up, printed (unless quiet) when it starts training, so
    /// a run refused while it is prepared prints only its error.
    notes: Vec<String>,
}

/// INFADP's motion charge on the noise-free twin with no noise charge tying the twin to the noisy
/// rollout, under noise: the combination whose policies needed noise to steer
/// (docs/results/smode-readings.md, "The motion charge alone at λ_M = 10, and without noise").
fn motion_charge_alone(sc: &Scenario) -> bool {
    sc.algo() == AlgoKind::Infadp
        && sc.infadp.loop_motion_penalty > 0.0
        && sc.infadp.loop_noise_penalty == 0.0
        && sc.noise.level > 0.0
}

impl<'a> Trainer<'a> {
    /// A fresh run in `dir`.
    pub fn new(sc: &'a Scenario, dir: &'a Path, opts: &'a TrainOptions) -> Result<Self> {
        let mut t = Self::build(sc, dir, opts)?;
        if motion_charge_alone(sc) {
            t.notes.push(
                "smode: warning: infadp.loop_motion_penalty without infadp.loop_noise_penalty under noise charges the clean twin only; on vehicle-dlc such policies learned to hold still on clean inputs and could not steer without noise (docs/algorithms.md); set infadp.loop_noise_penalty too".into(),
            );
        }
        if t.lc.warmup_steps >= sc.steps {
            let note = format!(
                "smode: warning: this run makes no gradient update: its warm-up is {} steps of a {}-step budget; raise --steps or lower {}.warmup_steps",
                t.lc.warmup_steps,
                sc.steps,
                sc.algo()
            );
            t.notes.push(note);
        }
        if !opts.save_buffer && sc.steps > 100_000 {
            let note = format!(
                "smode: checkpoints leave out the replay buffer ({:.0} MB at capacity); --save-buffer keeps it so a resumed run is bit-identical",
                t.replay.bytes_at_capacity() as f64 / 1e6
            );
            t.notes.push(note);
        }
        t.rec.create_dir()?;
        Ok(t)
    }

    /// Continue the run in `dir` from its `last.safetensors`, exactly where it stopped.
    pub fn resume(sc: &'a Scenario, dir: &'a Path, opts: &'a TrainOptions) -> Result<Self> {
        let mut t = Self::build(sc, dir, opts)?;
        let point = resume::read(dir, &t.rec.header, sc.steps)?;
        t.restore(point)?;
        Ok(t)
    }

    /// Everything at step 0.
    fn build(sc: &'a Scenario, dir: &'a Path, opts: &'a TrainOptions) -> Result<Self> {
        let envs = Envs::new(sc.env, &sc.env_config, &sc.noise, sc.seed, sc.num_envs)?;
        let (obs_dim, act_dim) = (envs.obs_dim(), envs.act_dim());
        let eval_inner = crate::envs::make_env(sc.env, &sc.env_config)?;
        let eval_env = sc.env_config.noisy(eval_inner, sc.noise.clone(), 0);
        let (agent, lc) = make_agent(sc, obs_dim, act_dim)?;
        let stateless = sc.eval.stateless && sc.net.has_ode_state();
        let state_dim = if agent.needs_true_state() {
            envs.state_dim()
        } else {
            0
        };
        let hid_dim = match lc.actor_state {
            ActorState::Stored => agent.actor().state_dim(),
            ActorState::Zero => 0,
        };
        let header = Header {
            env: sc.env.to_string(),
            net: sc.net.to_string(),
            algo: sc.algo().to_string(),
            obs_dim,
            act_dim,
            step: 0,
        };
        let last_metrics = agent.metric_columns();
        let rec = Recorder::new(dir, last_metrics.names(), header, stateless);
        let rng = |purpose| ChaCha12Rng::seed_from_u64(sub_seed(sc.seed, purpose));
        Ok(Trainer {
            sc,
            dir,
            opts,
            replay: Replay::with_hidden(lc.buffer_size, obs_dim, act_dim, state_dim, hid_dim),
            agent,
            lc,
            envs,
            eval_env,
            explore_rng: rng(SEED_EXPLORE),
            replay_rng: rng(SEED_REPLAY),
            rec,
            step: 0,
            updates: 0,
            last_metrics,
            min_replay: 1,
            state_dim,
            hid_dim,
            save_buffer: opts.save_buffer,
            notes: Vec::new(),
        })
    }

    /// Every part of the run as `point` saved it.
    fn restore(&mut self, point: ResumePoint) -> Result<()> {
        let ResumePoint {
            path,
            kernels,
            threads,
            tensors,
            state: s,
        } = point;
        // Every message names the checkpoint it is about.
        let at = |e: Error| match e {
            Error::Config(msg) => Error::Checkpoint {
                path: path.clone(),
                msg,
            },
            e => e,
        };
        self.agent.restore(&tensors, &s.agent).map_err(at)?;
        self.envs.restore(&s.envs, &tensors).map_err(at)?;
        self.explore_rng = s.explore_rng.rng("explore_rng").map_err(at)?;
        self.replay_rng = s.replay_rng.rng("replay_rng").map_err(at)?;
        self.step = s.step;
        self.updates = s.updates;
        self.last_metrics
            .restore(&s.last_metrics)
            .map_err(|msg| at(Error::Config(msg)))?;
        match &s.replay {
            Some(meta) => {
                self.restore_replay(meta)?;
                self.save_buffer = true;
            }
            None => self.refill_replay(),
        }
        let best = s.best_tar.unwrap_or(f64::NEG_INFINITY);
        // An evaluation is due at every multiple of `eval.interval` (and at the budget's end,
        // which a resumed run has not reached).
        let due = EvalsDue {
            interval: self.sc.eval.interval,
            stride: self.envs.len() as u64,
        };
        self.rec.resume(
            s.step,
            due,
            best,
            s.wall_s,
            (kernels.as_deref(), threads.as_deref()),
        )
    }

    /// The buffer saved with the checkpoint at this step. Without it the run cannot continue
    /// as the checkpoint says (bit for bit), so a missing or damaged one is an error.
    fn restore_replay(&mut self, meta: &ReplayMeta) -> Result<()> {
        let file = self.rec.checkpoint_dir().join(replay_file(self.step));
        let fix = "restore the file from a copy; without it the run can only be trained again from its start (smode train without --resume; a grid's run: remove its directory)";
        let saved = checkpoint::load(&file).map_err(|e| match e {
            Error::Read { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
                Error::Checkpoint {
                    path: file.clone(),
                    msg: format!(
                        "the replay buffer saved with last.safetensors is missing, and the run continues only with it; {fix}"
                    ),
                }
            }
            Error::Corrupted { what, .. } => Error::Checkpoint {
                path: file.clone(),
                msg: format!(
                    "the replay buffer saved with last.safetensors is {what}, and the run continues only with it; {fix}"
                ),
            },
            other => other,
        })?;
        self.replay
            .restore(&saved.tensors, meta)
            .map_err(|msg| Error::Checkpoint { path: file, msg })
    }

    /// No buffer was saved: updates wait until the empty one holds a warm-up's worth again.
    fn refill_replay(&mut self) {
        let lc = &self.lc;
        self.min_replay = lc
            .batch_size
            .max(lc.warmup_steps as usize)
            .min(lc.buffer_size);
        self.notes.push(format!(
            "smode: the replay buffer was not saved (--save-buffer); it refills with {} transitions before updates resume",
            self.min_replay
        ));
    }

    /// Train to the step budget: collect, update, and at each evaluation interval evaluate and
    /// checkpoint; a stop request checkpoints and returns [`Error::Interrupted`].
    pub fn run(mut self) -> Result<TrainOutcome> {
        if !self.opts.quiet {
            for note in self.notes.drain(..) {
                eprintln!("{note}");
            }
        }
        let steps = self.sc.steps;
        let interval = match self.sc.eval.interval {
            0 => steps,
            n => n,
        };
        let mut progress = Progress::new(steps, "train", self.opts.quiet);
        progress.start_at(self.step, self.updates);
        while self.step < steps {
            let t0 = self.step;
            self.collect()?;
            self.update(t0)?;
            let t = self.step;
            let eval_due = t0 / interval != t / interval || t == steps;
            let stop = self.opts.stop.as_ref();
            let stop = stop.is_some_and(|f| f.load(Ordering::SeqCst));
            if eval_due {
                self.evaluate()?;
            }
            if eval_due || stop {
                let checkpoint = self.checkpoint()?;
                if stop {
                    let run = self.dir.to_path_buf();
                    return Err(Error::Interrupted {
                        step: t,
                        checkpoint,
                        run,
                    });
                }
            }
            if t0 / 200 != t / 200 || t == steps {
                let returns = fmt_short(self.envs.last_return);
                let msg = format!("return {returns} eval {}", fmt_short(self.rec.last_tar()));
                progress.set(t, Some(self.updates), &msg);
            }
        }
        progress.finish(&format!("eval TAR {}", fmt_short(self.rec.last_tar())));
        Ok(self.outcome())
    }

    /// Step every environment once (the last time only as many as the budget has left) and
    /// store the transitions.
    fn collect(&mut self) -> Result<()> {
        let t = self.step;
        let k = (self.envs.len() as u64).min(self.sc.steps - t) as usize;
        let actions = self.actions()?;
        if let Some(v) = actions.iter().flatten().find(|v| !v.is_finite()) {
            return Err(self.diverged("the policy's action", *v, t + 1));
        }
        let transitions = self.envs.step(&actions, k, self.state_dim > 0)?;
        for (env, tr) in transitions.iter().enumerate() {
            self.replay.push_record(&Record {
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
        self.step += k as u64;
        Ok(())
    }

    /// One action per environment: uniform random during the first `random_steps`, else the
    /// policy's exploration action.
    fn actions(&mut self) -> Result<Vec<Vec<f64>>> {
        let rng = &mut self.explore_rng;
        if self.step < self.lc.random_steps {
            let act_dim = self.envs.act_dim();
            return Ok((0..self.envs.len())
                .map(|_| (0..act_dim).map(|_| rng.random_range(-1.0..=1.0)).collect())
                .collect());
        }
        let actor = self.agent.actor();
        let (head, std) = (actor.head(), self.agent.explore_std());
        let params = self.envs.policy_params(actor)?;
        Ok(params
            .iter()
            .map(|p| explore_action(head, p, std, rng))
            .collect())
    }

    /// The gradient updates due at the steps after `t0` up to now: one every
    /// `env_steps_per_update` steps past warm-up, once the buffer holds `min_replay`.
    fn update(&mut self, t0: u64) -> Result<()> {
        let lc = self.lc;
        for s in t0 + 1..=self.step {
            if s <= lc.warmup_steps
                || s % lc.env_steps_per_update != 0
                || self.replay.len() < self.min_replay
            {
                continue;
            }
            self.agent.set_progress(s as f64 / self.sc.steps as f64);
            let idx = self
                .replay
                .sample_indices(lc.batch_size, &mut self.replay_rng);
            let mut batch = self.replay.gather(&idx)?;
            if self.agent.needs_previous() {
                self.replay.add_previous(&mut batch, &idx)?;
            }
            if lc.burn_in > 0 && self.hid_dim > 0 {
                let history = self.replay.history(&idx, lc.burn_in)?;
                burn_in(self.agent.actor(), &mut batch, &history)?;
            }
            let m = self.agent.update(&batch)?;
            self.updates += 1;
            self.last_metrics
                .keep_latest(&m)
                .map_err(|(name, v)| self.diverged(name, v, s))?;
        }
        Ok(())
    }

    /// Evaluate the policy, write the progress.csv row and, on a new best TAR, the best
    /// checkpoint.
    fn evaluate(&mut self) -> Result<()> {
        let counters = Counters {
            step: self.step,
            updates: self.updates,
            episodes: self.envs.episodes,
            faults: self.envs.faults,
            last_return: self.envs.last_return,
        };
        let tensors = self.agent.tensors()?;
        let actor = self.agent.actor();
        let metrics = &self.last_metrics;
        self.rec.evaluate(
            self.sc,
            &counters,
            metrics,
            actor,
            &tensors,
            &mut self.eval_env,
        )
    }

    /// Write `last.safetensors` with the resume state (with `--save-buffer` the buffer first,
    /// then drop older buffer files); its path.
    fn checkpoint(&mut self) -> Result<PathBuf> {
        let t = self.step;
        let mut tensors = self.agent.tensors()?;
        let envs = self.envs.save(&mut tensors);
        let replay = match self.save_buffer {
            true => Some(self.save_replay()?),
            false => None,
        };
        let state = ResumeState {
            version: resume::VERSION,
            step: t,
            updates: self.updates,
            wall_s: self.rec.elapsed_s(),
            best_tar: finite(self.rec.best_tar()),
            last_metrics: self.last_metrics.saved(),
            explore_rng: RngState::of(&self.explore_rng),
            replay_rng: RngState::of(&self.replay_rng),
            agent: self.agent.extra_state(),
            envs,
            replay,
        };
        let json = serde_json::to_string(&state).expect("a resume state serialises");
        let path = self.rec.save_last(t, &tensors, &json)?;
        let keep = self.save_buffer.then_some(t);
        remove_stale_replays(self.rec.checkpoint_dir(), keep);
        Ok(path)
    }

    /// `replay-<step>.safetensors`; the counters that go into the resume state.
    fn save_replay(&self) -> Result<ReplayMeta> {
        let (tensors, meta) = self.replay.to_tensors()?;
        let mut header = self.rec.header.clone();
        header.step = self.step;
        let path = self.rec.checkpoint_dir().join(replay_file(self.step));
        checkpoint::save(&path, &header, &tensors)?;
        Ok(meta)
    }

    fn diverged(&self, what: &str, v: f64, step: u64) -> Error {
        Error::Diverged(format!(
            "{what} became {v} at step {step}; the last good checkpoint is in {}",
            self.rec.checkpoint_dir().display()
        ))
    }

    fn outcome(&self) -> TrainOutcome {
        TrainOutcome {
            steps: self.sc.steps,
            final_tar: self.rec.last_tar(),
            final_fluct: self.rec.last_fluct(),
            best_tar: self.rec.best_tar(),
            wall_s: self.rec.elapsed_s(),
        }
    }
}
