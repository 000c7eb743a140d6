//! The paper's two metrics, and the evaluation rollouts that measure them.
//!
//! TAR (total average return): the mean undiscounted return over evaluation episodes.
//! Action fluctuation ratio (paper eq. 5, from LipsNet): for one episode of T actions,
//!   ε = 1/(T−1) Σ_{t=1}^{T−1} ‖a_t − a_{t−1}‖₂,
//! in the normalised action space [-1, 1]^act_dim, then averaged over episodes.

use crate::lowpass::{DeployFilters, LowPass};
use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha12Rng;

use crate::Result;
use crate::envs::{Env, NoisyEnv};
use crate::nets::retention::{LayerRetention, RetentionMeter};
use crate::nets::sensitivity::SensitivityProbe;
use crate::nets::{Actor, Head};

/// Mean and population standard deviation.
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, v.sqrt())
}

/// Fluctuation ratio of one episode's actions (eq. 5); 0 for episodes of one step.
pub fn fluctuation(actions: &[Vec<f64>]) -> f64 {
    if actions.len() < 2 {
        return 0.0;
    }
    let s: f64 = actions
        .windows(2)
        .map(|w| {
            w[0].iter()
                .zip(&w[1])
                .map(|(a, b)| (b - a) * (b - a))
                .sum::<f64>()
                .sqrt()
        })
        .sum();
    s / (actions.len() - 1) as f64
}

/// A policy that acts from observations, carrying its recurrent state within an episode, with
/// optional low-pass filters on what it reads and what it outputs ([`DeployFilters`]).
pub struct Policy<'a> {
    pub actor: &'a dyn Actor,
    state: Option<Tensor>,
    obs_filter: Option<LowPass>,
    act_filter: Option<LowPass>,
    /// Entries at the end of the observation that carry no noise (the task's
    /// [`crate::envs::Env::clean_obs_tail`]): the observation filter passes them unchanged, as
    /// the task's own observation filter does.
    clean_tail: usize,
}

impl<'a> Policy<'a> {
    pub fn new(actor: &'a dyn Actor) -> Self {
        Policy::with_filters(actor, &DeployFilters::default(), 0)
    }

    /// `clean_tail`: the task's clean observation tail, which the observation filter leaves
    /// alone.
    pub fn with_filters(actor: &'a dyn Actor, f: &DeployFilters, clean_tail: usize) -> Self {
        Policy {
            actor,
            state: None,
            obs_filter: f.obs.map(LowPass::new),
            act_filter: f.action.map(LowPass::new),
            clean_tail,
        }
    }

    /// The observation's sensor entries, which the observation filter smooths.
    pub fn sensor_len(&self, obs_len: usize) -> usize {
        obs_len.saturating_sub(self.clean_tail)
    }

    pub fn set_state(&mut self, s: Tensor) {
        self.state = Some(s);
    }

    pub fn take_state(&mut self) -> Option<Tensor> {
        self.state.take()
    }

    /// Episode start: the recurrent state goes back to zero and the filters start afresh.
    pub fn reset(&mut self) {
        self.state = None;
        for f in self.obs_filter.iter_mut().chain(self.act_filter.iter_mut()) {
            f.reset();
        }
    }

    /// Zero the recurrent state only (the stateless evaluation; the filters keep theirs).
    pub fn zero_state(&mut self) {
        self.state = None;
    }

    /// What the actor reads at the next [`Policy::act`] on `obs` (the filtered observation).
    pub fn actor_input(&self, obs: &[f64]) -> Vec<f64> {
        match &self.obs_filter {
            Some(f) => f.peek_head(obs, self.sensor_len(obs.len())),
            None => obs.to_vec(),
        }
    }

    /// The state the next [`Policy::act`] starts from (None: zero).
    pub fn state(&self) -> Option<&Tensor> {
        self.state.as_ref()
    }

    /// Deterministic action in [-1, 1] (tanh of the mean for Gaussian heads), through the
    /// filters.
    pub fn act(&mut self, obs: &[f64]) -> Result<Vec<f64>> {
        let n = self.sensor_len(obs.len());
        let obs = match &mut self.obs_filter {
            Some(f) => f.apply_head(obs, n),
            None => obs.to_vec(),
        };
        let a = self.act_raw(&obs)?;
        Ok(match &mut self.act_filter {
            Some(f) => f.apply(&a),
            None => a,
        })
    }

    fn act_raw(&mut self, obs: &[f64]) -> Result<Vec<f64>> {
        let x = Tensor::from_vec(
            obs.iter().map(|&v| v as f32).collect::<Vec<f32>>(),
            (1, obs.len()),
            &Device::Cpu,
        )?;
        let out = self.actor.forward(&x, self.state.as_ref(), false)?;
        self.state = out.state.map(|s| s.detach());
        let p = out
            .params
            .squeeze(0)?
            .to_dtype(DType::F64)?
            .to_vec1::<f64>()?;
        Ok(head_action(self.actor.head(), &p))
    }

    /// The observation filter and the action filter, memories included (None: no filter),
    /// for rolling copies of this policy side by side.
    pub fn filters(&self) -> (Option<&LowPass>, Option<&LowPass>) {
        (self.obs_filter.as_ref(), self.act_filter.as_ref())
    }
}

/// The deterministic action for one row of an actor's output: the output itself, or tanh of
/// the mean for Gaussian heads.
pub fn head_action(head: Head, params: &[f64]) -> Vec<f64> {
    match head {
        Head::Deterministic => params.to_vec(),
        Head::Gaussian => params[..params.len() / 2]
            .iter()
            .map(|m| m.tanh())
            .collect(),
    }
}

#[derive(Debug, Clone)]
pub struct Episode {
    pub ret: f64,
    pub len: usize,
    pub fluctuation: f64,
    pub init_state: Vec<f64>,
    pub terminated: bool,
}

pub struct Evaluation {
    pub episodes: Vec<Episode>,
    pub tar: f64,
    pub tar_std: f64,
    pub fluct: f64,
    pub fluct_std: f64,
}

/// Roll the deterministic policy for `n` episodes on `env` (whose noise is the run's).
pub fn evaluate(
    actor: &dyn Actor,
    env: &mut NoisyEnv,
    n: usize,
    rng: &mut ChaCha12Rng,
) -> Result<Evaluation> {
    evaluate_policy(actor, env, n, rng, true, &DeployFilters::default())
}

/// [`evaluate`], or with `carry = false` the recurrent state zeroed before every step: the
/// memoryless function of the observation that zero-state updates train (paper §3.1 zeroes the
/// state in training and carries it in sampling). Identical for nets without a state.
pub fn evaluate_with(
    actor: &dyn Actor,
    env: &mut NoisyEnv,
    n: usize,
    rng: &mut ChaCha12Rng,
    carry: bool,
) -> Result<Evaluation> {
    evaluate_policy(actor, env, n, rng, carry, &DeployFilters::default())
}

/// [`evaluate_with`] with deployment filters around the actor.
pub fn evaluate_policy(
    actor: &dyn Actor,
    env: &mut NoisyEnv,
    n: usize,
    rng: &mut ChaCha12Rng,
    carry: bool,
    filters: &DeployFilters,
) -> Result<Evaluation> {
    let mut policy = Policy::with_filters(actor, filters, env.clean_obs_tail());
    run_episodes(env, n, rng, &mut |obs, _true_state, start| {
        if start {
            policy.reset();
        } else if !carry {
            policy.zero_state();
        }
        policy.act(obs)
    })
}

/// [`evaluate`] (state carried), recording what the actor read at every step in `probe`, for
/// the observation sensitivity ([`SensitivityProbe::sensitivity`]). The rollout is
/// [`evaluate`]'s, step for step.
pub fn evaluate_probed(
    actor: &dyn Actor,
    env: &mut NoisyEnv,
    n: usize,
    rng: &mut ChaCha12Rng,
    probe: &mut SensitivityProbe,
) -> Result<Evaluation> {
    let mut policy = Policy::new(actor);
    run_episodes(env, n, rng, &mut |obs, _true_state, start| {
        if start {
            policy.reset();
        }
        probe.record(obs, policy.state())?;
        policy.act(obs)
    })
}

/// How much a recurrent policy filters, measured along one evaluation (docs/metrics.md).
pub struct FilterReport {
    /// The same episodes with the state zeroed before every step.
    pub stateless: Evaluation,
    /// Retention and time constant of each state layer along the carried episodes.
    pub layers: Vec<LayerRetention>,
}

/// [`evaluate`] for an actor with a state, plus its [`FilterReport`]: the carried evaluation
/// (identical to [`evaluate`]'s, the retention measurement draws nothing), then the same
/// episodes stateless. `rng` is cloned so both see the same initial states.
pub fn evaluate_filter(
    actor: &dyn Actor,
    env: &mut NoisyEnv,
    n: usize,
    rng: &mut ChaCha12Rng,
    noise_seed: u64,
    filters: &DeployFilters,
) -> Result<(Evaluation, Option<FilterReport>)> {
    let rng0 = rng.clone();
    let mut policy = Policy::with_filters(actor, filters, env.clean_obs_tail());
    let mut meter = RetentionMeter::for_actor(actor);
    env.reseed_noise(noise_seed);
    let ev = run_episodes(env, n, rng, &mut |obs, _true_state, start| {
        if start {
            policy.reset();
        }
        if !meter.is_empty() {
            meter.observe(
                actor,
                &obs_tensor(&policy.actor_input(obs))?,
                policy.state(),
            )?;
        }
        policy.act(obs)
    })?;
    if meter.is_empty() {
        return Ok((ev, None));
    }
    env.reseed_noise(noise_seed);
    let stateless = evaluate_policy(actor, env, n, &mut rng0.clone(), false, filters)?;
    Ok((
        ev,
        Some(FilterReport {
            stateless,
            layers: meter.layers(),
        }),
    ))
}

fn obs_tensor(obs: &[f64]) -> candle_core::Result<Tensor> {
    Tensor::from_vec(
        obs.iter().map(|&v| v as f32).collect::<Vec<f32>>(),
        (1, obs.len()),
        &Device::Cpu,
    )
}

/// An episode's actor: `(observation, true state, episode start)` to the action.
pub type ActFn<'a> = dyn FnMut(&[f64], &[f64], bool) -> Result<Vec<f64>> + 'a;

/// Run `n` episodes of `env`, acting with `act(observation, true state, episode start)`, and
/// summarise them: the one episode loop behind every evaluation (policies and controllers).
pub fn run_episodes(
    env: &mut dyn Env,
    n: usize,
    rng: &mut ChaCha12Rng,
    act: &mut ActFn,
) -> Result<Evaluation> {
    let mut episodes = Vec::with_capacity(n);
    for _ in 0..n {
        let mut obs = env.reset(rng);
        let init_state = env.true_state();
        let (mut ret, mut actions, mut terminated) = (0.0, Vec::new(), false);
        for t in 0..env.max_steps() {
            let a = act(&obs, &env.true_state(), t == 0)?;
            let st = env.step(&a)?;
            actions.push(env.last_applied_action().unwrap_or(a));
            ret += st.reward;
            obs = st.obs;
            if st.terminated {
                terminated = true;
                break;
            }
            if st.truncated {
                break;
            }
        }
        episodes.push(Episode {
            ret,
            len: actions.len(),
            fluctuation: fluctuation(&actions),
            init_state,
            terminated,
        });
    }
    let rets: Vec<f64> = episodes.iter().map(|e| e.ret).collect();
    let fl: Vec<f64> = episodes.iter().map(|e| e.fluctuation).collect();
    let (tar, tar_std) = mean_std(&rets);
    let (fluct, fluct_std) = mean_std(&fl);
    Ok(Evaluation {
        episodes,
        tar,
        tar_std,
        fluct,
        fluct_std,
    })
}

/// `eval.csv`: one row summarising an evaluation.
pub fn eval_csv(noise: &crate::envs::NoiseSpec, ev: &Evaluation) -> Result<String> {
    eval_csv_with(noise, ev, None, &DeployFilters::default(), None)
}

/// Which weights an evaluation ran and on what: `eval.csv`'s last three columns for a trained
/// run. The kernel families matter because the same seed gives other numbers on another one
/// (docs/reliability.md, "Same seed, same numbers").
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// The step the evaluated checkpoint was written at (its header's `step`).
    pub checkpoint_step: Option<u64>,
    /// The families that trained the checkpoint (its `matmul_kernels` entry; `None`: not
    /// recorded, a checkpoint of an older smode).
    pub trained_on: Option<String>,
    /// The family this evaluation ran on.
    pub evaluated_on: String,
}

/// `eval.csv` with the filter diagnostics of a recurrent actor as extra columns: the stateless
/// TAR and fluctuation of the same episodes, carried over stateless fluctuation, and per state
/// layer its retention and time constant in steps (`retention_l1`, `tau_steps_l1`, ...), then
/// the deployment filters' β when any ran, then the [`Provenance`] columns when given.
pub fn eval_csv_with(
    noise: &crate::envs::NoiseSpec,
    ev: &Evaluation,
    filter: Option<&FilterReport>,
    filters: &DeployFilters,
    provenance: Option<&Provenance>,
) -> Result<String> {
    let mut w = csv::Writer::from_writer(vec![]);
    let mut header: Vec<String> = [
        "noise_kind",
        "noise_level",
        "episodes",
        "tar_mean",
        "tar_std",
        "fluctuation_mean",
        "fluctuation_std",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut row = vec![
        noise.kind.as_str().to_string(),
        noise.level.to_string(),
        ev.episodes.len().to_string(),
        ev.tar.to_string(),
        ev.tar_std.to_string(),
        ev.fluct.to_string(),
        ev.fluct_std.to_string(),
    ];
    if let Some(f) = filter {
        header.extend(
            [
                "tar_stateless_mean",
                "fluctuation_stateless_mean",
                "fluctuation_carried_over_stateless",
            ]
            .map(String::from),
        );
        row.push(f.stateless.tar.to_string());
        row.push(f.stateless.fluct.to_string());
        row.push((ev.fluct / f.stateless.fluct).to_string());
        for (i, l) in f.layers.iter().enumerate() {
            header.push(format!("retention_l{}", i + 1));
            header.push(format!("tau_steps_l{}", i + 1));
            row.push(l.retention.to_string());
            row.push(l.tau_steps.to_string());
        }
    }
    // Deployment filters, when any ran (their β; empty for the one that did not).
    if !filters.is_empty() {
        let beta = |b: Option<f64>| b.map(|b| b.to_string()).unwrap_or_default();
        header.extend(["action_filter_beta", "obs_filter_beta"].map(String::from));
        row.push(beta(filters.action));
        row.push(beta(filters.obs));
    }
    if let Some(p) = provenance {
        header.extend(
            [
                "checkpoint_step",
                "trained_on_kernels",
                "evaluated_on_kernels",
            ]
            .map(String::from),
        );
        row.push(p.checkpoint_step.map(|s| s.to_string()).unwrap_or_default());
        row.push(p.trained_on.clone().unwrap_or_default());
        row.push(p.evaluated_on.clone());
    }
    w.write_record(&header)?;
    w.write_record(&row)?;
    Ok(String::from_utf8(
        w.into_inner()
            .map_err(|e| csv::Error::from(e.into_error()))?,
    )
    .expect("csv is utf-8"))
}

/// `episodes.csv`: one row per episode, with its initial true state and, where the task has a
/// known optimum (LQR), the optimal return from that state.
pub fn episodes_csv(ev: &Evaluation, optimal: impl Fn(&[f64]) -> Option<f64>) -> Result<String> {
    let mut w = csv::Writer::from_writer(vec![]);
    let n = ev.episodes.first().map(|e| e.init_state.len()).unwrap_or(0);
    let has_opt = ev
        .episodes
        .first()
        .is_some_and(|e| optimal(&e.init_state).is_some());
    let mut header: Vec<String> = ["episode", "return", "length", "terminated", "fluctuation"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    header.extend((0..n).map(|i| format!("init_state_{i}")));
    if has_opt {
        header.push("optimal_return".into());
    }
    w.write_record(&header)?;
    for (i, e) in ev.episodes.iter().enumerate() {
        let mut row = vec![
            i.to_string(),
            e.ret.to_string(),
            e.len.to_string(),
            e.terminated.to_string(),
            e.fluctuation.to_string(),
        ];
        row.extend(e.init_state.iter().map(|v| v.to_string()));
        if has_opt {
            row.push(
                optimal(&e.init_state)
                    .map(|v| v.to_string())
                    .unwrap_or_default(),
            );
        }
        w.write_record(&row)?;
    }
    Ok(String::from_utf8(
        w.into_inner()
            .map_err(|e| csv::Error::from(e.into_error()))?,
    )
    .expect("csv is utf-8"))
}
