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

use candle_core::{DType, Tensor};
use candle_nn::VarMap;
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Deserializer, Serialize};

use super::caps::{self, CapsConfig};
use super::metrics::Metrics;
use super::offpolicy::{
    ActorOptim, OffPolicyAgent, TwinCritic, UpdateNoise, agent_tensors, backward_detached,
    restore_agent_tensors, tanh_gauss,
};
use super::replay::Batch;
use super::saved::{self, RngState};
use super::settings::{ActorState, LoopConfig, check_finite, check_lr, check_positive, check_unit};
use super::temperature::Temperature;
use super::vars::{hard_copy, scalar, soft_update};
use crate::Result;
use crate::nets::layers::Activation;
use crate::nets::{Actor, Head, NetKind, NetsConfig, build_actor};
use crate::optim::Adam;
use crate::params::{seeded_var_builder, vars_with_prefix};

/// Unknown keys are refused (naming the valid ones) by the loop part, which reads every key
/// the fields here do not take ([`LoopConfig::deserialize_over`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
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
    /// The loop's keys (`sac.batch_size`, `sac.warmup_steps`, ...); values in `Default`.
    #[serde(flatten, deserialize_with = "sac_loop")]
    pub loop_: LoopConfig,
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
            loop_: LoopConfig {
                batch_size: 256,
                buffer_size: 1_000_000,
                warmup_steps: 10_000,
                // Uniform random actions first (SpinningUp `start_steps`: 10000).
                random_steps: 10_000,
                // One update per environment step (SAC).
                env_steps_per_update: 1,
                actor_state: ActorState::Stored,
                burn_in: 0,
            },
        }
    }
}

/// `sac` loop keys absent from a scenario keep [`SacConfig::default`]'s values.
fn sac_loop<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<LoopConfig, D::Error> {
    let defaults = SacConfig::default();
    LoopConfig::deserialize_over(d, "sac", defaults.loop_, &defaults)
}

impl SacConfig {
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
        self.loop_.validate("sac")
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

/// What one SAC update reports, in its progress.csv column order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SacMetrics {
    /// L_Q.
    pub critic_loss: f64,
    /// Mean of Q_1(s, a) over the batch.
    pub q_mean: f64,
    /// mean[α ℓ̃ − min_i Q_i(s, ã)] (without the penalty).
    pub actor_loss: f64,
    /// α used by this update.
    pub alpha: f64,
    /// −mean ℓ̃.
    pub entropy: f64,
    /// The actor's penalty (SmODE's λ terms; 0 for most nets).
    pub penalty: f64,
    /// CAPS' L_T and L_S, unweighted (columns only when CAPS is on).
    pub caps_temporal: f64,
    pub caps_spatial: f64,
}

impl SacMetrics {
    pub const UNSET: SacMetrics = SacMetrics {
        critic_loss: f64::NAN,
        q_mean: f64::NAN,
        actor_loss: f64::NAN,
        alpha: f64::NAN,
        entropy: f64::NAN,
        penalty: f64::NAN,
        caps_temporal: f64::NAN,
        caps_spatial: f64::NAN,
    };

    pub fn named(&self) -> Metrics {
        Metrics::new(vec![
            ("critic_loss", self.critic_loss),
            ("q_mean", self.q_mean),
            ("actor_loss", self.actor_loss),
            ("alpha", self.alpha),
            ("entropy", self.entropy),
            ("penalty", self.penalty),
        ])
    }
}

pub struct Sac {
    pub cfg: SacConfig,
    pub actor: Box<dyn Actor>,
    critic: TwinCritic,
    critic_target: TwinCritic,
    /// `actor.*`, `critic.*`, `critic_target.*`, `log_alpha`.
    pub vars: VarMap,
    actor_opt: ActorOptim,
    critic_opt: Adam,
    temperature: Temperature,
    act_dim: usize,
    /// The draws inside updates (the seeded generator in every run).
    noise: UpdateNoise,
    /// CAPS' smoothness terms on the actor loss (off by default).
    caps: CapsConfig,
}

/// SAC's non-tensor resume state: the generator of the noise drawn inside updates.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SacState {
    rng: RngState,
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
        let target_entropy = cfg.target_entropy.unwrap_or(-(act_dim as f64));
        let temperature = Temperature::new(
            &vars,
            &vb,
            cfg.initial_alpha,
            cfg.alpha_lr,
            target_entropy,
            cfg.auto_alpha,
        )?;
        let actor_opt = ActorOptim::new(&vars, net, nets, cfg.actor_lr)?;
        let critic_opt = Adam::new(vars_with_prefix(&vars, "critic."), cfg.critic_lr)?;
        Ok(Sac {
            cfg: cfg.clone(),
            actor,
            critic,
            critic_target,
            vars,
            actor_opt,
            critic_opt,
            temperature,
            act_dim,
            noise: UpdateNoise::seeded(ChaCha12Rng::seed_from_u64(noise_seed)),
            caps: CapsConfig::default(),
        })
    }

    /// The same agent with CAPS' terms on its actor loss.
    pub fn with_caps(mut self, caps: CapsConfig) -> Self {
        self.caps = caps;
        self
    }

    /// The same agent with its update draws taken from `draws` in order (parity tests against a
    /// reference implementation; [`UpdateNoise::given`]).
    pub fn with_given_noise(mut self, draws: impl IntoIterator<Item = Tensor>) -> Self {
        let rng = self.noise.rng().clone();
        self.noise = UpdateNoise::given(rng, draws);
        self
    }

    /// Given draws not consumed yet (None: the seeded generator).
    pub fn given_noise_left(&self) -> Option<usize> {
        self.noise.given_left()
    }

    pub fn update(&mut self, b: &Batch) -> Result<SacMetrics> {
        let c = &self.cfg;
        let n = b.obs.dim(0)?;
        let alpha = self.temperature.alpha()?;
        let rew = (&b.rew * c.reward_scale)?;

        // Critic step.
        let next = self
            .actor
            .forward(&b.next_obs, b.next_hid.as_ref(), false)?;
        let eps = self.noise.normal(&[n, self.act_dim])?;
        let (a_next, logp_next) = tanh_gauss(&next.params, &eps)?;
        let q_next = self.critic_target.q(&b.next_obs, &a_next, true)?;
        let y = soft_target(&rew, &b.done, c.gamma, &q_next, &logp_next, alpha)?.detach();
        let q = self.critic.q(&b.obs, &b.act, false)?;
        let loss_q = twin_mse(&q, &y)?;
        self.critic_opt
            .step(&backward_detached(&loss_q, &self.vars)?)?;

        // Actor and α with the updated critics.
        let pi = self.actor.forward(&b.obs, b.hid.as_ref(), true)?;
        let eps = self.noise.normal(&[n, self.act_dim])?;
        let (a_new, logp) = tanh_gauss(&pi.params, &eps)?;
        let q_min = self.critic.q(&b.obs, &a_new, true)?.min(0)?;
        let objective = ((&logp * alpha)? - q_min)?.mean_all()?;
        let (loss_pi, (caps_temporal, caps_spatial)) = caps::add_caps(
            &self.caps,
            (&objective + &pi.penalty)?,
            &*self.actor,
            &b.obs,
            b.hid.as_ref(),
            (&pi.params, pi.state.as_ref()),
            &b.next_obs,
            b.prev.as_ref(),
            self.noise.rng_mut(),
        )?;
        let loss_alpha = self.temperature.loss(&logp)?;
        let grads = backward_detached(&(&loss_pi + loss_alpha)?, &self.vars)?;
        self.actor_opt.step(&grads)?;
        self.temperature.step(&grads)?;
        soft_update(&self.vars, "critic.", "critic_target.", c.tau)?;
        Ok(SacMetrics {
            critic_loss: scalar(&loss_q)?,
            q_mean: scalar(&q.get(0)?.mean_all()?)?,
            actor_loss: scalar(&objective)?,
            alpha,
            entropy: -scalar(&logp.mean_all()?)?,
            penalty: scalar(&pi.penalty)?,
            caps_temporal,
            caps_spatial,
        })
    }
}

impl OffPolicyAgent for Sac {
    fn actor(&self) -> &dyn Actor {
        self.actor.as_ref()
    }
    fn needs_previous(&self) -> bool {
        self.caps.needs_previous()
    }
    fn metric_columns(&self) -> Metrics {
        caps::with_columns(&self.caps, SacMetrics::UNSET.named(), f64::NAN, f64::NAN)
    }
    fn update(&mut self, batch: &Batch) -> Result<Metrics> {
        let m = Sac::update(self, batch)?;
        Ok(caps::with_columns(
            &self.caps,
            m.named(),
            m.caps_temporal,
            m.caps_spatial,
        ))
    }
    fn tensors(&self) -> candle_core::Result<HashMap<String, Tensor>> {
        let mut out = agent_tensors(&self.vars, &self.actor_opt, &self.critic_opt)?;
        self.temperature.save_into(&mut out)?;
        Ok(out)
    }
    fn extra_state(&self) -> serde_json::Value {
        saved::to_json(&SacState {
            rng: RngState::of(self.noise.rng()),
        })
    }
    fn restore(&mut self, t: &HashMap<String, Tensor>, extra: &serde_json::Value) -> Result<()> {
        restore_agent_tensors(t, &self.vars, &mut self.actor_opt, &mut self.critic_opt)?;
        self.temperature.restore(t)?;
        let s: SacState = saved::parse(extra, "agent")?;
        *self.noise.rng_mut() = s.rng.rng("update noise")?;
        Ok(())
    }
}
