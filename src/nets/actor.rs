//! The interface every actor network implements, and what one forward returns. The algorithm
//! adds [`ActorOut::penalty`] to its actor loss and handles the recurrent state (stored or zero
//! in updates, carried in rollouts, reset per episode).

use candle_core::{D, Tensor};

/// How the raw network output becomes action parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Head {
    /// a = tanh(out) ∈ [-1, 1]^act_dim (GOPS `DetermPolicy`: INFADP, TD3).
    Deterministic,
    /// (mean, log_std) with log_std clamped to [LOG_STD_MIN, LOG_STD_MAX] (GOPS TanhGauss: DSAC, SAC).
    Gaussian,
}

pub const LOG_STD_MIN: f64 = -20.0;
pub const LOG_STD_MAX: f64 = 0.5;

impl Head {
    pub fn out_dim(&self, act_dim: usize) -> usize {
        match self {
            Head::Deterministic => act_dim,
            Head::Gaussian => 2 * act_dim,
        }
    }
}

/// What one actor forward returns.
pub struct ActorOut {
    /// Deterministic: the action in [-1, 1]. Gaussian: [mean | log_std] along the last dim.
    pub params: Tensor,
    /// Next recurrent state ([B, state_dim]); `None` for stateless nets.
    pub state: Option<Tensor>,
    /// The network's own regulariser, already weighted by its λs (scalar; zero for MLP).
    pub penalty: Tensor,
}

/// A policy network.
pub trait Actor: Send {
    /// Size of the recurrent state (0: stateless).
    fn state_dim(&self) -> usize;
    /// Sizes of the layers the state splits into, in order (SmODE: its three ODE layers; one
    /// layer of `state_dim` by default; none for stateless nets).
    fn state_layers(&self) -> Vec<usize> {
        match self.state_dim() {
            0 => Vec::new(),
            s => vec![s],
        }
    }
    /// Raw output [B, head.out_dim(act_dim)], next state, penalty. `state = None` means zero state.
    /// `train` lets layers with training-only behaviour (spectral-norm power iteration) act.
    fn forward_raw(
        &self,
        obs: &Tensor,
        state: Option<&Tensor>,
        train: bool,
    ) -> candle_core::Result<(Tensor, Option<Tensor>, Tensor)>;
    fn head(&self) -> Head;

    fn forward(
        &self,
        obs: &Tensor,
        state: Option<&Tensor>,
        train: bool,
    ) -> candle_core::Result<ActorOut> {
        let (raw, state, penalty) = self.forward_raw(obs, state, train)?;
        let params = match self.head() {
            Head::Deterministic => raw.tanh()?,
            Head::Gaussian => {
                let a = raw.dim(D::Minus1)? / 2;
                let mean = raw.narrow(D::Minus1, 0, a)?;
                let log_std = raw
                    .narrow(D::Minus1, a, a)?
                    .clamp(LOG_STD_MIN, LOG_STD_MAX)?;
                Tensor::cat(&[&mean, &log_std], D::Minus1)?
            }
        };
        Ok(ActorOut {
            params,
            state,
            penalty,
        })
    }
}

pub(crate) fn check_sizes(what: &str, sizes: &[usize]) -> std::result::Result<(), String> {
    if sizes.iter().any(|&s| s == 0 || s > 65_536) {
        return Err(format!(
            "{what} sizes must be between 1 and 65536 (got {sizes:?})"
        ));
    }
    Ok(())
}

pub(crate) fn check_lambda(what: &str, l: f64) -> std::result::Result<(), String> {
    if !l.is_finite() || l < 0.0 {
        return Err(format!("{what} must be a finite number >= 0 (got {l})"));
    }
    Ok(())
}
