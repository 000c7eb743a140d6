//! The noise-free twin of an INFADP rollout, for `loop_noise_penalty` (λ_L) and
//! `loop_motion_penalty` (λ_M):
//!
//!   L_loop   = (1/N) Σ_{k<N} mean_b ‖π(o_k) − π(o_k^clean)‖₂
//!   L_motion = (1/(N−1)) Σ_{0<k<N} mean_b ‖π(o_k^clean) − π(o_{k−1}^clean)‖₂
//!
//! The twin starts from the rollout's true state s_0 and actor state, sees the model's
//! noise-free observation at every step (o_0 included) and follows its own actions through the
//! model, so the distance is the closed loop's response to the rollout's noise: the model's
//! feedback and the carried memory included. A sample's steps after either rollout's done are
//! masked out. The distance is CAPS' Euclidean one (src/algos/caps.rs), with the same floor under
//! the square root.
//!
//! L_motion is how far the noise-free loop moves its own actions from step to step: CAPS'
//! temporal term, but along the model's closed loop instead of one replayed step. An oscillation
//! that the noisy and the clean rollout share costs L_loop nothing and L_motion its every swing;
//! so does the steering the task needs, which the return then has to pay for.

use candle_core::{DType, Tensor};

use crate::envs::Model;
use crate::nets::Actor;

/// Where the twin is, the summed distance of the two rollouts' actions so far, and of the
/// twin's successive actions.
pub(super) struct Twin {
    obs: Tensor,
    state: Tensor,
    actor_state: Option<Tensor>,
    alive: Tensor,
    distance: Tensor,
    previous: Option<Tensor>,
    motion: Tensor,
}

/// L_loop and L_motion of one rollout.
pub(super) struct TwinTerms {
    pub loop_noise: Tensor,
    pub loop_motion: Tensor,
}

/// CAPS' Euclidean distance per sample [B], with its floor under the square root.
fn distance(a: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    ((a - b)?.sqr()?.sum(1)? + 1e-12)?.sqrt()
}

impl Twin {
    /// The twin at true states `s0` [B, S], the actor starting from `actor_state`.
    pub(super) fn new(
        model: &dyn Model,
        s0: &Tensor,
        actor_state: Option<Tensor>,
    ) -> candle_core::Result<Twin> {
        Ok(Twin {
            obs: model.observe(s0)?,
            state: s0.clone(),
            actor_state,
            alive: Tensor::ones(s0.dim(0)?, DType::F32, s0.device())?,
            distance: Tensor::zeros((), DType::F32, s0.device())?,
            previous: None,
            motion: Tensor::zeros((), DType::F32, s0.device())?,
        })
    }

    /// One model step beside the rollout's, whose actions are `action` [B, A] while its samples
    /// are `alive` [B]; `carry`: the actor's state goes on from step to step.
    pub(super) fn step(
        &mut self,
        actor: &dyn Actor,
        model: &dyn Model,
        action: &Tensor,
        alive: &Tensor,
        carry: bool,
    ) -> candle_core::Result<()> {
        let out = actor.forward(&self.obs, self.actor_state.as_ref(), false)?;
        let d = ((distance(action, &out.params)? * alive)? * &self.alive)?.mean_all()?;
        self.distance = (&self.distance + d)?;
        if let Some(p) = &self.previous {
            let m = (distance(&out.params, p)? * &self.alive)?.mean_all()?;
            self.motion = (&self.motion + m)?;
        }
        self.previous = Some(out.params.clone());
        if carry {
            self.actor_state = out.state;
        }
        let st = model.step(&self.state, &out.params)?;
        self.alive = (&self.alive * (1.0 - &st.done)?)?;
        self.state = st.state;
        self.obs = model.observe(&self.state)?;
        Ok(())
    }

    /// L_loop and L_motion after `steps` steps (L_motion is 0 for a one-step rollout).
    pub(super) fn terms(self, steps: usize) -> candle_core::Result<TwinTerms> {
        Ok(TwinTerms {
            loop_noise: (self.distance / steps as f64)?,
            loop_motion: (self.motion / steps.saturating_sub(1).max(1) as f64)?,
        })
    }
}

/// The loop penalties are left out of config.yaml when off, so earlier runs keep their configs.
pub(super) fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// `loop_noise_penalty` (λ_L) needs observation noise (`noise_level` > 0) to respond to; both
/// loop penalties need a noise-free twin of each rollout, which an observation filter
/// (`obs_filtered`) rules out: its memory of past noise is part of the state.
pub fn check_loop_noise(
    loop_noise_penalty: f64,
    loop_motion_penalty: f64,
    noise_level: f64,
    obs_filtered: bool,
) -> std::result::Result<(), String> {
    if loop_noise_penalty > 0.0 && noise_level == 0.0 {
        return Err("infadp.loop_noise_penalty weighs the response to the run's observation noise, and this run has none; set noise.level > 0, or loop_noise_penalty: 0".into());
    }
    for (key, weight) in [
        ("loop_noise_penalty", loop_noise_penalty),
        ("loop_motion_penalty", loop_motion_penalty),
    ] {
        if weight > 0.0 && obs_filtered {
            return Err(format!(
                "infadp.{key} needs a noise-free twin of each rollout, which an observation filter's memory of past noise rules out; drop env_config.obs_filter, or set {key}: 0"
            ));
        }
    }
    Ok(())
}
