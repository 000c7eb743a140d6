//! TD3 (Fujimoto, van Hoof, Meger 2018, "Addressing Function Approximation Error in
//! Actor-Critic Methods"): a deterministic actor (tanh head), twin Q critics, target policy
//! smoothing, delayed policy updates. One update on a minibatch (s, a, r, s', d):
//!
//!   a' = clip(π'(s') + clip(N(0, σ_s²), −c, c), −1, 1)   (σ_s = 0.2, c = 0.5)
//!   y = r + γ(1 − d) min_j Q'_j(s', a')
//!   L_Q = Σ_i mean[(Q_i(s, a) − y)²]                      — critic step every update —
//!   every `policy_delay` (2) updates:
//!     L_π = −mean[Q_1(s, π(s))] + penalty(π)             — actor step (updated critics) —
//!     π' ← (1 − τ)π' + τπ,  Q'_i ← (1 − τ)Q'_i + τQ_i     (the paper's schedule; GOPS instead
//!                                                        soft-updates every iteration)
//!
//! Exploration adds N(0, 0.1²) to the deterministic action and clips to [−1, 1]. Defaults: the
//! brief's paper values lr 3e-4 (the paper used 1e-3 with batch 100 and 400-300 layers; 3e-4
//! and batch 256 are the authors' later repository values), τ = 0.005, two hidden layers of 256
//! ReLU.

use std::collections::HashMap;

use candle_core::{DType, Tensor};
use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};

use super::offpolicy::{
    ActorOptim, ActorState, LoopConfig, OffPolicyAgent, TwinCritic, backward_detached, check_loop, check_lr,
    check_nonneg, check_positive, check_unit, normal_tensor, restore_adam, restore_vars, rng_extra,
    rng_from_extra, save_adam, scalar, u64_from_extra, var_tensors,
};
use super::replay::Batch;
use super::sac::twin_mse;
use super::{hard_copy, soft_update};
use crate::Result;
use crate::nets::layers::Activation;
use crate::nets::{Actor, Head, NetKind, NetsConfig, build_actor};
use crate::optim::Adam;
use crate::params::{seeded_var_builder, vars_with_prefix};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    pub gamma: f64,
    pub tau: f64,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub critic_hidden: Vec<usize>,
    pub critic_activation: Activation,
    /// Std of the target policy smoothing noise (0.2).
    pub policy_noise: f64,
    /// Clip of the smoothing noise (0.5).
    pub noise_clip: f64,
    /// Actor and target updates every this many critic updates (2).
    pub policy_delay: u64,
    /// Std of the Gaussian exploration noise on the normalised action (0.1).
    pub explore_std: f64,
    pub reward_scale: f64,
    pub batch_size: usize,
    pub buffer_size: usize,
    /// Environment steps before the first update.
    pub warmup_steps: u64,
    /// Uniform random actions for this many first steps (paper: 1e4 on HalfCheetah and Ant,
    /// 1e3 elsewhere; SpinningUp: 1e4).
    pub random_steps: u64,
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

impl Default for Td3Config {
    fn default() -> Self {
        Td3Config {
            gamma: 0.99,
            tau: 0.005,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            critic_hidden: vec![256, 256],
            critic_activation: Activation::Relu,
            policy_noise: 0.2,
            noise_clip: 0.5,
            policy_delay: 2,
            explore_std: 0.1,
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

impl Td3Config {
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
        check_unit("td3.gamma", self.gamma)?;
        check_unit("td3.tau", self.tau)?;
        check_lr("td3.actor_lr", self.actor_lr)?;
        check_lr("td3.critic_lr", self.critic_lr)?;
        crate::nets::check_sizes("td3.critic_hidden", &self.critic_hidden)?;
        check_nonneg("td3.policy_noise", self.policy_noise)?;
        check_nonneg("td3.noise_clip", self.noise_clip)?;
        check_nonneg("td3.explore_std", self.explore_std)?;
        if self.policy_delay == 0 || self.policy_delay > 1000 {
            return Err(format!(
                "td3.policy_delay must be between 1 and 1000 (got {})",
                self.policy_delay
            ));
        }
        check_positive("td3.reward_scale", self.reward_scale)?;
        check_loop("td3", &self.loop_config())
    }
}

/// Target policy smoothing: clip(a' + clip(σ_s·ε, −c, c), −1, 1), ε ~ N(0, 1) given.
pub fn smoothed_action(
    a_next: &Tensor,
    eps: &Tensor,
    noise_std: f64,
    noise_clip: f64,
) -> candle_core::Result<Tensor> {
    let noise = (eps * noise_std)?.clamp(-noise_clip, noise_clip)?;
    (a_next + noise)?.clamp(-1.0, 1.0)
}

/// Clipped double-Q target y = r + γ(1 − d) min_j Q'_j. `q_next`: [2, B]; others [B].
pub fn td_target(
    rew: &Tensor,
    done: &Tensor,
    gamma: f64,
    q_next: &Tensor,
) -> candle_core::Result<Tensor> {
    rew + ((done.affine(-1.0, 1.0)? * gamma)? * q_next.min(0)?)?
}

pub const METRICS: &[&str] = &["critic_loss", "q_mean", "actor_loss", "penalty"];

pub struct Td3 {
    pub cfg: Td3Config,
    pub actor: Box<dyn Actor>,
    actor_target: Box<dyn Actor>,
    critic: TwinCritic,
    critic_target: TwinCritic,
    pub vars: VarMap,
    actor_opt: ActorOptim,
    critic_opt: Adam,
    act_dim: usize,
    iteration: u64,
    rng: ChaCha12Rng,
}

impl Td3 {
    pub fn new(
        cfg: &Td3Config,
        net: NetKind,
        nets: &NetsConfig,
        obs_dim: usize,
        act_dim: usize,
        seed: u64,
        noise_seed: u64,
    ) -> Result<Self> {
        let vars = VarMap::new();
        let vb = seeded_var_builder(&vars, seed, DType::F32);
        let head = Head::Deterministic;
        let actor = build_actor(net, nets, obs_dim, act_dim, head, vb.pp("actor"))?;
        let actor_target = build_actor(net, nets, obs_dim, act_dim, head, vb.pp("actor_target"))?;
        let (h, a) = (&cfg.critic_hidden, cfg.critic_activation);
        let critic = TwinCritic::new(obs_dim + act_dim, h, 1, a, vb.pp("critic"))?;
        let critic_target = TwinCritic::new(obs_dim + act_dim, h, 1, a, vb.pp("critic_target"))?;
        hard_copy(&vars, "actor.", "actor_target.")?;
        hard_copy(&vars, "critic.", "critic_target.")?;
        let actor_opt = ActorOptim::new(&vars, net, nets, cfg.actor_lr)?;
        let critic_opt = Adam::new(vars_with_prefix(&vars, "critic."), cfg.critic_lr)?;
        Ok(Td3 {
            cfg: cfg.clone(),
            actor,
            actor_target,
            critic,
            critic_target,
            vars,
            actor_opt,
            critic_opt,
            act_dim,
            iteration: 0,
            rng: ChaCha12Rng::seed_from_u64(noise_seed),
        })
    }

    pub fn update(&mut self, b: &Batch) -> Result<Vec<f64>> {
        let c = &self.cfg;
        self.iteration += 1;
        let n = b.obs.dim(0)?;
        let rew = (&b.rew * c.reward_scale)?;

        // Critic step.
        let next = self.actor_target.forward(&b.next_obs, b.next_hid.as_ref(), true)?;
        let eps = normal_tensor(&mut self.rng, &[n, self.act_dim])?;
        let a_next = smoothed_action(&next.params, &eps, c.policy_noise, c.noise_clip)?;
        let q_next = self.critic_target.q(&b.next_obs, &a_next, true)?;
        let y = td_target(&rew, &b.done, c.gamma, &q_next)?.detach();
        let q = self.critic.q(&b.obs, &b.act, false)?;
        let loss_q = twin_mse(&q, &y)?;
        self.critic_opt
            .step(&backward_detached(&loss_q, &self.vars)?)?;
        let mut metrics = vec![
            scalar(&loss_q)?,
            scalar(&q.get(0)?.mean_all()?)?,
            f64::NAN,
            f64::NAN,
        ];

        // Delayed actor step and target updates (TD3 Algorithm 1: `if t mod d`).
        if self.iteration.is_multiple_of(c.policy_delay) {
            let pi = self.actor.forward(&b.obs, b.hid.as_ref(), true)?;
            let q1 = self.critic.q(&b.obs, &pi.params, true)?.get(0)?;
            let objective = q1.mean_all()?.neg()?;
            let loss_pi = (&objective + &pi.penalty)?;
            self.actor_opt
                .step(&backward_detached(&loss_pi, &self.vars)?)?;
            soft_update(&self.vars, "critic.", "critic_target.", c.tau)?;
            soft_update(&self.vars, "actor.", "actor_target.", c.tau)?;
            metrics[2] = scalar(&objective)?;
            metrics[3] = scalar(&pi.penalty)?;
        }
        Ok(metrics)
    }
}

impl OffPolicyAgent for Td3 {
    fn actor(&self) -> &dyn Actor {
        self.actor.as_ref()
    }
    fn metric_names(&self) -> &'static [&'static str] {
        METRICS
    }
    fn update(&mut self, batch: &Batch) -> Result<Vec<f64>> {
        Td3::update(self, batch)
    }
    fn tensors(&self) -> candle_core::Result<HashMap<String, Tensor>> {
        let mut out = var_tensors(&self.vars);
        self.actor_opt.save_into(&mut out)?;
        save_adam("opt.critic.", &self.critic_opt, &mut out)?;
        out.insert(
            "td3.iteration".into(),
            Tensor::new(&[self.iteration as f32], &candle_core::Device::Cpu)?,
        );
        Ok(out)
    }
    fn extra_state(&self) -> serde_json::Value {
        rng_extra(
            &self.rng,
            serde_json::json!({ "iteration": self.iteration }),
        )
    }
    fn restore(&mut self, t: &HashMap<String, Tensor>, extra: &serde_json::Value) -> Result<()> {
        restore_vars(&self.vars, t)?;
        self.actor_opt.restore(t)?;
        restore_adam("opt.critic.", &mut self.critic_opt, t)?;
        self.iteration = u64_from_extra(extra, "iteration")?;
        self.rng = rng_from_extra(extra)?;
        Ok(())
    }
    fn explore_std(&self) -> f64 {
        self.cfg.explore_std
    }
}
