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

use super::vars::{hard_copy, scalar, soft_update};
use crate::envs::{Model, NoiseSpec};
use crate::nets::layers::{Activation, Trunk, linear};
use crate::nets::{Actor, Head, NetKind, NetsConfig, build_actor};
use crate::optim::Adam;
use crate::params::{seeded_var_builder, vars_with_prefix};
use crate::{Error, Result};
pub use config::{InfadpConfig, LrSchedule, RolloutState, ValueInput};
use twin::Twin;
pub use twin::check_loop_noise;

mod config;
mod twin;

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
    /// L_loop and L_motion, when the twin ran.
    twin: Option<twin::TwinTerms>,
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
    /// L_motion, unweighted (column only when `loop_motion_penalty` > 0).
    pub loop_motion: f64,
}

impl InfadpMetrics {
    pub const UNSET: InfadpMetrics = InfadpMetrics {
        critic_loss: f64::NAN,
        actor_loss: f64::NAN,
        penalty: f64::NAN,
        caps_temporal: f64::NAN,
        caps_spatial: f64::NAN,
        loop_noise: f64::NAN,
        loop_motion: f64::NAN,
    };

    /// The columns of a run with these loop penalties (each loop column only when its penalty
    /// is on; CAPS' columns are added after these).
    pub fn named(&self, cfg: &InfadpConfig) -> Metrics {
        let mut m = Metrics::new(vec![
            ("critic_loss", self.critic_loss),
            ("actor_loss", self.actor_loss),
            ("penalty", self.penalty),
        ]);
        if cfg.loop_noise_penalty > 0.0 {
            m = m.with("loop_noise", self.loop_noise);
        }
        if cfg.loop_motion_penalty > 0.0 {
            m = m.with("loop_motion", self.loop_motion);
        }
        m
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
        check_loop_noise(
            cfg.loop_noise_penalty,
            cfg.loop_motion_penalty,
            noise.level,
            filtered,
        )
        .map_err(Error::config)?;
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
        let twin = match clean {
            Some(c) => Some(c.terms(self.cfg.forward_step)?),
            None => None,
        };
        Ok(Rollout {
            g,
            penalty,
            start_state,
            first_params,
            first_state,
            twin,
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
        let pev = self.iteration.is_multiple_of(2);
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
            let twin = self.cfg.loop_noise_penalty > 0.0 || self.cfg.loop_motion_penalty > 0.0;
            let r = self.rollout(&batch.state, &batch.obs, batch.hid.as_ref(), twin)?;
            let objective = r.g.mean_all()?.neg()?;
            let mut m = InfadpMetrics {
                actor_loss: scalar(&objective)?,
                penalty: scalar(&r.penalty)?,
                ..InfadpMetrics::UNSET
            };
            let mut actor_loss = (&objective + (&r.penalty * self.penalty_scale)?)?;
            if let Some(t) = &r.twin {
                (m.loop_noise, m.loop_motion) = (scalar(&t.loop_noise)?, scalar(&t.loop_motion)?);
                let terms = ((&t.loop_noise * self.cfg.loop_noise_penalty)?
                    + (&t.loop_motion * self.cfg.loop_motion_penalty)?)?;
                actor_loss = (actor_loss + terms)?;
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
            InfadpMetrics::UNSET.named(&self.cfg),
            f64::NAN,
            f64::NAN,
        )
    }
    fn update(&mut self, batch: &Batch) -> Result<Metrics> {
        let m = Infadp::update(self, batch)?;
        Ok(caps::with_columns(
            &self.caps,
            m.named(&self.cfg),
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

#[cfg(test)]
mod tests;
