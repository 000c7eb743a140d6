//! Actor networks. Every actor is a config struct + `new(cfg, vb)` + `forward`, and plugs into
//! every algorithm through [`Actor`]: the algorithm adds [`ActorOut::penalty`] to its actor loss
//! and handles the recurrent state (zero in updates, carried in rollouts, reset per episode).

pub mod kernels;
pub mod layers;
pub mod lipsnet;
pub mod ltc;
pub mod mlp;
pub mod retention;
pub mod smode;

use candle_core::{D, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

pub use layers::Activation;
pub use lipsnet::LipsNetConfig;
pub use ltc::LtcConfig;
pub use mlp::MlpConfig;
pub use smode::SmodeConfig;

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

pub const NET_NAMES: &[&str] = &["mlp", "lipsnet", "ltc", "smode"];

pub fn canonical_net(name: &str) -> Result<&'static str> {
    let lower = name.to_ascii_lowercase();
    let lower = if lower == "lipsnet-l" {
        "lipsnet".to_string()
    } else {
        lower
    };
    NET_NAMES
        .iter()
        .copied()
        .find(|n| *n == lower)
        .ok_or_else(|| Error::UnknownName {
            kind: "net",
            name: name.to_string(),
            valid: NET_NAMES.join(", "),
        })
}

/// Per-network settings; only the section of the chosen net is used.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct NetsConfig {
    pub mlp: MlpConfig,
    pub smode: SmodeConfig,
    pub lipsnet: LipsNetConfig,
    pub ltc: LtcConfig,
}

impl NetsConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.mlp.validate()?;
        self.smode.validate()?;
        self.lipsnet.validate()?;
        self.ltc.validate()?;
        Ok(())
    }
}

/// Build the named actor under `vb` (its variables get that prefix).
pub fn build_actor(
    net: &str,
    cfg: &NetsConfig,
    obs_dim: usize,
    act_dim: usize,
    head: Head,
    vb: VarBuilder,
) -> Result<Box<dyn Actor>> {
    Ok(match canonical_net(net)? {
        "mlp" => Box::new(mlp::MlpActor::new(&cfg.mlp, obs_dim, act_dim, head, vb)?),
        "smode" => Box::new(smode::Smode::new(&cfg.smode, obs_dim, act_dim, head, vb)?),
        "lipsnet" => Box::new(lipsnet::LipsNet::new(
            &cfg.lipsnet,
            obs_dim,
            act_dim,
            head,
            vb,
        )?),
        "ltc" => Box::new(ltc::Ltc::new(&cfg.ltc, obs_dim, act_dim, head, vb)?),
        _ => unreachable!("canonical_net returns only known names"),
    })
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
