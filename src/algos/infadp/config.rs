//! INFADP's settings (`infadp:` in a scenario): every hyperparameter of src/algos/infadp.rs,
//! with its default and the checks a scenario's values must pass.

use serde::{Deserialize, Serialize};

use crate::algos::settings::{ActorState, LoopConfig};
use crate::nets::layers::Activation;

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
    /// same s_0 and actor state that sees noise-free observations ([`super::twin`]; a memory's gain is
    /// charged through the loop, which CAPS' one-step terms miss). Left out of config.yaml at 0.
    #[serde(skip_serializing_if = "super::twin::is_zero")]
    pub loop_noise_penalty: f64,
    /// λ_M, weight on the noise-free loop's motion L_motion (0: off): the mean distance of the
    /// twin rollout's successive actions, CAPS' temporal term along the model's closed loop
    /// ([`super::twin`]), so an oscillation of the loop itself is charged, noise or none.
    /// Beyond the paper, GOPS and CAPS. Left out of config.yaml at 0.
    #[serde(skip_serializing_if = "super::twin::is_zero")]
    pub loop_motion_penalty: f64,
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
    pub(super) fn carries(self) -> bool {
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
            loop_motion_penalty: 0.0,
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
        if let Some(g) = self.max_grad_norm
            && !(g.is_finite() && g > 0.0)
        {
            return Err(format!("infadp.max_grad_norm must be > 0 (got {g})"));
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
        for (key, v) in [
            ("loop_noise_penalty", self.loop_noise_penalty),
            ("loop_motion_penalty", self.loop_motion_penalty),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "infadp.{key} must be a finite number >= 0 (got {v}); 0 turns it off"
                ));
            }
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
