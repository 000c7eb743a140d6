//! INFADP (GOPS `gops/algorithm/infadp.py`; Li 2023, "Reinforcement Learning for Sequential
//! Decision and Optimal Control"): model-based actor-critic with a state-value critic V(s) and a
//! deterministic actor, trained through a differentiable model of the task.
//!
//! From a replayed state s_0 the *current* policy is rolled through the model for N steps:
//!   a_k = π(o_k),  (s_{k+1}, r_k, d_{k+1}) = f(s_k, a_k),
//!   G = Σ_{k<N} γ^k r_k + (1 − d_N) γ^N V'(o_N)      (rewards after a done are masked)
//! Policy evaluation (critic):   L_V = mean[(V(o_0) − stopgrad(G))²]
//! (with `value_input: obs_and_actor_state`, V(o, h) reads the recurrent actor's state too:
//! V(o_0, h_0) with the stored h_0, and V'(o_N, h_N) with the state the rollout left)
//! Policy improvement (actor):   L_π = −mean[G] + penalty(π)   (gradients through f and V')
//! The two updates alternate (pev_step = pim_step = 1), and only the network just stepped is
//! softly copied to its target (only V' is used).

use std::collections::HashMap;

use candle_core::{DType, Module, Tensor};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;

use super::caps::{self, CapsConfig};
use super::metrics::Metrics;
use super::offpolicy::{ActorOptim, OffPolicyAgent, agent_tensors, restore_agent_tensors};
use super::replay::Batch;
use super::saved::{self, RngState};
use super::settings::{ActorState, LoopConfig};
use super::vars::{hard_copy, scalar, soft_update};
use crate::envs::{Model, NoiseSpec};
use crate::nets::layers::{Activation, Trunk, linear};
use crate::nets::{Actor, Head, NetKind, NetsConfig, build_actor};
use crate::optim::Adam;
use crate::params::{seeded_var_builder, vars_with_prefix};
use crate::{Error, Result};
use twin::Twin;
pub use twin::check_loop_noise;

mod twin;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct InfadpConfig {
    pub gamma: f64,
    /// Soft target update rate (paper Table 8 and GOPS' LQ example: 0.2).
    pub tau: f64,
    /// Model rollout length N, the paper's "prediction step".
    pub forward_step: usize,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub critic_hidden: Vec<usize>,
    pub critic_activation: Activation,
    pub batch_size: usize,
    pub buffer_size: usize,
    /// Environment steps collected before the first update (GOPS `buffer_warm_size`).
    pub warmup_steps: u64,
    /// Environment steps per gradient step (GOPS `sample_batch_size`).
    pub env_steps_per_update: u64,
    /// Std of the Gaussian exploration noise on the normalised action.
    pub explore_std: f64,
    /// Recurrent actor state inside the model rollout: `carry` it from model step to model step
    /// (starting at zero; the default), so the rollout sees the filter dynamics the deployed
    /// policy has; `stored`: carry it from the state the acting policy held at o_0, which the
    /// replay buffer stores with each transition (R2D2's stored state), so the rollout starts
    /// where the deployed policy's memory was; or `zero` at every call (paper §3.1: zero for
    /// every sample in training).
    pub rollout_state: RolloutState,
    /// Observation noise inside the model rollout: `false` (GOPS) adds noise only to o_0 (the
    /// replayed observation, noisy as the environment gave it); `true` (default) adds the run's noise kind
    /// and level to every predicted observation o_1..o_N as well, the policy's and V'(o_N)'s
    /// input alike (paper §4.2: "noise is added to all states"). Only then does the objective
    /// credit a filtering actor for the noise it removes, not only charge it for its lag.
    pub rollout_noise: bool,
    /// With `rollout_state: carry`: calls of the actor on o_0 (no gradient) before the rollout,
    /// so the rollout starts from the hidden state a deployed policy would hold after seeing o_0
    /// for a while, instead of from zero.
    pub burn_in: usize,
    /// What the critic reads: `obs` (GOPS: V(o)) or `obs_and_actor_state`, V(o, h) with the
    /// recurrent actor's state h beside the observation. For a recurrent policy the closed
    /// loop's state is (s, h), so V(o) at the rollout's end values every memory state alike: a
    /// memory that keeps the loop oscillating past step N is never charged for it. V(o, h) is
    /// learned from the stored states at o_0, so it needs `rollout_state: stored`. A stateless
    /// actor has no h, and both read the same.
    pub value_input: ValueInput,
    /// λ_L, weight on the closed-loop noise response L_loop (0: off, the paper and GOPS): the
    /// mean distance of each actor step's rollout actions to those of a twin rollout from the
    /// same s_0 and actor state that sees noise-free observations ([`twin`]; a memory's gain is
    /// charged through the loop, which CAPS' one-step terms miss). Left out of config.yaml at 0.
    #[serde(skip_serializing_if = "twin::is_zero")]
    pub loop_noise_penalty: f64,
    /// Clip each network's global gradient norm to this value (None: no clipping, as GOPS).
    pub max_grad_norm: Option<f64>,
    /// Learning-rate schedule over the run: `constant` (GOPS) or `linear` decay to zero.
    pub lr_schedule: LrSchedule,
    /// Fraction of the run over which the actor's penalty (SmODE's λ1/λ2 terms, eq. 16) ramps
    /// linearly from 0 to full weight. 0 (default) is the paper: full weight from the first
    /// update. On the vehicle task Table 8's λ1 closes every synapse of a seed's second ODE layer
    /// within the first 500 updates, before the return has shaped the policy, and that policy
    /// never recovers (docs/results/table1.md); a ramp lets the return act first (measured: no
    /// collapse, but rougher policies than without it).
    pub penalty_warmup: f64,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RolloutState {
    Zero,
    Carry,
    Stored,
}

impl RolloutState {
    /// The actor's state goes on from model step to model step.
    fn carries(self) -> bool {
        match self {
            RolloutState::Zero => false,
            RolloutState::Carry | RolloutState::Stored => true,
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ValueInput {
    Obs,
    ObsAndActorState,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    Constant,
    Linear,
}

impl LrSchedule {
    /// Learning-rate multiplier at `progress` ∈ [0, 1] of the run.
    pub fn factor(&self, progress: f64) -> f64 {
        match self {
            LrSchedule::Constant => 1.0,
            LrSchedule::Linear => (1.0 - progress).max(0.0),
        }
    }
}

impl Default for InfadpConfig {
    fn default() -> Self {
        // Paper Table 8 where it gives a value; the rest from GOPS' INFADP examples.
        InfadpConfig {
            gamma: 0.99,
            tau: 0.2,
            forward_step: 10,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            critic_hidden: vec![64, 64],
            critic_activation: Activation::Gelu,
            batch_size: 64,
            buffer_size: 100_000,
            warmup_steps: 1000,
            env_steps_per_update: 8,
            explore_std: 0.2,
            // State-consistent training (docs/results/smode-readings.md); `preset: literal`
            // restores the paper's zero state and GOPS' noise on o_0 only.
            rollout_state: RolloutState::Carry,
            rollout_noise: true,
            burn_in: 0,
            value_input: ValueInput::Obs,
            loop_noise_penalty: 0.0,
            max_grad_norm: None,
            lr_schedule: LrSchedule::Constant,
            penalty_warmup: 0.0,
        }
    }
}

impl InfadpConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        let unit = |n: &str, v: f64| {
            if v.is_finite() && (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("infadp.{n} must be in [0, 1] (got {v})"))
            }
        };
        unit("gamma", self.gamma)?;
        unit("tau", self.tau)?;
        unit("penalty_warmup", self.penalty_warmup)?;
        for (n, v) in [("actor_lr", self.actor_lr), ("critic_lr", self.critic_lr)] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(format!("infadp.{n} must be in (0, 1) (got {v})"));
            }
        }
        if !(self.explore_std.is_finite() && self.explore_std >= 0.0) {
            return Err(format!(
                "infadp.explore_std must be >= 0 (got {})",
                self.explore_std
            ));
        }
        if let Some(g) = self.max_grad_norm {
            if !(g.is_finite() && g > 0.0) {
                return Err(format!("infadp.max_grad_norm must be > 0 (got {g})"));
            }
        }
        if self.burn_in > 0 && self.rollout_state == RolloutState::Stored {
            return Err(
                "infadp.burn_in applies to infadp.rollout_state: carry (calls on o_0 from the zero state); set burn_in: 0 with rollout_state: stored, which starts from the stored state".to_string(),
            );
        }
        if self.value_input == ValueInput::ObsAndActorState
            && self.rollout_state != RolloutState::Stored
        {
            return Err(
                "infadp.value_input: obs_and_actor_state learns V(o, h) from the states the replay buffer stores; set infadp.rollout_state: stored".to_string(),
            );
        }
        if !(self.loop_noise_penalty.is_finite() && self.loop_noise_penalty >= 0.0) {
            return Err(format!(
                "infadp.loop_noise_penalty must be a finite number >= 0 (got {}); 0 turns it off",
                self.loop_noise_penalty
            ));
        }
        if self.burn_in > 1000 {
            return Err(format!(
                "infadp.burn_in must be at most 1000 (got {})",
                self.burn_in
            ));
        }
        if self.forward_step == 0 || self.forward_step > 1000 {
            return Err(format!(
                "infadp.forward_step must be between 1 and 1000 (got {})",
                self.forward_step
            ));
        }
        if self.batch_size == 0 || self.batch_size > 1 << 20 {
            return Err(format!(
                "infadp.batch_size must be between 1 and 1048576 (got {})",
                self.batch_size
            ));
        }
        if self.buffer_size == 0 || self.buffer_size > 50_000_000 {
            return Err(format!(
                "infadp.buffer_size must be between 1 and 5e7 (got {})",
                self.buffer_size
            ));
        }
        if self.env_steps_per_update == 0 {
            return Err("infadp.env_steps_per_update must be at least 1".into());
        }
        crate::nets::check_sizes("infadp.critic_hidden", &self.critic_hidden)
    }
}

/// A state-value MLP V(o), or V(o, h) when it is built with `state_dim` > 0.
struct ValueNet {
    trunk: Trunk,
    out: candle_nn::Linear,
    state_dim: usize,
}

impl ValueNet {
    fn new(
        obs_dim: usize,
        state_dim: usize,
        hidden: &[usize],
        act: Activation,
        vb: candle_nn::VarBuilder,
    ) -> candle_core::Result<Self> {
        let input = obs_dim + state_dim;
        let trunk = Trunk::new(input, hidden, act, vb.pp("trunk"))?;
        let out = linear(hidden.last().copied().unwrap_or(input), 1, vb.pp("out"))?;
        Ok(ValueNet {
            trunk,
            out,
            state_dim,
        })
    }
    /// V [B] at observations `obs` [B, obs_dim] and, for V(o, h), actor states `h`
    /// [B, state_dim].
    fn forward(&self, obs: &Tensor, h: Option<&Tensor>) -> candle_core::Result<Tensor> {
        let input = match (self.state_dim, h) {
            (0, _) => obs.clone(),
            (_, Some(h)) => Tensor::cat(&[obs, h], 1)?,
            (_, None) => candle_core::bail!(
                "V(o, h) needs the actor's state; the batch carries none (rollout_state: stored stores it)"
            ),
        };
        self.out.forward(&self.trunk.forward(&input)?)?.squeeze(1)
    }
}

pub struct Infadp {
    pub cfg: InfadpConfig,
    pub actor: Box<dyn Actor>,
    critic: ValueNet,
    critic_target: ValueNet,
    /// All variables: `actor.*`, `critic.*`, `critic_target.*`.
    pub vars: VarMap,
    actor_opt: ActorOptim,
    critic_opt: Adam,
    model: Box<dyn Model>,
    /// The run's observation noise, drawn on predicted observations when `rollout_noise`.
    noise: NoiseSpec,
    /// Generator of that noise (saved for resume).
    rng: ChaCha12Rng,
    iteration: u64,
    /// Weight on the actor's penalty now, from `penalty_warmup` and the run's progress.
    penalty_scale: f64,
    /// CAPS' smoothness terms on the actor loss (off by default).
    caps: CapsConfig,
}

/// One model rollout: the return and what the actor's first step produced.
struct Rollout {
    /// G [B].
    g: Tensor,
    /// The actor's penalty at o_0.
    penalty: Tensor,
    /// The recurrent state the actor started from at o_0 (None: zero), its output there and
    /// the state it left.
    start_state: Option<Tensor>,
    first_params: Tensor,
    first_state: Option<Tensor>,
    /// L_loop, when the twin ran.
    loop_noise: Option<Tensor>,
}

/// What one INFADP update reports, in its progress.csv column order. Critic and actor steps
/// alternate, so each update computes only its own half (the other is NaN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InfadpMetrics {
    /// L_V (policy evaluation steps).
    pub critic_loss: f64,
    /// −mean[G] (policy improvement steps, without the penalty).
    pub actor_loss: f64,
    /// The actor's penalty at o_0, before its warm-up weight.
    pub penalty: f64,
    /// CAPS' L_T and L_S, unweighted (columns only when CAPS is on).
    pub caps_temporal: f64,
    pub caps_spatial: f64,
    /// L_loop, unweighted (column only when `loop_noise_penalty` > 0).
    pub loop_noise: f64,
}

impl InfadpMetrics {
    pub const UNSET: InfadpMetrics = InfadpMetrics {
        critic_loss: f64::NAN,
        actor_loss: f64::NAN,
        penalty: f64::NAN,
        caps_temporal: f64::NAN,
        caps_spatial: f64::NAN,
        loop_noise: f64::NAN,
    };

    /// The columns of a run whose `loop_noise_penalty` is `lambda` (`loop_noise` only when on;
    /// CAPS' columns are added after these).
    pub fn named(&self, loop_noise_penalty: f64) -> Metrics {
        let m = Metrics::new(vec![
            ("critic_loss", self.critic_loss),
            ("actor_loss", self.actor_loss),
            ("penalty", self.penalty),
        ]);
        if loop_noise_penalty > 0.0 {
            m.with("loop_noise", self.loop_noise)
        } else {
            m
        }
    }
}

/// INFADP's non-tensor resume state: the update counter (which of the alternating steps is
/// next) and the generator of the rollout noise.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct InfadpState {
    iteration: u64,
    rng: RngState,
}

impl Infadp {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        cfg: &InfadpConfig,
        net: NetKind,
        nets: &NetsConfig,
        obs_dim: usize,
        act_dim: usize,
        model: Box<dyn Model>,
        noise: &NoiseSpec,
        seed: u64,
        noise_seed: u64,
    ) -> Result<Self> {
        let filtered = model.filters_observations();
        check_loop_noise(cfg.loop_noise_penalty, noise.level, filtered).map_err(Error::config)?;
        let vars = VarMap::new();
        let vb = seeded_var_builder(&vars, seed, DType::F32);
        let actor = build_actor(
            net,
            nets,
            obs_dim,
            act_dim,
            Head::Deterministic,
            vb.pp("actor"),
        )?;
        let value_state_dim = match cfg.value_input {
            ValueInput::Obs => 0,
            ValueInput::ObsAndActorState => actor.state_dim(),
        };
        let critic = ValueNet::new(
            obs_dim,
            value_state_dim,
            &cfg.critic_hidden,
            cfg.critic_activation,
            vb.pp("critic"),
        )?;
        let critic_target = ValueNet::new(
            obs_dim,
            value_state_dim,
            &cfg.critic_hidden,
            cfg.critic_activation,
            vb.pp("critic_target"),
        )?;
        hard_copy(&vars, "critic.", "critic_target.")?;
        // The same actor optimiser set-up as the model-free algorithms (LipsNet's K network at
        // nets.lipsnet.k_lr).
        let mut actor_opt = ActorOptim::new(&vars, net, nets, cfg.actor_lr)?;
        let mut critic_opt = Adam::new(vars_with_prefix(&vars, "critic."), cfg.critic_lr)?;
        actor_opt.set_max_grad_norm(cfg.max_grad_norm);
        critic_opt.max_grad_norm = cfg.max_grad_norm;
        Ok(Infadp {
            cfg: cfg.clone(),
            actor,
            critic,
            critic_target,
            vars,
            actor_opt,
            critic_opt,
            model,
            noise: noise.clone(),
            rng: ChaCha12Rng::seed_from_u64(noise_seed),
            iteration: 0,
            penalty_scale: cfg.penalty_scale(0.0),
            caps: CapsConfig::default(),
        })
    }

    /// The N-step model return G from true states `s0` whose observations are `o0`, the actor
    /// starting from `hid` (the stored state at o_0) under `rollout_state: stored`. With `twin`,
    /// also L_loop against the noise-free twin rollout (`loop_noise_penalty`).
    fn rollout(
        &mut self,
        s0: &Tensor,
        o0: &Tensor,
        hid: Option<&Tensor>,
        twin: bool,
    ) -> candle_core::Result<Rollout> {
        let b = s0.dim(0)?;
        let dev = s0.device();
        let mut state = s0.clone();
        let mut obs = o0.clone();
        let mut alive = Tensor::ones(b, DType::F32, dev)?;
        let mut ret = Tensor::zeros(b, DType::F32, dev)?;
        let mut penalty = Tensor::zeros((), DType::F32, dev)?;
        let mut discount = 1.0;
        let mut actor_state: Option<Tensor> = match self.cfg.rollout_state {
            RolloutState::Stored => hid.map(|h| h.detach()),
            RolloutState::Zero | RolloutState::Carry => None,
        };
        if self.cfg.rollout_state == RolloutState::Carry {
            for _ in 0..self.cfg.burn_in {
                let out = self
                    .actor
                    .forward(&obs.detach(), actor_state.as_ref(), false)?;
                actor_state = out.state.map(|s| s.detach());
            }
        }
        let start_state = actor_state.clone();
        let mut first = None;
        let mut clean = match twin {
            true => Some(Twin::new(&*self.model, s0, start_state.clone())?),
            false => None,
        };
        for k in 0..self.cfg.forward_step {
            // Under `zero` every call starts from the zero state (paper §3.1).
            let out = self.actor.forward(&obs, actor_state.as_ref(), k == 0)?;
            if k == 0 {
                penalty = out.penalty.clone();
                first = Some((out.params.clone(), out.state.clone()));
            }
            if let Some(c) = clean.as_mut() {
                let carry = self.cfg.rollout_state.carries();
                c.step(&*self.actor, &*self.model, &out.params, &alive, carry)?;
            }
            if self.cfg.rollout_state.carries() {
                actor_state = out.state;
            }
            let st = self.model.step(&state, &out.params)?;
            ret = (ret + ((&st.reward * &alive)? * discount)?)?;
            // MaskAtDone: after a terminal step the state is frozen and rewards are zero.
            alive = (&alive * (1.0 - &st.done)?)?;
            state = st.state;
            obs = self.model.observe(&state)?;
            if self.cfg.rollout_noise && self.noise.level > 0.0 {
                let noise = self.noise_like(&obs)?;
                obs = (obs + noise)?;
            }
            // A training-mode observation filter sees the noisy observation (identity without).
            (state, obs) = self.model.filter_observation(&state, obs)?;
            discount *= self.cfg.gamma;
        }
        let v_end = self.critic_target.forward(&obs, actor_state.as_ref())?;
        let g = (ret + ((v_end * alive)? * discount)?)?;
        let (first_params, first_state) = first.expect("forward_step >= 1 (validated)");
        let loop_noise = match clean {
            Some(c) => Some(c.loop_noise(self.cfg.forward_step)?),
            None => None,
        };
        Ok(Rollout {
            g,
            penalty,
            start_state,
            first_params,
            first_state,
            loop_noise,
        })
    }

    /// A tensor of the run's observation noise in the shape of `obs` (constant: no gradient),
    /// zero on the model's clean observation tail.
    fn noise_like(&mut self, obs: &Tensor) -> candle_core::Result<Tensor> {
        let mut v = vec![0.0f64; obs.elem_count()];
        let cols = obs.dim(1)?;
        let tail = self.model.clean_obs_tail();
        if tail == 0 {
            self.noise.add(&mut v, &mut self.rng);
        } else {
            for row in v.chunks_mut(cols) {
                self.noise
                    .add(&mut row[..cols.saturating_sub(tail)], &mut self.rng);
            }
        }
        Tensor::from_vec(v, obs.shape(), obs.device())?.to_dtype(obs.dtype())
    }

    /// Scale both learning rates by the schedule, and the penalty by its warm-up, at
    /// `progress` ∈ [0, 1] of the run.
    pub fn set_progress(&mut self, progress: f64) {
        let f = self.cfg.lr_schedule.factor(progress);
        self.actor_opt.scale_lr(f);
        self.critic_opt.lr = self.cfg.critic_lr * f;
        self.penalty_scale = self.cfg.penalty_scale(progress);
    }

    /// The same agent with CAPS' terms on its actor loss.
    pub fn with_caps(mut self, caps: CapsConfig) -> Self {
        self.caps = caps;
        self
    }

    pub fn update(&mut self, batch: &Batch) -> Result<InfadpMetrics> {
        let pev = self.iteration % 2 == 0;
        self.iteration += 1;
        if pev {
            let g = self
                .rollout(&batch.state, &batch.obs, batch.hid.as_ref(), false)?
                .g;
            let v = self.critic.forward(&batch.obs, batch.hid.as_ref())?;
            let loss = (v - g.detach())?.sqr()?.mean_all()?;
            let grads = loss.backward()?;
            self.critic_opt.step(&grads)?;
            soft_update(&self.vars, "critic.", "critic_target.", self.cfg.tau)?;
            Ok(InfadpMetrics {
                critic_loss: scalar(&loss)?,
                ..InfadpMetrics::UNSET
            })
        } else {
            let twin = self.cfg.loop_noise_penalty > 0.0;
            let r = self.rollout(&batch.state, &batch.obs, batch.hid.as_ref(), twin)?;
            let objective = r.g.mean_all()?.neg()?;
            let mut m = InfadpMetrics {
                actor_loss: scalar(&objective)?,
                penalty: scalar(&r.penalty)?,
                ..InfadpMetrics::UNSET
            };
            let mut actor_loss = (&objective + (&r.penalty * self.penalty_scale)?)?;
            if let Some(l) = &r.loop_noise {
                m.loop_noise = scalar(l)?;
                actor_loss = (actor_loss + (l * self.cfg.loop_noise_penalty)?)?;
            }
            // CAPS' s_t is the replayed o_0 and s_{t+1} the replayed next observation, as in
            // the model-free algorithms; the actor state is the rollout's at o_0.
            let (loss, c) = caps::add_caps(
                &self.caps,
                actor_loss,
                &*self.actor,
                &batch.obs,
                r.start_state.as_ref(),
                (&r.first_params, r.first_state.as_ref()),
                &batch.next_obs,
                batch.prev.as_ref(),
                &mut self.rng,
            )?;
            (m.caps_temporal, m.caps_spatial) = c;
            let grads = loss.backward()?;
            self.actor_opt.step(&grads)?;
            Ok(m)
        }
    }
}

/// INFADP learns from a replay buffer of true states, so the shared loop trains it: it acts with
/// the deterministic policy plus N(0, explore_std²), stores the true state beside each
/// observation, and follows the learning-rate schedule over the run.
impl OffPolicyAgent for Infadp {
    fn actor(&self) -> &dyn Actor {
        self.actor.as_ref()
    }
    fn needs_previous(&self) -> bool {
        self.caps.needs_previous()
    }
    fn metric_columns(&self) -> Metrics {
        caps::with_columns(
            &self.caps,
            InfadpMetrics::UNSET.named(self.cfg.loop_noise_penalty),
            f64::NAN,
            f64::NAN,
        )
    }
    fn update(&mut self, batch: &Batch) -> Result<Metrics> {
        let m = Infadp::update(self, batch)?;
        Ok(caps::with_columns(
            &self.caps,
            m.named(self.cfg.loop_noise_penalty),
            m.caps_temporal,
            m.caps_spatial,
        ))
    }
    fn tensors(&self) -> candle_core::Result<HashMap<String, Tensor>> {
        agent_tensors(&self.vars, &self.actor_opt, &self.critic_opt)
    }
    fn explore_std(&self) -> f64 {
        self.cfg.explore_std
    }
    fn set_progress(&mut self, progress: f64) {
        Infadp::set_progress(self, progress)
    }
    fn needs_true_state(&self) -> bool {
        true
    }
    fn extra_state(&self) -> serde_json::Value {
        saved::to_json(&InfadpState {
            iteration: self.iteration,
            rng: RngState::of(&self.rng),
        })
    }
    fn restore(&mut self, t: &HashMap<String, Tensor>, extra: &serde_json::Value) -> Result<()> {
        restore_agent_tensors(t, &self.vars, &mut self.actor_opt, &mut self.critic_opt)?;
        let s: InfadpState = saved::parse(extra, "agent")?;
        self.iteration = s.iteration;
        self.rng = s.rng.rng("update noise")?;
        Ok(())
    }
}

impl InfadpConfig {
    /// Weight on the actor's penalty at `progress` ∈ [0, 1] of the run: a linear ramp from 0 to 1
    /// over the first `penalty_warmup` of it (1 throughout when it is 0).
    pub fn penalty_scale(&self, progress: f64) -> f64 {
        if self.penalty_warmup > 0.0 {
            (progress / self.penalty_warmup).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    pub fn loop_config(&self) -> LoopConfig {
        LoopConfig {
            buffer_size: self.buffer_size,
            batch_size: self.batch_size,
            warmup_steps: self.warmup_steps,
            // INFADP acts with its own (initially random) policy from the first step.
            random_steps: 0,
            env_steps_per_update: self.env_steps_per_update,
            // INFADP's rollout has its own state protocol (`rollout_state`); the buffer stores
            // the acting policy's state only for `stored`, which starts the rollout from it.
            actor_state: match self.rollout_state {
                RolloutState::Stored => ActorState::Stored,
                RolloutState::Zero | RolloutState::Carry => ActorState::Zero,
            },
            burn_in: 0,
        }
    }
}

#[cfg(test)]
mod tests;
