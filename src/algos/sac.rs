//! SAC (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications", arXiv 1812.05905):
//! twin Q critics with targets, a TanhGauss actor, automatic temperature α. Defaults are that
//! paper's Table 1: Adam 3e-4 for everything, batch 256, τ = 0.005, γ = 0.99, two hidden layers
//! of 256 ReLU, target entropy −dim(A). One update on a minibatch (s, a, r, s', d):
//!
//!   a', ℓ' = rsample π(·|s')                             (the current policy; SAC has no π')
//!   y = r + γ(1 − d)(min_j Q'_j(s', a') − α ℓ')
//!   L_Q = Σ_i mean[(Q_i(s, a) − y)²]                      (CleanRL / SpinningUp form, no ½)
//!   — critic step —
//!   ã, ℓ̃ = rsample π(·|s)
//!   L_π = mean[α ℓ̃ − min_i Q_i(s, ã)] + penalty(π)       (with the just-updated critics)
//!   L_α = −log α · mean(ℓ̃ + H̄)                           (softlearning's log-α form)
//!   — actor and α steps, then Q'_i ← (1 − τ)Q'_i + τQ_i every update —

use std::collections::HashMap;

use candle_core::{DType, Tensor, Var};
use candle_nn::{Init, VarMap};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};

use super::offpolicy::{
    ActorOptim, ActorState, LoopConfig, OffPolicyAgent, TwinCritic, backward_detached, check_finite,
    check_loop, check_lr, check_positive, check_unit, normal_tensor, restore_adam, restore_vars,
    rng_extra, rng_from_extra, save_adam, scalar, tanh_gauss, var_tensors,
};
use super::replay::Batch;
use super::{hard_copy, soft_update};
use crate::Result;
use crate::nets::layers::Activation;
use crate::nets::{Actor, Head, NetKind, NetsConfig, build_actor};
use crate::optim::Adam;
use crate::params::{seeded_var_builder, vars_with_prefix};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    pub gamma: f64,
    /// Polyak rate of the target critics (every update).
    pub tau: f64,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub alpha_lr: f64,
    /// Initial α (softlearning starts log α at 0, α = 1).
    pub initial_alpha: f64,
    pub auto_alpha: bool,
    /// Target entropy H̄ (None: −dim(A)).
    pub target_entropy: Option<f64>,
    pub critic_hidden: Vec<usize>,
    pub critic_activation: Activation,
    pub reward_scale: f64,
    pub batch_size: usize,
    pub buffer_size: usize,
    /// Environment steps before the first update.
    pub warmup_steps: u64,
    /// Uniform random actions for this many first steps (SpinningUp `start_steps`: 10000).
    pub random_steps: u64,
    /// Environment steps per gradient update (SAC: 1).
    pub env_steps_per_update: u64,
    /// Recurrent actor state (SmODE, LTC) in updates: `stored` starts the actor from the state
    /// the acting policy held at each replayed observation (R2D2's stored state), `zero` from
    /// the zero state for every sample (paper §3.1). docs/algorithms.md.
    pub actor_state: ActorState,
    /// With `stored`: re-run the current actor (no gradient) over up to this many preceding
    /// observations of the same episode, from the state stored at the first of them, to refresh
    /// the stale stored state (R2D2's burn-in; 0: use the stored state as it is).
    pub burn_in: usize,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            gamma: 0.99,
            tau: 0.005,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            initial_alpha: 1.0,
            auto_alpha: true,
            target_entropy: None,
            critic_hidden: vec![256, 256],
            critic_activation: Activation::Relu,
            reward_scale: 1.0,
            batch_size: 256,
            buffer_size: 1_000_000,
            warmup_steps: 10_000,
            random_steps: 10_000,
            env_steps_per_update: 1,
            actor_state: ActorState::Stored,
            burn_in: 0,
        }
    }
}

impl SacConfig {
    pub fn loop_config(&self) -> LoopConfig {
        LoopConfig {
            buffer_size: self.buffer_size,
            batch_size: self.batch_size,
            warmup_steps: self.warmup_steps,
            random_steps: self.random_steps,
            env_steps_per_update: self.env_steps_per_update,
            actor_state: self.actor_state,
            burn_in: self.burn_in,
        }
    }

    pub fn validate(&self) -> std::result::Result<(), String> {
        check_unit("sac.gamma", self.gamma)?;
        check_unit("sac.tau", self.tau)?;
        check_lr("sac.actor_lr", self.actor_lr)?;
        check_lr("sac.critic_lr", self.critic_lr)?;
        check_lr("sac.alpha_lr", self.alpha_lr)?;
        check_positive("sac.initial_alpha", self.initial_alpha)?;
        if let Some(h) = self.target_entropy {
            check_finite("sac.target_entropy", h)?;
        }
        crate::nets::check_sizes("sac.critic_hidden", &self.critic_hidden)?;
        check_positive("sac.reward_scale", self.reward_scale)?;
        check_loop("sac", &self.loop_config())
    }
}

/// Soft TD target y = r + γ(1 − d)(min_j Q'_j − α ℓ'). `q_next`: [2, B]; others [B].
pub fn soft_target(
    rew: &Tensor,
    done: &Tensor,
    gamma: f64,
    q_next: &Tensor,
    logp_next: &Tensor,
    alpha: f64,
) -> candle_core::Result<Tensor> {
    let v = (q_next.min(0)? - (logp_next * alpha)?)?;
    rew + ((done.affine(-1.0, 1.0)? * gamma)? * v)?
}

/// Σ_i mean[(Q_i − y)²] over the twin critics. `q`: [2, B], `y`: [B] (detached inside).
pub fn twin_mse(q: &Tensor, y: &Tensor) -> candle_core::Result<Tensor> {
    q.broadcast_sub(&y.detach().unsqueeze(0)?)?
        .sqr()?
        .mean(1)?
        .sum_all()
}

pub const METRICS: &[&str] = &[
    "critic_loss",
    "q_mean",
    "actor_loss",
    "alpha",
    "entropy",
    "penalty",
];

pub struct Sac {
    pub cfg: SacConfig,
    pub actor: Box<dyn Actor>,
    critic: TwinCritic,
    critic_target: TwinCritic,
    log_alpha: Var,
    pub vars: VarMap,
    actor_opt: ActorOptim,
    critic_opt: Adam,
    alpha_opt: Adam,
    target_entropy: f64,
    act_dim: usize,
    rng: ChaCha12Rng,
}

impl Sac {
    pub fn new(
        cfg: &SacConfig,
        net: NetKind,
        nets: &NetsConfig,
        obs_dim: usize,
        act_dim: usize,
        seed: u64,
        noise_seed: u64,
    ) -> Result<Self> {
        let vars = VarMap::new();
        let vb = seeded_var_builder(&vars, seed, DType::F32);
        let actor = build_actor(net, nets, obs_dim, act_dim, Head::Gaussian, vb.pp("actor"))?;
        let (h, a) = (&cfg.critic_hidden, cfg.critic_activation);
        let critic = TwinCritic::new(obs_dim + act_dim, h, 1, a, vb.pp("critic"))?;
        let critic_target = TwinCritic::new(obs_dim + act_dim, h, 1, a, vb.pp("critic_target"))?;
        hard_copy(&vars, "critic.", "critic_target.")?;
        vb.get_with_hints(1, "log_alpha", Init::Const(cfg.initial_alpha.ln()))?;
        let log_alpha = vars_with_prefix(&vars, "log_alpha")
            .pop()
            .expect("just created")
            .1;
        let actor_opt = ActorOptim::new(&vars, net, nets, cfg.actor_lr)?;
        let critic_opt = Adam::new(vars_with_prefix(&vars, "critic."), cfg.critic_lr)?;
        let alpha_opt = Adam::new(vars_with_prefix(&vars, "log_alpha"), cfg.alpha_lr)?;
        Ok(Sac {
            cfg: cfg.clone(),
            actor,
            critic,
            critic_target,
            log_alpha,
            vars,
            actor_opt,
            critic_opt,
            alpha_opt,
            target_entropy: cfg.target_entropy.unwrap_or(-(act_dim as f64)),
            act_dim,
            rng: ChaCha12Rng::seed_from_u64(noise_seed),
        })
    }

    fn alpha(&self) -> candle_core::Result<f64> {
        Ok(scalar(&self.log_alpha.as_tensor().squeeze(0)?)?.exp())
    }

    pub fn update(&mut self, b: &Batch) -> Result<Vec<f64>> {
        let c = &self.cfg;
        let n = b.obs.dim(0)?;
        let alpha = self.alpha()?;
        let rew = (&b.rew * c.reward_scale)?;

        // Critic step.
        let next = self.actor.forward(&b.next_obs, b.next_hid.as_ref(), false)?;
        let eps = normal_tensor(&mut self.rng, &[n, self.act_dim])?;
        let (a_next, logp_next) = tanh_gauss(&next.params, &eps)?;
        let q_next = self.critic_target.q(&b.next_obs, &a_next, true)?;
        let y = soft_target(&rew, &b.done, c.gamma, &q_next, &logp_next, alpha)?.detach();
        let q = self.critic.q(&b.obs, &b.act, false)?;
        let loss_q = twin_mse(&q, &y)?;
        self.critic_opt
            .step(&backward_detached(&loss_q, &self.vars)?)?;

        // Actor and α with the updated critics.
        let pi = self.actor.forward(&b.obs, b.hid.as_ref(), true)?;
        let eps = normal_tensor(&mut self.rng, &[n, self.act_dim])?;
        let (a_new, logp) = tanh_gauss(&pi.params, &eps)?;
        let q_min = self.critic.q(&b.obs, &a_new, true)?.min(0)?;
        let objective = ((&logp * alpha)? - q_min)?.mean_all()?;
        let loss_pi = (&objective + &pi.penalty)?;
        let ent_gap = (logp.detach() + self.target_entropy)?.mean_all()?;
        let loss_alpha = (self.log_alpha.as_tensor().squeeze(0)? * ent_gap)?.neg()?;
        let grads = backward_detached(&(&loss_pi + loss_alpha)?, &self.vars)?;
        self.actor_opt.step(&grads)?;
        if c.auto_alpha {
            self.alpha_opt.step(&grads)?;
        }
        soft_update(&self.vars, "critic.", "critic_target.", c.tau)?;
        Ok(vec![
            scalar(&loss_q)?,
            scalar(&q.get(0)?.mean_all()?)?,
            scalar(&objective)?,
            alpha,
            -scalar(&logp.mean_all()?)?,
            scalar(&pi.penalty)?,
        ])
    }
}

impl OffPolicyAgent for Sac {
    fn actor(&self) -> &dyn Actor {
        self.actor.as_ref()
    }
    fn metric_names(&self) -> &'static [&'static str] {
        METRICS
    }
    fn update(&mut self, batch: &Batch) -> Result<Vec<f64>> {
        Sac::update(self, batch)
    }
    fn tensors(&self) -> candle_core::Result<HashMap<String, Tensor>> {
        let mut out = var_tensors(&self.vars);
        self.actor_opt.save_into(&mut out)?;
        save_adam("opt.critic.", &self.critic_opt, &mut out)?;
        save_adam("opt.alpha.", &self.alpha_opt, &mut out)?;
        Ok(out)
    }
    fn extra_state(&self) -> serde_json::Value {
        rng_extra(&self.rng, serde_json::json!({}))
    }
    fn restore(&mut self, t: &HashMap<String, Tensor>, extra: &serde_json::Value) -> Result<()> {
        restore_vars(&self.vars, t)?;
        self.actor_opt.restore(t)?;
        restore_adam("opt.critic.", &mut self.critic_opt, t)?;
        restore_adam("opt.alpha.", &mut self.alpha_opt, t)?;
        self.rng = rng_from_extra(extra)?;
        Ok(())
    }
}
