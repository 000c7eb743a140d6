//! Per-step traces of a trained policy under observation noise, and how much of its action
//! energy is high-frequency: the analysis behind the paper's Fig. 2, for any task.
//!
//! Action spectrum: for each episode and action dimension, the discrete Fourier transform of
//! the de-meaned action sequence; the high-frequency share is the energy at normalised
//! frequencies above `cutoff` (cycles per step, Nyquist = 0.5) over the total.

use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;

use std::path::Path;

use crate::control::mpc::Controller;
use crate::envs::{Env, NoiseSpec, NoisyEnv};
use crate::lowpass::DeployFilters;
use crate::metrics::{Policy, fluctuation, mean_std};
use crate::nets::Actor;
use crate::nets::retention::{LayerRetention, RetentionMeter};
use crate::plot::{Panel, Series, save_png};
use crate::response::ClosedLoopMeter;
use crate::rundir::write_atomic;
use crate::{Error, Result};
use candle_core::{Device, Tensor};

#[derive(Debug, Clone)]
pub struct StepRow {
    pub episode: usize,
    pub t: usize,
    pub obs: Vec<f64>,
    pub state: Vec<f64>,
    pub action: Vec<f64>,
    pub reward: f64,
}

pub struct Trace {
    pub rows: Vec<StepRow>,
    pub returns: Vec<f64>,
    pub fluctuations: Vec<f64>,
    pub high_freq_share: Vec<f64>,
    /// Retention and time constant of each state layer along the episodes (recurrent actors;
    /// empty otherwise), see [`crate::nets::retention`].
    pub retention: Vec<LayerRetention>,
}

/// Share of the de-meaned sequence's energy above `cutoff` cycles per step.
pub fn high_frequency_share(x: &[f64], cutoff: f64) -> f64 {
    let n = x.len();
    if n < 2 {
        return 0.0;
    }
    let m = x.iter().sum::<f64>() / n as f64;
    let (mut hi, mut total) = (0.0, 0.0);
    for k in 1..=n / 2 {
        let (mut re, mut im) = (0.0, 0.0);
        for (t, v) in x.iter().enumerate() {
            let ph = -2.0 * std::f64::consts::PI * (k * t) as f64 / n as f64;
            re += (v - m) * ph.cos();
            im += (v - m) * ph.sin();
        }
        let e = re * re + im * im;
        total += e;
        if k as f64 / n as f64 > cutoff {
            hi += e;
        }
    }
    if total <= 0.0 { 0.0 } else { hi / total }
}

/// Roll `actor` for `episodes` episodes under `noise` (then the run's training-mode
/// observation filter of β `obs_filter`, if it has one), through the deployment `filters`,
/// recording every step (the action recorded is the one the task receives). With
/// `closed_loop`, the meter measures the closed-loop noise response along these episodes.
#[allow(clippy::too_many_arguments)]
pub fn trace(
    actor: &dyn Actor,
    env: Box<dyn Env>,
    noise: NoiseSpec,
    obs_filter: Option<f64>,
    episodes: usize,
    seed: u64,
    cutoff: f64,
    filters: &DeployFilters,
    mut closed_loop: Option<&mut ClosedLoopMeter>,
) -> Result<Trace> {
    let mut policy = Policy::with_filters(actor, filters, env.clean_obs_tail());
    let mut meter = RetentionMeter::for_actor(actor);
    let env = noisy_env(env, noise, seed).with_obs_filter(obs_filter);
    let mut tr = trace_with(env, episodes, seed, cutoff, &mut |obs, _, t, env| {
        if t == 0 {
            policy.reset();
        }
        if let Some(m) = closed_loop.as_deref_mut() {
            m.measure(&policy, env, obs, t)?;
        }
        if !meter.is_empty() {
            let input = policy.actor_input(obs);
            let x = Tensor::from_vec(
                input.iter().map(|&v| v as f32).collect::<Vec<f32>>(),
                (1, input.len()),
                &Device::Cpu,
            )?;
            meter.observe(actor, &x, policy.state())?;
        }
        policy.act(obs)
    })?;
    if !meter.is_empty() {
        tr.retention = meter.layers();
    }
    Ok(tr)
}

/// Roll a model-based controller (it reads the true state) for `episodes` noise-free episodes,
/// from the same initial states as [`trace`] with this seed: the reference line of Fig. 2.
pub fn trace_controller(
    ctrl: &mut dyn Controller,
    env: Box<dyn Env>,
    episodes: usize,
    seed: u64,
    cutoff: f64,
) -> Result<Trace> {
    trace_with(
        noisy_env(env, NoiseSpec::default(), seed),
        episodes,
        seed,
        cutoff,
        &mut |obs, state, t, _| {
            if t == 0 {
                ctrl.reset();
            }
            ctrl.act(state, obs)
        },
    )
}

/// `env` under `noise` from the evaluation noise stream of `seed`.
fn noisy_env(env: Box<dyn Env>, noise: NoiseSpec, seed: u64) -> NoisyEnv {
    let noise_seed = crate::params::sub_seed(seed, crate::params::SEED_EVAL_NOISE);
    NoisyEnv::new(env, noise, noise_seed)
}

/// What [`trace_with`] asks for each action: `act(observation, true state, step t of the
/// episode, the task)`.
type StepFn<'a> = dyn FnMut(&[f64], &[f64], usize, &NoisyEnv) -> Result<Vec<f64>> + 'a;

/// The shared loop: [`StepFn`] gives each action.
fn trace_with(
    mut env: NoisyEnv,
    episodes: usize,
    seed: u64,
    cutoff: f64,
    act: &mut StepFn,
) -> Result<Trace> {
    let mut rng =
        ChaCha12Rng::seed_from_u64(crate::params::sub_seed(seed, crate::params::SEED_EVAL_ENV));
    let (mut rows, mut returns, mut fls, mut hfs) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for ep in 0..episodes {
        let mut obs = env.reset(&mut rng);
        let mut actions = Vec::new();
        let mut ret = 0.0;
        for t in 0..env.inner.max_steps() {
            let state = env.inner.true_state();
            let a = act(&obs, &state, t, &env)?;
            let st = env.step(&a)?;
            // The trace holds the action the task applied (after a training-mode filter).
            let a = env.last_applied_action().unwrap_or(a);
            rows.push(StepRow {
                episode: ep,
                t,
                obs: obs.clone(),
                state,
                action: a.clone(),
                reward: st.reward,
            });
            actions.push(a);
            ret += st.reward;
            obs = st.obs;
            if st.terminated || st.truncated {
                break;
            }
        }
        let dims = actions.first().map(|a| a.len()).unwrap_or(0);
        let share: Vec<f64> = (0..dims)
            .map(|d| {
                high_frequency_share(&actions.iter().map(|a| a[d]).collect::<Vec<_>>(), cutoff)
            })
            .collect();
        hfs.push(mean_std(&share).0);
        fls.push(fluctuation(&actions));
        returns.push(ret);
    }
    Ok(Trace {
        rows,
        returns,
        fluctuations: fls,
        high_freq_share: hfs,
        retention: Vec::new(),
    })
}

/// The per-step CSV: episode, t, reward, obs_*, state_*, action_*.
pub fn trace_csv(tr: &Trace) -> String {
    let Some(first) = tr.rows.first() else {
        return String::from("episode,t,reward\n");
    };
    let mut s = String::from("episode,t,reward");
    for (p, n) in [
        ("obs", first.obs.len()),
        ("state", first.state.len()),
        ("action", first.action.len()),
    ] {
        for i in 0..n {
            s.push_str(&format!(",{p}_{i}"));
        }
    }
    s.push('\n');
    for r in &tr.rows {
        s.push_str(&format!("{},{},{}", r.episode, r.t, r.reward));
        for v in r.obs.iter().chain(&r.state).chain(&r.action) {
            s.push_str(&format!(",{v}"));
        }
        s.push('\n');
    }
    s
}

/// One row per episode: return, fluctuation ratio, high-frequency share.
pub fn episodes_csv(tr: &Trace) -> String {
    let mut s = String::from("episode,return,fluctuation,high_freq_share\n");
    for i in 0..tr.returns.len() {
        s.push_str(&format!(
            "{i},{},{},{}\n",
            tr.returns[i], tr.fluctuations[i], tr.high_freq_share[i]
        ));
    }
    s
}

impl Trace {
    /// Mean return, mean and std of the fluctuation ratio, mean high-frequency share.
    pub fn summary(&self) -> (f64, (f64, f64), f64) {
        (
            mean_std(&self.returns).0,
            mean_std(&self.fluctuations),
            mean_std(&self.high_freq_share).0,
        )
    }

    /// `trace.csv` and `episodes.csv` in `dir` (created).
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::config(format!("cannot create {}: {e}", dir.display())))?;
        write_atomic(&dir.join("trace.csv"), trace_csv(self).as_bytes())?;
        write_atomic(&dir.join("episodes.csv"), episodes_csv(self).as_bytes())
    }

    /// The first episode's action 0 and true-state component `state_index` against the step,
    /// as two figure series labelled `action_label` and `state_label`.
    pub fn first_episode(
        &self,
        action_label: String,
        state_label: String,
        state_index: usize,
    ) -> (Series, Series) {
        let ep0: Vec<_> = self.rows.iter().filter(|r| r.episode == 0).collect();
        let x: Vec<f64> = ep0.iter().map(|r| r.t as f64).collect();
        let action = Series {
            label: action_label,
            x: x.clone(),
            y: ep0.iter().map(|r| r.action[0]).collect(),
            band: None,
        };
        let state = Series {
            label: state_label,
            x,
            y: ep0.iter().map(|r| r.state[state_index]).collect(),
            band: None,
        };
        (action, state)
    }
}

/// The figure of `smode fluctuation`: actions on top, the chosen state component below, one
/// line per run (and the MPC reference), first episode.
pub fn figure(
    path: &Path,
    env: &dyn Env,
    state_index: usize,
    actions: Vec<Series>,
    states: Vec<Series>,
) -> Result<()> {
    let (state_label, action_label) = (env.state_label(state_index), env.action_label(0));
    save_png(
        path,
        &[
            Panel {
                title: format!("{action_label}, first episode ({})", env.name()),
                x_label: "step".into(),
                y_label: action_label.clone(),
                series: actions,
            },
            Panel {
                title: format!("{state_label}, first episode"),
                x_label: "step".into(),
                y_label: state_label.clone(),
                series: states,
            },
        ],
        640,
        480,
    )
}
