//! The environments a training loop acts in: one, or `num_envs` stepped in parallel on worker
//! threads. Each environment owns its simulator data (one `MjData` each for MuJoCo tasks, on a
//! model shared read-only), its reset generator and its observation-noise generator, so the
//! result of a step never depends on which thread ran it or in which order: the same seed gives
//! the same transitions for any thread count.
//!
//! Recurrent actors: the state of all environments is one [N, S] tensor, carried from step to
//! step; the row of an environment whose episode ended is zeroed (with one environment the state
//! simply goes back to `None`, the zero state).

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::saved::{self, RngState};
use crate::envs::{Env, EnvConfig, EnvKind, NoiseSpec, NoisyEnv};
use crate::nets::Actor;
use crate::params::{SEED_ENV, SEED_TRAIN_NOISE, sub_seed};
use crate::{Error, Result};

/// One environment and everything that continues its episode.
struct Slot {
    env: NoisyEnv,
    reset_rng: ChaCha12Rng,
    obs: Vec<f64>,
    ep_ret: f64,
    /// `obs` is the first observation of an episode.
    fresh: bool,
}

/// What one environment step gave, as the replay buffer stores it.
pub struct Transition {
    pub obs: Vec<f64>,
    /// The true simulator state at `obs` (empty unless asked for: model-based algorithms).
    pub true_state: Vec<f64>,
    pub action: Vec<f64>,
    pub reward: f64,
    pub next_obs: Vec<f64>,
    pub terminated: bool,
    /// The recurrent actor state the policy read at `obs` and the one it produced there (empty
    /// for stateless actors and for uniform random actions, which run no actor: zero state).
    pub hid: Vec<f32>,
    pub next_hid: Vec<f32>,
    /// `obs` opened its episode.
    pub episode_start: bool,
}

/// One recurrent state row per environment.
type StateRows = Vec<Vec<f32>>;

pub struct Envs {
    slots: Vec<Slot>,
    /// Recurrent actor state of every environment [N, S]; None is the zero state.
    state: Option<Tensor>,
    /// Rows of the state before and after the last policy forward, for the next transitions.
    acted: Option<(StateRows, StateRows)>,
    pool: Option<rayon::ThreadPool>,
    obs_dim: usize,
    act_dim: usize,
    state_dim: usize,
    /// Finished training episodes, over all environments.
    pub episodes: u64,
    /// Return of the last finished training episode (NaN before the first).
    pub last_return: f64,
    /// Training steps that ended in a physics fault, over all environments.
    pub faults: u64,
}

/// Seeds of environment `i`: environment 0 uses the run's streams themselves, so one
/// environment trains exactly as it did before `--num-envs` existed.
fn env_seed(seed: u64, purpose: u64, i: usize) -> u64 {
    let s = sub_seed(seed, purpose);
    if i == 0 { s } else { sub_seed(s, i as u64) }
}

impl Envs {
    /// `n` environments of `env` under `noise`, their streams derived from the run's `seed`.
    pub fn new(
        env: EnvKind,
        cfg: &EnvConfig,
        noise: &NoiseSpec,
        seed: u64,
        n: usize,
    ) -> Result<Self> {
        let n = n.max(1);
        let mut slots = Vec::with_capacity(n);
        let inners = crate::envs::make_envs(env, cfg, n)?;
        for (i, inner) in inners.into_iter().enumerate() {
            let mut env = cfg.noisy(inner, noise.clone(), env_seed(seed, SEED_TRAIN_NOISE, i));
            let mut reset_rng = ChaCha12Rng::seed_from_u64(env_seed(seed, SEED_ENV, i));
            let obs = env.reset(&mut reset_rng);
            slots.push(Slot {
                env,
                reset_rng,
                obs,
                ep_ret: 0.0,
                fresh: true,
            });
        }
        let (obs_dim, act_dim, state_dim) = {
            let e = &slots[0].env;
            (e.obs_dim(), e.act_dim(), e.state_dim())
        };
        // Worker threads only pay off with several environments; never more than the cores.
        let pool = if n > 1 {
            let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n.min(cores))
                    .thread_name(|i| format!("smode-env-{i}"))
                    .build()
                    .map_err(|e| Error::config(format!("cannot start env worker threads: {e}")))?,
            )
        } else {
            None
        };
        Ok(Envs {
            slots,
            state: None,
            acted: None,
            pool,
            obs_dim,
            act_dim,
            state_dim,
            episodes: 0,
            last_return: f64::NAN,
            faults: 0,
        })
    }

    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    pub fn state_dim(&self) -> usize {
        self.state_dim
    }

    /// The actor's output for every environment's current observation, one row per
    /// environment, carrying the recurrent state.
    pub fn policy_params(&mut self, actor: &dyn Actor) -> Result<Vec<Vec<f64>>> {
        let n = self.slots.len();
        let flat: Vec<f32> = self
            .slots
            .iter()
            .flat_map(|s| s.obs.iter().map(|&v| v as f32))
            .collect();
        let x = Tensor::from_vec(flat, (n, self.obs_dim), &Device::Cpu)?;
        let out = actor.forward(&x, self.state.as_ref(), false)?;
        let rows = |t: &Tensor| t.to_dtype(DType::F32)?.to_vec2::<f32>();
        self.acted = match &out.state {
            Some(next) => {
                let prev = match &self.state {
                    Some(s) => rows(s)?,
                    None => vec![vec![0f32; actor.state_dim()]; n],
                };
                Some((prev, rows(next)?))
            }
            None => None,
        };
        self.state = out.state.map(|s| s.detach());
        Ok(out.params.to_dtype(DType::F64)?.to_vec2::<f64>()?)
    }

    /// Step the first `k` environments with `actions` (in parallel when there are several);
    /// an environment whose episode ended is reset and its recurrent state zeroed.
    pub fn step(
        &mut self,
        actions: &[Vec<f64>],
        k: usize,
        with_true_state: bool,
    ) -> Result<Vec<Transition>> {
        type Outcome = (Transition, Option<f64>, bool);
        let (mut hids, mut next_hids) = self.acted.take().unwrap_or_default();
        let run = |slot: &mut Slot, action: &Vec<f64>| -> Result<Outcome> {
            let true_state = if with_true_state {
                Env::true_state(&slot.env)
            } else {
                Vec::new()
            };
            let step = slot.env.step(action)?;
            let fault = step.fault;
            slot.ep_ret += step.reward;
            let mut finished = None;
            let obs = std::mem::replace(&mut slot.obs, step.obs.clone());
            let episode_start = std::mem::replace(&mut slot.fresh, false);
            if step.terminated || step.truncated {
                finished = Some(slot.ep_ret);
                slot.ep_ret = 0.0;
                slot.obs = slot.env.reset(&mut slot.reset_rng);
                slot.fresh = true;
            }
            let tr = Transition {
                obs,
                true_state,
                action: action.clone(),
                reward: step.reward,
                next_obs: step.obs,
                terminated: step.terminated,
                hid: Vec::new(),
                next_hid: Vec::new(),
                episode_start,
            };
            Ok((tr, finished, fault))
        };
        let slots = &mut self.slots[..k];
        let results: Vec<Result<Outcome>> = match &self.pool {
            Some(pool) => pool.install(|| {
                slots
                    .par_iter_mut()
                    .zip(actions.par_iter())
                    .map(|(s, a)| run(s, a))
                    .collect()
            }),
            None => slots
                .iter_mut()
                .zip(actions)
                .map(|(s, a)| run(s, a))
                .collect(),
        };
        let mut out = Vec::with_capacity(k);
        let mut ended = Vec::new();
        hids.resize(k, Vec::new());
        next_hids.resize(k, Vec::new());
        for (i, r) in results.into_iter().enumerate() {
            let (mut tr, finished, fault) = r?;
            tr.hid = std::mem::take(&mut hids[i]);
            tr.next_hid = std::mem::take(&mut next_hids[i]);
            self.faults += u64::from(fault);
            if let Some(ret) = finished {
                self.last_return = ret;
                self.episodes += 1;
                ended.push(i);
            }
            out.push(tr);
        }
        if !ended.is_empty() {
            self.zero_state_rows(&ended)?;
        }
        Ok(out)
    }

    fn zero_state_rows(&mut self, rows: &[usize]) -> Result<()> {
        let n = self.slots.len();
        if n == 1 {
            self.state = None;
            return Ok(());
        }
        if let Some(s) = &self.state {
            let mut keep = vec![1f32; n];
            rows.iter().for_each(|&i| keep[i] = 0.0);
            let mask = Tensor::from_vec(keep, (n, 1), &Device::Cpu)?.to_dtype(s.dtype())?;
            self.state = Some(s.broadcast_mul(&mask)?);
        }
        Ok(())
    }

    /// Everything needed to continue: JSON (exact f64) plus the recurrent state tensor.
    pub fn save(&self, tensors: &mut HashMap<String, Tensor>) -> Value {
        if let Some(s) = &self.state {
            tensors.insert(POLICY_STATE.into(), s.clone());
        }
        let slots = self
            .slots
            .iter()
            .map(|s| SlotState {
                snapshot: s.env.snapshot(),
                obs: s.obs.clone(),
                ep_ret: s.ep_ret,
                fresh: s.fresh,
                reset_rng: RngState::of(&s.reset_rng),
                noise_rng: RngState::of(s.env.noise_rng()),
            })
            .collect();
        saved::to_json(&EnvsState {
            episodes: self.episodes,
            faults: self.faults,
            last_return: saved::finite(self.last_return),
            slots,
        })
    }

    /// Inverse of [`Envs::save`].
    pub fn restore(&mut self, v: &Value, tensors: &HashMap<String, Tensor>) -> Result<()> {
        let st: EnvsState = saved::parse(v, "envs")?;
        if st.slots.len() != self.slots.len() {
            return Err(Error::config(format!(
                "resume state holds {} environments but the run has num_envs = {}",
                st.slots.len(),
                self.slots.len()
            )));
        }
        for (slot, sv) in self.slots.iter_mut().zip(st.slots) {
            if sv.obs.len() != self.obs_dim {
                return Err(Error::config(format!(
                    "resume state: envs.slots.obs holds {} values but the task observes {}",
                    sv.obs.len(),
                    self.obs_dim
                )));
            }
            slot.env.restore(&sv.snapshot)?;
            slot.obs = sv.obs;
            slot.ep_ret = sv.ep_ret;
            slot.fresh = sv.fresh;
            slot.reset_rng = sv.reset_rng.rng("env reset")?;
            slot.env.set_noise_rng(sv.noise_rng.rng("obs noise")?);
        }
        self.episodes = st.episodes;
        self.faults = st.faults;
        self.last_return = st.last_return.unwrap_or(f64::NAN);
        self.state = tensors.get(POLICY_STATE).cloned();
        Ok(())
    }
}

/// Checkpoint name of the recurrent actor state of every environment.
const POLICY_STATE: &str = "loop.policy_state";

/// What [`Envs::save`] keeps of the environments (every field required).
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvsState {
    episodes: u64,
    faults: u64,
    /// Null before the first finished episode.
    #[serde(deserialize_with = "Option::deserialize")]
    last_return: Option<f64>,
    slots: Vec<SlotState>,
}

/// One environment mid-episode.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SlotState {
    /// The simulator's state ([`crate::envs::Env::snapshot`]).
    snapshot: Vec<f64>,
    obs: Vec<f64>,
    ep_ret: f64,
    /// `obs` opens an episode.
    fresh: bool,
    reset_rng: RngState,
    noise_rng: RngState,
}
