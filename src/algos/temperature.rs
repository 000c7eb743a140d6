//! The automatic entropy temperature α of the maximum-entropy algorithms (SAC: Haarnoja et al.
//! 2018, "Soft Actor-Critic Algorithms and Applications" §5; DSAC-T follows it): α = exp(log α)
//! with log α a variable of its own, trained by Adam on
//!
//!   L_α = −log α · mean(ℓ + H̄)        (ℓ = log π(ã|s), detached; softlearning's log-α form)
//!
//! so α grows while the policy's entropy −mean(ℓ) is below the target H̄ and shrinks above it.
//! log α is the variable `log_alpha` of the agent's variable map (saved with its other
//! variables); its Adam's state is saved under `opt.alpha.`.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use candle_nn::{Init, VarBuilder, VarMap};

use super::vars::{restore_adam, save_adam, scalar};
use crate::Result;
use crate::optim::Adam;
use crate::params::vars_with_prefix;

/// Checkpoint prefix of the temperature's optimiser.
const OPT_PREFIX: &str = "opt.alpha.";

pub struct Temperature {
    log_alpha: Var,
    opt: Adam,
    /// H̄.
    target_entropy: f64,
    /// Tune α; false keeps it at its initial value.
    auto: bool,
}

impl Temperature {
    /// log α = ln(`initial_alpha`) as `log_alpha` in `vars` (through `vb`, `vars`' builder),
    /// with its Adam at `lr`, tuned towards `target_entropy` when `auto`.
    pub fn new(
        vars: &VarMap,
        vb: &VarBuilder,
        initial_alpha: f64,
        lr: f64,
        target_entropy: f64,
        auto: bool,
    ) -> Result<Self> {
        vb.get_with_hints(1, "log_alpha", Init::Const(initial_alpha.ln()))?;
        let mut var = vars_with_prefix(vars, "log_alpha");
        let opt = Adam::new(var.clone(), lr)?;
        let log_alpha = var.pop().expect("just created").1;
        Ok(Temperature {
            log_alpha,
            opt,
            target_entropy,
            auto,
        })
    }

    /// α = exp(log α).
    pub fn alpha(&self) -> candle_core::Result<f64> {
        Ok(scalar(&self.log_alpha.as_tensor().squeeze(0)?)?.exp())
    }

    /// L_α = −log α · mean(ℓ + H̄) from the policy's log-probabilities `logp` [B].
    pub fn loss(&self, logp: &Tensor) -> candle_core::Result<Tensor> {
        let ent_gap = (logp.detach() + self.target_entropy)?.mean_all()?;
        (self.log_alpha.as_tensor().squeeze(0)? * ent_gap)?.neg()
    }

    /// Step log α with `grads` of a loss that includes [`Temperature::loss`] (only when tuned).
    pub fn step(&mut self, grads: &GradStore) -> candle_core::Result<()> {
        if self.auto {
            self.opt.step(grads)?;
        }
        Ok(())
    }

    /// The optimiser's state (log α itself is saved with the agent's variables).
    pub fn save_into(&self, out: &mut HashMap<String, Tensor>) -> candle_core::Result<()> {
        save_adam(OPT_PREFIX, &self.opt, out)
    }

    pub fn restore(&mut self, saved: &HashMap<String, Tensor>) -> Result<()> {
        restore_adam(OPT_PREFIX, &mut self.opt, saved)
    }
}
