//! The noise-free twin of an INFADP rollout, for `loop_noise_penalty` (λ_L):
//!
//!   L_loop = (1/N) Σ_{k<N} mean_b ‖π(o_k) − π(o_k^clean)‖₂
//!
//! The twin starts from the rollout's true state s_0 and actor state, sees the model's
//! noise-free observation at every step (o_0 included) and follows its own actions through the
//! model, so the distance is the closed loop's response to the rollout's noise: the model's
//! feedback and the carried memory included. A sample's steps after either rollout's done are
//! masked out. The distance is CAPS' Euclidean one (src/algos/caps.rs), with the same floor under
//! the square root.

use candle_core::{DType, Tensor};

use crate::envs::Model;
use crate::nets::Actor;

/// Where the twin is, and the summed distance of the two rollouts' actions so far.
pub(super) struct Twin {
    obs: Tensor,
    state: Tensor,
    actor_state: Option<Tensor>,
    alive: Tensor,
    distance: Tensor,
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
        let d = ((action - &out.params)?.sqr()?.sum(1)? + 1e-12)?.sqrt()?;
        let d = ((d * alive)? * &self.alive)?.mean_all()?;
        self.distance = (&self.distance + d)?;
        if carry {
            self.actor_state = out.state;
        }
        let st = model.step(&self.state, &out.params)?;
        self.alive = (&self.alive * (1.0 - &st.done)?)?;
        self.state = st.state;
        self.obs = model.observe(&self.state)?;
        Ok(())
    }

    /// L_loop after `steps` steps.
    pub(super) fn loop_noise(self, steps: usize) -> candle_core::Result<Tensor> {
        self.distance / steps as f64
    }
}

/// `loop_noise_penalty` is left out of config.yaml when off, so earlier runs keep their configs.
pub(super) fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// `loop_noise_penalty` (λ_L) needs observation noise (`noise_level` > 0) to respond to, and a
/// noise-free twin of each rollout, which an observation filter (`obs_filtered`) rules out: its
/// memory of past noise is part of the state.
pub fn check_loop_noise(
    loop_noise_penalty: f64,
    noise_level: f64,
    obs_filtered: bool,
) -> std::result::Result<(), String> {
    if loop_noise_penalty == 0.0 {
        return Ok(());
    }
    if noise_level == 0.0 {
        return Err("infadp.loop_noise_penalty weighs the response to the run's observation noise, and this run has none; set noise.level > 0, or loop_noise_penalty: 0".into());
    }
    if obs_filtered {
        return Err("infadp.loop_noise_penalty needs a noise-free twin of each rollout, which an observation filter's memory of past noise rules out; drop env_config.obs_filter, or set loop_noise_penalty: 0".into());
    }
    Ok(())
}
