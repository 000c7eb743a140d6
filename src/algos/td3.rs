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
use serde::{Deserialize, Deserializer, Serialize};

use super::caps::{self, CapsConfig};
use super::metrics::Metrics;
use super::offpolicy::{
    ActorOptim, OffPolicyAgent, TwinCritic, UpdateNoise, agent_tensors, backward_detached,
    restore_agent_tensors,
};
use super::replay::Batch;
use super::sac::twin_mse;
use super::saved::{self, RngState};
use super::settings::{
    ActorState, LoopConfig, check_delay, check_lr, check_nonneg, check_positive, check_unit,
};
use super::vars::{counter_tensor, hard_copy, scalar, soft_update};
use crate::Result;
use crate::nets::layers::Activation;
use crate::nets::{Actor, Head, NetKind, NetsConfig, build_actor};
use crate::optim::Adam;
use crate::params::{seeded_var_builder, vars_with_prefix};

/// Unknown keys are refused (naming the valid ones) by the loop part, which reads every key
/// the fields here do not take ([`LoopConfig::deserialize_over`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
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
    /// The loop's keys (`td3.batch_size`, `td3.warmup_steps`, ...); values in `Default`.
    #[serde(flatten, deserialize_with = "td3_loop")]
    pub loop_: LoopConfig,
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
            loop_: LoopConfig {
                batch_size: 256,
                buffer_size: 1_000_000,
                warmup_steps: 10_000,
                // Uniform random actions first (paper: 1e4 on HalfCheetah and Ant, 1e3
                // elsewhere; SpinningUp: 1e4).
                random_steps: 10_000,
                env_steps_per_update: 1,
                actor_state: ActorState::Stored,
                burn_in: 0,
            },
        }
    }
}

/// `td3` loop keys absent from a scenario keep [`Td3Config::default`]'s values.
fn td3_loop<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<LoopConfig, D::Error> {
    let defaults = Td3Config::default();
    LoopConfig::deserialize_over(d, "td3", defaults.loop_, &defaults)
}

impl Td3Config {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_unit("td3.gamma", self.gamma)?;
        check_unit("td3.tau", self.tau)?;
        check_lr("td3.actor_lr", self.actor_lr)?;
        check_lr("td3.critic_lr", self.critic_lr)?;
        crate::nets::check_sizes("td3.critic_hidden", &self.critic_hidden)?;
        check_nonneg("td3.policy_noise", self.policy_noise)?;
        check_nonneg("td3.noise_clip", self.noise_clip)?;
        check_nonneg("td3.explore_std", self.explore_std)?;
        check_delay("td3.policy_delay", self.policy_delay)?;
        check_positive("td3.reward_scale", self.reward_scale)?;
        self.loop_.validate("td3")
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

/// What one TD3 update reports, in its progress.csv column order. NaN: not computed by this
/// update (the actor terms between delayed policy steps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Td3Metrics {
    /// L_Q.
    pub critic_loss: f64,
    /// Mean of Q_1(s, a) over the batch.
    pub q_mean: f64,
    /// −mean[Q_1(s, π(s))] (without the penalty).
    pub actor_loss: f64,
    /// The actor's penalty (SmODE's λ terms; 0 for most nets).
    pub penalty: f64,
    /// CAPS' L_T and L_S, unweighted (columns only when CAPS is on).
    pub caps_temporal: f64,
    pub caps_spatial: f64,
}

impl Td3Metrics {
    pub const UNSET: Td3Metrics = Td3Metrics {
        critic_loss: f64::NAN,
        q_mean: f64::NAN,
        actor_loss: f64::NAN,
        penalty: f64::NAN,
        caps_temporal: f64::NAN,
        caps_spatial: f64::NAN,
    };

    pub fn named(&self) -> Metrics {
        Metrics::new(vec![
            ("critic_loss", self.critic_loss),
            ("q_mean", self.q_mean),
            ("actor_loss", self.actor_loss),
            ("penalty", self.penalty),
        ])
    }
}

pub struct Td3 {
    pub cfg: Td3Config,
    pub actor: Box<dyn Actor>,
    actor_target: Box<dyn Actor>,
    critic: TwinCritic,
    critic_target: TwinCritic,
    /// `actor.*`, `actor_target.*`, `critic.*`, `critic_target.*`.
    pub vars: VarMap,
    actor_opt: ActorOptim,
    critic_opt: Adam,
    act_dim: usize,
    iteration: u64,
    /// The draws inside updates (the seeded generator in every run).
    noise: UpdateNoise,
    /// CAPS' smoothness terms on the actor loss (off by default).
    caps: CapsConfig,
}

/// TD3's non-tensor resume state: the update counter (the policy delay's phase) and the
/// generator of the smoothing noise.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Td3State {
    iteration: u64,
    rng: RngState,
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

    pub fn update(&mut self, b: &Batch) -> Result<Td3Metrics> {
        let c = &self.cfg;
        self.iteration += 1;
        let n = b.obs.dim(0)?;
        let rew = (&b.rew * c.reward_scale)?;

        // Critic step.
        let next = self
            .actor_target
            .forward(&b.next_obs, b.next_hid.as_ref(), true)?;
        let eps = self.noise.normal(&[n, self.act_dim])?;
        let a_next = smoothed_action(&next.params, &eps, c.policy_noise, c.noise_clip)?;
        let q_next = self.critic_target.q(&b.next_obs, &a_next, true)?;
        let y = td_target(&rew, &b.done, c.gamma, &q_next)?.detach();
        let q = self.critic.q(&b.obs, &b.act, false)?;
        let loss_q = twin_mse(&q, &y)?;
        self.critic_opt
            .step(&backward_detached(&loss_q, &self.vars)?)?;
        let mut m = Td3Metrics {
            critic_loss: scalar(&loss_q)?,
            q_mean: scalar(&q.get(0)?.mean_all()?)?,
            ..Td3Metrics::UNSET
        };

        // Delayed actor step and target updates (TD3 Algorithm 1: `if t mod d`).
        if self.iteration.is_multiple_of(c.policy_delay) {
            let pi = self.actor.forward(&b.obs, b.hid.as_ref(), true)?;
            let q1 = self.critic.q(&b.obs, &pi.params, true)?.get(0)?;
            let objective = q1.mean_all()?.neg()?;
            let (p, s) = (&pi.params, pi.state.as_ref());
            let (loss_pi, terms) = caps::add_caps(
                &self.caps,
                (&objective + &pi.penalty)?,
                &*self.actor,
                &b.obs,
                b.hid.as_ref(),
                (p, s),
                &b.next_obs,
                b.prev.as_ref(),
                self.noise.rng_mut(),
            )?;
            (m.caps_temporal, m.caps_spatial) = terms;
            self.actor_opt
                .step(&backward_detached(&loss_pi, &self.vars)?)?;
            soft_update(&self.vars, "critic.", "critic_target.", c.tau)?;
            soft_update(&self.vars, "actor.", "actor_target.", c.tau)?;
            m.actor_loss = scalar(&objective)?;
            m.penalty = scalar(&pi.penalty)?;
        }
        Ok(m)
    }
}

impl OffPolicyAgent for Td3 {
    fn actor(&self) -> &dyn Actor {
        self.actor.as_ref()
    }
    fn needs_previous(&self) -> bool {
        self.caps.needs_previous()
    }
    fn metric_columns(&self) -> Metrics {
        caps::with_columns(&self.caps, Td3Metrics::UNSET.named(), f64::NAN, f64::NAN)
    }
    fn update(&mut self, batch: &Batch) -> Result<Metrics> {
        let m = Td3::update(self, batch)?;
        Ok(caps::with_columns(
            &self.caps,
            m.named(),
            m.caps_temporal,
            m.caps_spatial,
        ))
    }
    fn tensors(&self) -> candle_core::Result<HashMap<String, Tensor>> {
        let mut out = agent_tensors(&self.vars, &self.actor_opt, &self.critic_opt)?;
        out.insert("td3.iteration".into(), counter_tensor(self.iteration)?);
        Ok(out)
    }
    fn extra_state(&self) -> serde_json::Value {
        saved::to_json(&Td3State {
            iteration: self.iteration,
            rng: RngState::of(self.noise.rng()),
        })
    }
    fn restore(&mut self, t: &HashMap<String, Tensor>, extra: &serde_json::Value) -> Result<()> {
        restore_agent_tensors(t, &self.vars, &mut self.actor_opt, &mut self.critic_opt)?;
        let s: Td3State = saved::parse(extra, "agent")?;
        self.iteration = s.iteration;
        *self.noise.rng_mut() = s.rng.rng("update noise")?;
        Ok(())
    }
    fn explore_std(&self) -> f64 {
        self.cfg.explore_std
    }
}
