//! What the model-free off-policy algorithms (DSAC-T, SAC, TD3) share, and the interface
//! through which the trainer drives every algorithm:
//!
//! * building blocks: [`TwinCritic`] (both Q networks as one batched MLP), [`tanh_gauss`] (the
//!   reparameterised TanhGauss sample), [`normal_tensor`] (seeded noise), [`UpdateNoise`] (where
//!   an update's draws come from: the seeded generator, or given tensors), [`backward_detached`],
//!   [`ActorOptim`] (the actor's optimisers, per parameter group), [`agent_tensors`] /
//!   [`restore_agent_tensors`] (an agent's checkpoint tensors);
//! * [`OffPolicyAgent`], what the loop of [`crate::trainer`] calls: act, update on a replayed
//!   batch, save and restore; with [`explore_action`] (how the loop acts) and [`burn_in`] (how
//!   it refreshes stored recurrent states before an update).
//!
//! The loop itself (GOPS `OffSerialTrainer` semantics, paper Table 10) is `crate::trainer`;
//! its settings are [`super::settings::LoopConfig`]. Elsewhere: [`super::temperature`] (SAC
//! and DSAC-T's α), [`super::vars`] (named variables and optimiser state), [`super::saved`]
//! (typed resume state), [`super::metrics`] (named update metrics).
//!
//! Recurrent actors (SmODE, LTC): while acting, the state is carried from step to step and reset
//! to zero at every episode start; during the uniform random steps the actor is not run, so its
//! state starts from zero at the first policy step. With `actor_state: stored` (the default) the
//! buffer keeps the state the policy read and produced at each step, and updates start from it,
//! optionally refreshed by [`burn_in`] over the episode's preceding observations; with
//! `actor_state: zero` (paper §3.1) updates use the zero state for every sample.

use std::collections::{HashMap, VecDeque};

use candle_core::{D, Device, Tensor};
use candle_nn::{Init, VarBuilder, VarMap};
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, Normal, StandardNormal};

use super::metrics::Metrics;
use super::replay::{Batch, History};
use super::vars::{restore_adam, restore_vars, save_adam, var_tensors};
use crate::Result;
use crate::nets::kernels::{self, LinearAct};
use crate::nets::layers::{Activation, is_buffer};
use crate::nets::{Actor, Head, NetKind, NetsConfig};
use crate::optim::Adam;
use crate::params::vars_with_prefix;

// ---------------------------------------------------------------------------------------------
// Shared building blocks
// ---------------------------------------------------------------------------------------------

/// Two Q networks evaluated as one: every layer holds both critics' weights stacked on a leading
/// axis ([2, in, out], bias [2, 1, out]), so one batched matmul runs both. Each critic is
/// initialised like `torch.nn.Linear` (U(±1/√fan_in)), independently. Adam is element-wise, so
/// one optimiser over the stacked tensors equals one optimiser per critic.
pub struct TwinCritic {
    layers: Vec<(Tensor, Tensor)>,
    act: Activation,
}

impl TwinCritic {
    /// Input concat(obs, act) of size `in_dim`, `hidden` layers, `out_dim` outputs per critic.
    pub fn new(
        in_dim: usize,
        hidden: &[usize],
        out_dim: usize,
        act: Activation,
        vb: VarBuilder,
    ) -> candle_core::Result<Self> {
        let mut layers = Vec::new();
        let mut d = in_dim;
        for (i, &h) in hidden.iter().chain(std::iter::once(&out_dim)).enumerate() {
            let bound = 1.0 / (d as f64).sqrt();
            let init = Init::Uniform {
                lo: -bound,
                up: bound,
            };
            let vb = vb.pp(i.to_string());
            let w = vb.get_with_hints((2, d, h), "weight", init)?;
            let b = vb.get_with_hints((2, 1, h), "bias", init)?;
            layers.push((w, b));
            d = h;
        }
        Ok(TwinCritic { layers, act })
    }

    /// Both critics on (obs, act): [2, B, out_dim]. `frozen`: the weights are detached (the
    /// actor loss differentiates through the critics w.r.t. the action only).
    pub fn forward(&self, obs: &Tensor, act: &Tensor, frozen: bool) -> candle_core::Result<Tensor> {
        let x = Tensor::cat(&[obs, act], 1)?;
        let mut h = Tensor::stack(&[&x, &x], 0)?;
        let n = self.layers.len();
        let fused = kernels::fused_enabled() && h.device().is_cpu();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let (w, b) = if frozen {
                (w.detach(), b.detach())
            } else {
                (w.clone(), b.clone())
            };
            let hidden = i + 1 < n;
            h = if fused {
                let act = if hidden {
                    self.act.fused()
                } else {
                    LinearAct::Identity
                };
                kernels::stacked_linear(&h, &w, &b, act)?
            } else {
                let z = h.matmul(&w)?.broadcast_add(&b)?;
                if hidden { self.act.apply(&z)? } else { z }
            };
        }
        Ok(h)
    }

    /// Q values of a single-output twin: [2, B].
    pub fn q(&self, obs: &Tensor, act: &Tensor, frozen: bool) -> candle_core::Result<Tensor> {
        self.forward(obs, act, frozen)?.squeeze(2)
    }
}

/// Reparameterised sample of GOPS' `TanhGaussDistribution` from Gaussian-head parameters
/// [B, 2A] = [mean | log_std] and standard-normal noise ε [B, A]:
///   u = mean + exp(log_std)·ε,  a = tanh(u),
///   log π(a) = Σ_i [ −ε_i²/2 − log_std_i − ½ log 2π − log(1 + 1e−6 − tanh² u_i) ].
/// Returns (a [B, A], log π [B]).
pub fn tanh_gauss(params: &Tensor, eps: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
    let a = params.dim(D::Minus1)? / 2;
    let mean = params.narrow(D::Minus1, 0, a)?;
    let log_std = params.narrow(D::Minus1, a, a)?;
    let u = (&mean + (log_std.exp()? * eps)?)?;
    let act = u.tanh()?;
    let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let log_normal = ((eps.sqr()? * -0.5)? - &log_std)?.affine(1.0, -half_log_2pi)?;
    let squash = act.sqr()?.affine(-1.0, 1.0 + 1e-6)?.log()?;
    let logp = (log_normal - squash)?.sum(D::Minus1)?;
    Ok((act, logp))
}

/// Backward of `loss` with every gradient of a `vars` variable detached.
///
/// candle's backward detaches the gradient of each graph node it processes, but not the
/// gradient accumulated for a variable: when a variable feeds an op directly (a matmul, a
/// same-shape binary op), its gradient still holds that step's graph, and `optim::Adam` keeps it
/// in its moments, chaining every step's graph (memory grows by about 1 MB per update; LipsNet
/// and the stacked twin critic hit this). Detaching here keeps memory flat for any network.
pub fn backward_detached(
    loss: &Tensor,
    vars: &VarMap,
) -> candle_core::Result<candle_core::backprop::GradStore> {
    let mut grads = loss.backward()?;
    let data = vars.data().lock().expect("varmap lock");
    for v in data.values() {
        if let Some(g) = grads.remove(v.as_tensor()) {
            grads.insert(v.as_tensor(), g.detach());
        }
    }
    Ok(grads)
}

/// A [shape] f32 tensor of N(0, 1) draws from `rng` (candle's own generator cannot be seeded).
pub fn normal_tensor(rng: &mut ChaCha12Rng, shape: &[usize]) -> candle_core::Result<Tensor> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|_| {
            let x: f64 = StandardNormal.sample(rng);
            x as f32
        })
        .collect();
    Tensor::from_vec(v, shape, &Device::Cpu)
}

/// The standard-normal draws an update consumes (TanhGauss samples, TD3's smoothing noise,
/// DSAC-T's target-return draws): from the agent's seeded generator, or, for a parity test
/// against a reference implementation (tests/update_parity.rs), from a queue of given tensors.
/// With given draws the generator is not touched, so it still names the agent's resume position;
/// CAPS' spatial noise always comes from the generator.
pub struct UpdateNoise {
    rng: ChaCha12Rng,
    given: Option<VecDeque<Tensor>>,
}

impl UpdateNoise {
    /// Draws from `rng` (every normal run).
    pub fn seeded(rng: ChaCha12Rng) -> Self {
        UpdateNoise { rng, given: None }
    }

    /// Draws taken in order from `draws`; running out, or a draw of another shape than the one
    /// asked for, is an error (never a fallback to the generator).
    pub fn given(rng: ChaCha12Rng, draws: impl IntoIterator<Item = Tensor>) -> Self {
        UpdateNoise {
            rng,
            given: Some(draws.into_iter().collect()),
        }
    }

    /// A [shape] f32 tensor of N(0, 1) draws.
    pub fn normal(&mut self, shape: &[usize]) -> candle_core::Result<Tensor> {
        let Some(queue) = &mut self.given else {
            return normal_tensor(&mut self.rng, shape);
        };
        let Some(t) = queue.pop_front() else {
            candle_core::bail!("update noise: no given draw left for a {shape:?} draw")
        };
        if t.dims() != shape {
            candle_core::bail!(
                "update noise: the next given draw has shape {:?}, the update asks for {shape:?}",
                t.dims()
            )
        }
        t.to_dtype(candle_core::DType::F32)
    }

    /// Given draws not consumed yet (None: draws come from the generator).
    pub fn given_left(&self) -> Option<usize> {
        self.given.as_ref().map(VecDeque::len)
    }

    /// The generator (its position is the agent's resume state; CAPS draws from it).
    pub fn rng(&self) -> &ChaCha12Rng {
        &self.rng
    }

    pub fn rng_mut(&mut self) -> &mut ChaCha12Rng {
        &mut self.rng
    }
}

/// The actor's optimisers: one Adam over `actor.*` (buffers excluded) at the algorithm's actor
/// rate, and one per group of [`NetsConfig::param_groups`] at that group's rate (LipsNet's
/// K network at `nets.lipsnet.k_lr`, GOPS `lips_learning_rate`). Every algorithm builds its
/// actor optimiser here, so a net's groups cannot be honoured by one algorithm and not another.
pub struct ActorOptim {
    /// (checkpoint prefix, base learning rate, optimiser) per group.
    groups: Vec<(&'static str, f64, Adam)>,
}

impl ActorOptim {
    pub fn new(vars: &VarMap, net: NetKind, nets: &NetsConfig, lr: f64) -> Result<Self> {
        let mut main: Vec<_> = vars_with_prefix(vars, "actor.")
            .into_iter()
            .filter(|(n, _)| !is_buffer(n))
            .collect();
        let mut groups = Vec::new();
        for g in nets.param_groups(net) {
            let prefix = format!("actor.{}", g.prefix);
            let (mine, rest): (Vec<_>, Vec<_>) =
                main.into_iter().partition(|(n, _)| n.starts_with(&prefix));
            main = rest;
            if !mine.is_empty() {
                groups.push((g.checkpoint, g.lr, Adam::new(mine, g.lr)?));
            }
        }
        groups.insert(0, ("opt.actor.", lr, Adam::new(main, lr)?));
        Ok(ActorOptim { groups })
    }

    pub fn step(&mut self, grads: &candle_core::backprop::GradStore) -> candle_core::Result<()> {
        for (_, _, opt) in &mut self.groups {
            opt.step(grads)?;
        }
        Ok(())
    }

    /// Every group's learning rate at `factor` × its base rate (learning-rate schedules).
    pub fn scale_lr(&mut self, factor: f64) {
        for (_, base, opt) in &mut self.groups {
            opt.lr = *base * factor;
        }
    }

    /// Clip each group's global gradient norm (None: no clipping).
    pub fn set_max_grad_norm(&mut self, max: Option<f64>) {
        for (_, _, opt) in &mut self.groups {
            opt.max_grad_norm = max;
        }
    }

    /// The learning rate of each group, by checkpoint prefix (for tests and logs).
    pub fn learning_rates(&self) -> Vec<(&'static str, f64)> {
        self.groups.iter().map(|(p, _, o)| (*p, o.lr)).collect()
    }

    pub fn save_into(&self, out: &mut HashMap<String, Tensor>) -> candle_core::Result<()> {
        for (prefix, _, opt) in &self.groups {
            save_adam(prefix, opt, out)?;
        }
        Ok(())
    }

    pub fn restore(&mut self, saved: &HashMap<String, Tensor>) -> Result<()> {
        for (prefix, _, opt) in &mut self.groups {
            restore_adam(prefix, opt, saved)?;
        }
        Ok(())
    }
}

/// The tensors every agent checkpoints: all its variables (networks, targets, log α), its
/// actor's optimisers and its critic's Adam (under `opt.critic.`). Inverse:
/// [`restore_agent_tensors`].
pub fn agent_tensors(
    vars: &VarMap,
    actor_opt: &ActorOptim,
    critic_opt: &Adam,
) -> candle_core::Result<HashMap<String, Tensor>> {
    let mut out = var_tensors(vars);
    actor_opt.save_into(&mut out)?;
    save_adam("opt.critic.", critic_opt, &mut out)?;
    Ok(out)
}

pub fn restore_agent_tensors(
    saved: &HashMap<String, Tensor>,
    vars: &VarMap,
    actor_opt: &mut ActorOptim,
    critic_opt: &mut Adam,
) -> Result<()> {
    restore_vars(vars, saved)?;
    actor_opt.restore(saved)?;
    restore_adam("opt.critic.", critic_opt, saved)
}

/// Refresh `batch.hid` and `batch.next_hid` by running `actor` (no gradient) over each sample's
/// burn-in history from its stored start state; a sample keeps its state at the steps where it
/// has no history (`mask` 0). `next_hid` is then the actor's own next state at `obs`.
pub fn burn_in(actor: &dyn Actor, batch: &mut Batch, hist: &History) -> candle_core::Result<()> {
    let mut h = hist.start.clone();
    for (obs, mask) in hist.obs.iter().zip(&hist.mask) {
        let out = actor.forward(obs, Some(&h), false)?;
        let next = out
            .state
            .expect("a stored-state actor has a state")
            .detach();
        let keep = mask.affine(-1.0, 1.0)?;
        h = (next.broadcast_mul(mask)? + h.broadcast_mul(&keep)?)?;
    }
    let out = actor.forward(&batch.obs, Some(&h), false)?;
    batch.next_hid = out.state.map(|s| s.detach());
    batch.hid = Some(h);
    Ok(())
}

/// What the loop needs from an algorithm.
pub trait OffPolicyAgent {
    fn actor(&self) -> &dyn Actor;
    /// The metrics [`OffPolicyAgent::update`] reports, every value NaN: the progress.csv
    /// columns, before any update.
    fn metric_columns(&self) -> Metrics;
    /// One gradient update; NaN for a metric not computed this time (e.g. delayed actor).
    fn update(&mut self, batch: &Batch) -> Result<Metrics>;
    /// Every tensor needed to continue the run: variables, optimiser moments, running statistics.
    fn tensors(&self) -> candle_core::Result<HashMap<String, Tensor>>;
    /// Std of the Gaussian exploration noise for deterministic heads (TD3).
    fn explore_std(&self) -> f64 {
        0.0
    }
    /// Called before each update with the fraction of the run done (learning-rate schedules).
    fn set_progress(&mut self, _progress: f64) {}
    /// Whether the replay buffer must hold the true simulator state (model-based algorithms).
    fn needs_true_state(&self) -> bool {
        false
    }
    /// Whether updates read each sample's s_{t−1} (`Batch::prev`; Grad-CAPS).
    fn needs_previous(&self) -> bool;
    /// State that is not a tensor, exactly (update counters, f64 statistics, the generator of
    /// the noise drawn inside updates), for resuming: JSON of the agent's own typed state
    /// ([`super::saved`]).
    fn extra_state(&self) -> serde_json::Value;
    /// Continue from a checkpoint: every tensor [`OffPolicyAgent::tensors`] wrote and the
    /// [`OffPolicyAgent::extra_state`].
    fn restore(
        &mut self,
        tensors: &HashMap<String, Tensor>,
        extra: &serde_json::Value,
    ) -> Result<()>;
}

/// The exploration action from one observation's actor output `params`.
/// Gaussian: tanh(mean + std·ε); deterministic: clip(a + N(0, explore_std²), −1, 1).
pub fn explore_action(
    head: Head,
    params: &[f64],
    explore_std: f64,
    rng: &mut ChaCha12Rng,
) -> Vec<f64> {
    match head {
        Head::Gaussian => {
            let a = params.len() / 2;
            (0..a)
                .map(|i| {
                    let e: f64 = StandardNormal.sample(rng);
                    (params[i] + params[a + i].exp() * e).tanh()
                })
                .collect()
        }
        Head::Deterministic => {
            if explore_std > 0.0 {
                let d = Normal::new(0.0, explore_std).expect("std validated");
                params
                    .iter()
                    .map(|&x| (x + d.sample(rng)).clamp(-1.0, 1.0))
                    .collect()
            } else {
                params.to_vec()
            }
        }
    }
}
