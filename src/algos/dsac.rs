//! DSAC-T (Duan, Wang, Xiao, Gao, Li et al., "Distributional Soft Actor-Critic with Three
//! Refinements", arXiv 2310.05858), as GOPS (`gops/algorithm/dsact.py`) and the DSAC-T
//! repository (`dsac_v2.py`) implement it; the SmODE paper trains its MuJoCo tasks with it
//! (Table 10 hyperparameters).
//!
//! Networks: twin return-distribution critics Z_i(s, a) = N(Q_i(s, a), σ_i(s, a)²) (one MLP per
//! critic with outputs [Q, raw], σ = softplus(raw)), their targets Z'_i, a TanhGauss actor π and
//! its target π'. One update on a minibatch (s, a, r, s', d):
//!
//!   a', ℓ' = rsample π'(·|s')                          (next action from the *target* policy)
//!   Q'_j, σ'_j = Z'_j(s', a');  z'_j = Q'_j + clip(ε_j, −3, 3)·σ'_j,  ε_j ~ N(0, 1)
//!   k = argmin_j Q'_j per sample                        (twin value distribution learning)
//!   y_q = r + γ(1 − d)(Q'_k − α ℓ')                    (expected target)
//!   y_z = r + γ(1 − d)(z'_k − α ℓ')                    (sampled target)
//!   σ̄_i ← (1 − τ_b) σ̄_i + τ_b · mean_batch σ_i         (first update: σ̄_i = mean σ_i)
//!   y_b,i = Q̂_i + clip(y_z − Q̂_i, −ξσ̄_i, ξσ̄_i)         (ξ = 3: the 3σ̄ target clip)
//!   L_Z = Σ_i (σ̄_i² + ε) · mean[ −(y_q − Q̂_i)/(σ̂_i² + ε) · Q_i
//!                               − ((Q̂_i − y_b,i)² − σ̂_i²)/(σ̂_i³ + ε) · σ_i ]
//!         (hat: stop-gradient; ε = 0.1. Its gradient is the Gaussian NLL's with the expected
//!          target in the mean term (expected value substituting), scaled by σ̄² + ε
//!          (variance-based critic gradient adjustment); the loss value itself is meaningless.)
//!   ã, ℓ̃ = rsample π(·|s)
//!   L_π = mean[α ℓ̃ − min_i Q_i(s, ã)] + penalty(π)     (critic weights frozen)
//!   L_α = −log α · mean(ℓ̃ + H̄),  H̄ = −dim(A)
//!
//! Every gradient is taken from the weights before this update (one backward of
//! L_Z + L_π + L_α: the actor loss sees the critics through detached weights, the critic loss
//! sees only replayed actions, so the three gradients do not mix). The critics step every
//! update; the actor and α step, and all three targets (Z'_1, Z'_2, π') are soft-updated with
//! τ, only when `iteration % policy_delay == 0` (iteration counted from 0, as GOPS). GOPS also
//! computes the actor/α gradients on the other iterations and discards them; here they are not
//! computed then (same result, a third less work; SmODE's spectrally normalised output layer
//! then advances its power iteration only on the delay iterations).

use std::collections::HashMap;

use candle_core::{D, DType, Tensor};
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
use super::settings::{
    ActorState, LoopConfig, check_delay, check_finite, check_lr, check_nonneg, check_positive,
    check_unit,
};
use super::temperature::Temperature;
use super::vars::{counter_tensor, hard_copy, scalar, soft_update};
use crate::Result;
use crate::nets::layers::{Activation, softplus};
use crate::nets::{Actor, Head, NetKind, NetsConfig, build_actor};
use crate::optim::Adam;
use crate::params::{seeded_var_builder, vars_with_prefix};

/// Unknown keys are refused (naming the valid ones) by the loop part, which reads every key
/// the fields here do not take ([`LoopConfig::deserialize_over`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct DsacConfig {
    /// Discount γ (Table 10: 0.99).
    pub gamma: f64,
    /// Polyak rate of the three targets (Table 10: 0.005).
    pub tau: f64,
    /// Rate τ_b of the running mean σ̄ of each critic's std (GOPS: τ).
    pub tau_b: f64,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub alpha_lr: f64,
    /// Initial entropy temperature α (Table 10: 0.27; GOPS and the DSAC-T repository start
    /// log α at 1, i.e. α = e ≈ 2.718; set 2.718281828 to follow them).
    pub initial_alpha: f64,
    /// Tune α automatically (Table 10: yes); false keeps α = initial_alpha.
    pub auto_alpha: bool,
    /// Target entropy H̄ (None: −dim(A), Table 10).
    pub target_entropy: Option<f64>,
    /// Actor, α and target updates every this many critic updates (Table 10: 2).
    pub policy_delay: u64,
    /// Hidden sizes of each critic (Table 10: [256, 256, 256]).
    pub critic_hidden: Vec<usize>,
    /// Critic activation (Table 10: GeLU).
    pub critic_activation: Activation,
    /// ξ of the target clip y_b = Q̂ + clip(y_z − Q̂, ±ξσ̄) (DSAC-T: 3, the 3-sigma rule).
    pub clip_sigmas: f64,
    /// ε in the denominators and the σ̄² + ε scale (DSAC-T code: 0.1).
    pub eps: f64,
    /// Clip of the standard-normal draw in z' = Q' + clip(ε)·σ' (DSAC-T code: 3).
    pub target_noise_clip: f64,
    /// Multiply training rewards by this (GOPS' DSAC-T MuJoCo example: 0.2; the DSAC-T
    /// repository and the paper: 1). Evaluation returns are never scaled.
    pub reward_scale: f64,
    /// The loop's keys (`dsac.batch_size`, `dsac.warmup_steps`, ...); values in `Default`.
    #[serde(flatten, deserialize_with = "dsac_loop")]
    pub loop_: LoopConfig,
}

impl Default for DsacConfig {
    fn default() -> Self {
        DsacConfig {
            gamma: 0.99,
            tau: 0.005,
            tau_b: 0.005,
            actor_lr: 1e-4,
            critic_lr: 1e-4,
            alpha_lr: 3e-4,
            initial_alpha: 0.27,
            auto_alpha: true,
            target_entropy: None,
            policy_delay: 2,
            critic_hidden: vec![256, 256, 256],
            critic_activation: Activation::Gelu,
            clip_sigmas: 3.0,
            eps: 0.1,
            target_noise_clip: 3.0,
            reward_scale: 1.0,
            loop_: LoopConfig {
                // Table 10: minibatch 256, replay capacity 1e6.
                batch_size: 256,
                buffer_size: 1_000_000,
                // Table 10 "buffer warm-up size": 1e4. During warm-up the initial policy's
                // stochastic actions are used (GOPS), unless `random_steps`.
                warmup_steps: 10_000,
                // Table 10 "initial random interaction steps": 0.
                random_steps: 0,
                // 1: the paper's 1M training steps read as 1M updates within 1M environment
                // steps. Table 10's literal ratio is 8 interaction steps per iteration with 1
                // update (docs/algorithms.md has both readings).
                env_steps_per_update: 1,
                actor_state: ActorState::Stored,
                burn_in: 0,
            },
        }
    }
}

/// `dsac` loop keys absent from a scenario keep [`DsacConfig::default`]'s values.
fn dsac_loop<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<LoopConfig, D::Error> {
    let defaults = DsacConfig::default();
    LoopConfig::deserialize_over(d, "dsac", defaults.loop_, &defaults)
}

impl DsacConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_unit("dsac.gamma", self.gamma)?;
        check_unit("dsac.tau", self.tau)?;
        check_unit("dsac.tau_b", self.tau_b)?;
        check_lr("dsac.actor_lr", self.actor_lr)?;
        check_lr("dsac.critic_lr", self.critic_lr)?;
        check_lr("dsac.alpha_lr", self.alpha_lr)?;
        check_positive("dsac.initial_alpha", self.initial_alpha)?;
        if let Some(h) = self.target_entropy {
            check_finite("dsac.target_entropy", h)?;
        }
        check_delay("dsac.policy_delay", self.policy_delay)?;
        crate::nets::check_sizes("dsac.critic_hidden", &self.critic_hidden)?;
        check_positive("dsac.clip_sigmas", self.clip_sigmas)?;
        check_positive("dsac.eps", self.eps)?;
        check_nonneg("dsac.target_noise_clip", self.target_noise_clip)?;
        check_positive("dsac.reward_scale", self.reward_scale)?;
        self.loop_.validate("dsac")
    }
}

// ---------------------------------------------------------------------------------------------
// The loss formulas, on plain tensors (tested against hand-computed values)
// ---------------------------------------------------------------------------------------------

/// Twin value distribution learning: per sample, the target critic with the smaller mean
/// supplies both targets. `q_next`, `z_next`: [2, B]; `rew`, `done`, `logp_next`: [B].
/// Returns (y_q, y_z), each [B].
pub fn targets(
    rew: &Tensor,
    done: &Tensor,
    gamma: f64,
    q_next: &Tensor,
    z_next: &Tensor,
    logp_next: &Tensor,
    alpha: f64,
) -> candle_core::Result<(Tensor, Tensor)> {
    let (q1, q2) = (q_next.get(0)?, q_next.get(1)?);
    let first = q1.le(&q2)?;
    let q_min = first.where_cond(&q1, &q2)?;
    let z_min = first.where_cond(&z_next.get(0)?, &z_next.get(1)?)?;
    let discount = (done.affine(-1.0, 1.0)? * gamma)?;
    let ent = (logp_next * alpha)?;
    let y_q = (rew + (&discount * (q_min - &ent)?)?)?;
    let y_z = (rew + (&discount * (z_min - &ent)?)?)?;
    Ok((y_q, y_z))
}

/// The 3σ̄ target clip, per critic: y_b,i = Q̂_i + clip(y_z − Q̂_i, −ξσ̄_i, ξσ̄_i).
/// `q`: [2, B] (detached inside), `y_z`: [B]. Returns [2, B].
pub fn clip_target(
    q: &Tensor,
    y_z: &Tensor,
    sigma_bar: [f64; 2],
    xi: f64,
) -> candle_core::Result<Tensor> {
    let q = q.detach();
    let b = Tensor::new(&[[xi * sigma_bar[0]], [xi * sigma_bar[1]]], q.device())?
        .to_dtype(q.dtype())?;
    let diff = y_z.unsqueeze(0)?.broadcast_sub(&q)?;
    let clipped = diff.broadcast_minimum(&b)?.broadcast_maximum(&b.neg()?)?;
    q + clipped
}

/// The variance-adjusted critic surrogate, summed over the two critics:
///   Σ_i (σ̄_i² + ε) · mean[ −(y_q − Q̂_i)/(σ̂_i² + ε)·Q_i − ((Q̂_i − y_b,i)² − σ̂_i²)/(σ̂_i³ + ε)·σ_i ]
/// `q`, `sigma`, `y_b`: [2, B]; `y_q`: [B].
pub fn critic_loss(
    q: &Tensor,
    sigma: &Tensor,
    y_q: &Tensor,
    y_b: &Tensor,
    sigma_bar: [f64; 2],
    eps: f64,
) -> candle_core::Result<Tensor> {
    let (qh, sh) = (q.detach(), sigma.detach().relu()?);
    let y_q = y_q.detach().unsqueeze(0)?;
    let y_b = y_b.detach();
    let mean_grad = (y_q.broadcast_sub(&qh)? / (sh.sqr()? + eps)?)?;
    let std_grad = (((&qh - &y_b)?.sqr()? - sh.sqr()?)? / (sh.powf(3.0)? + eps)?)?;
    let terms = ((mean_grad * q)?.neg()? - (std_grad * sigma)?)?;
    let scale = Tensor::new(
        &[
            sigma_bar[0] * sigma_bar[0] + eps,
            sigma_bar[1] * sigma_bar[1] + eps,
        ],
        q.device(),
    )?
    .to_dtype(q.dtype())?;
    (terms.mean(1)? * scale)?.sum_all()
}

/// σ̄ ← (1 − τ_b) σ̄ + τ_b · m, or m on the first update.
pub fn running_sigma(prev: Option<[f64; 2]>, batch_mean: [f64; 2], tau_b: f64) -> [f64; 2] {
    match prev {
        None => batch_mean,
        Some(p) => [
            (1.0 - tau_b) * p[0] + tau_b * batch_mean[0],
            (1.0 - tau_b) * p[1] + tau_b * batch_mean[1],
        ],
    }
}

/// Split a distributional twin output [2, B, 2] into (Q [2, B], σ = softplus(raw) [2, B]).
pub fn mean_and_std(z: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
    let q = z.narrow(D::Minus1, 0, 1)?.squeeze(D::Minus1)?;
    let s = softplus(&z.narrow(D::Minus1, 1, 1)?.squeeze(D::Minus1)?)?;
    Ok((q, s))
}

// ---------------------------------------------------------------------------------------------
// The agent
// ---------------------------------------------------------------------------------------------

/// What one DSAC-T update reports, in its progress.csv column order. NaN: not computed by this
/// update (the actor and entropy terms between policy steps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DsacMetrics {
    /// L_Z (its gradient is the point; the value itself is meaningless).
    pub critic_loss: f64,
    /// Mean of Q_1(s, a) over the batch.
    pub q_mean: f64,
    /// Mean of σ_1(s, a) over the batch.
    pub sigma_mean: f64,
    /// σ̄_1, σ̄_2.
    pub sigma_bar1: f64,
    pub sigma_bar2: f64,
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

impl DsacMetrics {
    pub const UNSET: DsacMetrics = DsacMetrics {
        critic_loss: f64::NAN,
        q_mean: f64::NAN,
        sigma_mean: f64::NAN,
        sigma_bar1: f64::NAN,
        sigma_bar2: f64::NAN,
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
            ("sigma_mean", self.sigma_mean),
            ("sigma_bar1", self.sigma_bar1),
            ("sigma_bar2", self.sigma_bar2),
            ("actor_loss", self.actor_loss),
            ("alpha", self.alpha),
            ("entropy", self.entropy),
            ("penalty", self.penalty),
        ])
    }
}

pub struct Dsac {
    pub cfg: DsacConfig,
    pub actor: Box<dyn Actor>,
    actor_target: Box<dyn Actor>,
    critic: TwinCritic,
    critic_target: TwinCritic,
    /// `actor.*`, `actor_target.*`, `critic.*`, `critic_target.*`, `log_alpha`.
    pub vars: VarMap,
    actor_opt: ActorOptim,
    critic_opt: Adam,
    temperature: Temperature,
    sigma_bar: Option<[f64; 2]>,
    act_dim: usize,
    iteration: u64,
    /// The draws inside updates (the seeded generator in every run).
    noise: UpdateNoise,
    /// CAPS' smoothness terms on the actor loss (off by default).
    caps: CapsConfig,
}

/// DSAC-T's non-tensor resume state. σ̄ is kept in f64 here: the f32 tensor copy in the
/// checkpoint would not resume bit for bit.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DsacState {
    iteration: u64,
    /// None before the first update.
    #[serde(deserialize_with = "Option::deserialize")]
    sigma_bar: Option<[f64; 2]>,
    /// The generator of the noise drawn inside updates.
    rng: RngState,
}

impl Dsac {
    pub fn new(
        cfg: &DsacConfig,
        net: NetKind,
        nets: &NetsConfig,
        obs_dim: usize,
        act_dim: usize,
        seed: u64,
        noise_seed: u64,
    ) -> Result<Self> {
        let vars = VarMap::new();
        let vb = seeded_var_builder(&vars, seed, DType::F32);
        let gauss = Head::Gaussian;
        let actor = build_actor(net, nets, obs_dim, act_dim, gauss, vb.pp("actor"))?;
        let actor_target = build_actor(net, nets, obs_dim, act_dim, gauss, vb.pp("actor_target"))?;
        let (h, a) = (&cfg.critic_hidden, cfg.critic_activation);
        let critic = TwinCritic::new(obs_dim + act_dim, h, 2, a, vb.pp("critic"))?;
        let critic_target = TwinCritic::new(obs_dim + act_dim, h, 2, a, vb.pp("critic_target"))?;
        hard_copy(&vars, "actor.", "actor_target.")?;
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
        Ok(Dsac {
            cfg: cfg.clone(),
            actor,
            actor_target,
            critic,
            critic_target,
            vars,
            actor_opt,
            critic_opt,
            temperature,
            sigma_bar: None,
            act_dim,
            iteration: 0,
            noise: UpdateNoise::seeded(ChaCha12Rng::seed_from_u64(noise_seed)),
            caps: CapsConfig::default(),
        })
    }

    pub fn alpha(&self) -> candle_core::Result<f64> {
        self.temperature.alpha()
    }

    pub fn sigma_bar(&self) -> Option<[f64; 2]> {
        self.sigma_bar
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

    pub fn update(&mut self, b: &Batch) -> Result<DsacMetrics> {
        let c = &self.cfg;
        let policy_step = self.iteration.is_multiple_of(c.policy_delay);
        self.iteration += 1;
        let n = b.obs.dim(0)?;
        let alpha = self.alpha()?;
        let rew = (&b.rew * c.reward_scale)?;

        // Targets from the target policy and the target critics (constants).
        let next = self
            .actor_target
            .forward(&b.next_obs, b.next_hid.as_ref(), true)?;
        let eps_next = self.noise.normal(&[n, self.act_dim])?;
        let (a_next, logp_next) = tanh_gauss(&next.params, &eps_next)?;
        let (q_next, s_next) =
            mean_and_std(&self.critic_target.forward(&b.next_obs, &a_next, true)?)?;
        let clip = c.target_noise_clip;
        let eps_z = self.noise.normal(&[2, n])?.clamp(-clip, clip)?;
        let z_next = (&q_next + (&s_next * eps_z)?)?;
        let (y_q, y_z) = targets(&rew, &b.done, c.gamma, &q_next, &z_next, &logp_next, alpha)?;
        let (y_q, y_z) = (y_q.detach(), y_z.detach());

        // Critics: running σ̄, clipped target, variance-adjusted loss.
        let (q, sigma) = mean_and_std(&self.critic.forward(&b.obs, &b.act, false)?)?;
        let s_mean = sigma
            .detach()
            .mean(1)?
            .to_dtype(DType::F64)?
            .to_vec1::<f64>()?;
        let sigma_bar = running_sigma(self.sigma_bar, [s_mean[0], s_mean[1]], c.tau_b);
        self.sigma_bar = Some(sigma_bar);
        let y_b = clip_target(&q, &y_z, sigma_bar, c.clip_sigmas)?;
        let loss_z = critic_loss(&q, &sigma, &y_q, &y_b, sigma_bar, c.eps)?;
        let mut m = DsacMetrics {
            critic_loss: scalar(&loss_z)?,
            q_mean: scalar(&q.get(0)?.mean_all()?)?,
            sigma_mean: scalar(&sigma.get(0)?.mean_all()?)?,
            sigma_bar1: sigma_bar[0],
            sigma_bar2: sigma_bar[1],
            alpha,
            ..DsacMetrics::UNSET
        };

        // Actor and α (delay iterations only), from the same pre-update weights.
        let mut total = loss_z;
        if policy_step {
            let pi = self.actor.forward(&b.obs, b.hid.as_ref(), true)?;
            let eps = self.noise.normal(&[n, self.act_dim])?;
            let (a_new, logp) = tanh_gauss(&pi.params, &eps)?;
            let q_new = mean_and_std(&self.critic.forward(&b.obs, &a_new, true)?)?.0;
            let q_min = q_new.min(0)?;
            let objective = ((&logp * alpha)? - q_min)?.mean_all()?;
            let (loss_pi, terms) = caps::add_caps(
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
            (m.caps_temporal, m.caps_spatial) = terms;
            let loss_alpha = self.temperature.loss(&logp)?;
            m.actor_loss = scalar(&objective)?;
            m.entropy = -scalar(&logp.mean_all()?)?;
            m.penalty = scalar(&pi.penalty)?;
            total = ((total + loss_pi)? + loss_alpha)?;
        }
        let grads = backward_detached(&total, &self.vars)?;
        self.critic_opt.step(&grads)?;
        if policy_step {
            self.actor_opt.step(&grads)?;
            self.temperature.step(&grads)?;
            soft_update(&self.vars, "critic.", "critic_target.", c.tau)?;
            soft_update(&self.vars, "actor.", "actor_target.", c.tau)?;
        }
        Ok(m)
    }
}

impl OffPolicyAgent for Dsac {
    fn actor(&self) -> &dyn Actor {
        self.actor.as_ref()
    }
    fn needs_previous(&self) -> bool {
        self.caps.needs_previous()
    }
    fn metric_columns(&self) -> Metrics {
        caps::with_columns(&self.caps, DsacMetrics::UNSET.named(), f64::NAN, f64::NAN)
    }
    fn update(&mut self, batch: &Batch) -> Result<Metrics> {
        let m = Dsac::update(self, batch)?;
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
        // f32 copies for reading a checkpoint; resuming uses the exact ones of `extra_state`.
        if let Some(s) = self.sigma_bar {
            let t = Tensor::new(&[s[0] as f32, s[1] as f32], &candle_core::Device::Cpu)?;
            out.insert("dsac.sigma_bar".into(), t);
        }
        out.insert("dsac.iteration".into(), counter_tensor(self.iteration)?);
        Ok(out)
    }
    fn extra_state(&self) -> serde_json::Value {
        saved::to_json(&DsacState {
            iteration: self.iteration,
            sigma_bar: self.sigma_bar,
            rng: RngState::of(self.noise.rng()),
        })
    }
    fn restore(&mut self, t: &HashMap<String, Tensor>, extra: &serde_json::Value) -> Result<()> {
        restore_agent_tensors(t, &self.vars, &mut self.actor_opt, &mut self.critic_opt)?;
        self.temperature.restore(t)?;
        let s: DsacState = saved::parse(extra, "agent")?;
        self.iteration = s.iteration;
        self.sigma_bar = s.sigma_bar;
        *self.noise.rng_mut() = s.rng.rng("update noise")?;
        Ok(())
    }
}
