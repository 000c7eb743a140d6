//! Actor networks. Every actor is a config struct + `new(cfg, vb)` + `forward`, and plugs into
//! every algorithm through [`Actor`] ([`actor`]). This module composes them: [`NetKind`] names
//! them, [`NetsConfig`] is the scenario's `nets:` section, [`build_actor`] builds one. The
//! networks import [`actor`] and [`layers`], never this module.

pub mod actor;
pub mod kernels;
pub mod kind;
pub mod layers;
pub mod lipsnet;
pub mod lipsnet_pp;
pub mod ltc;
pub mod mlp;
pub mod retention;
pub mod sensitivity;
pub mod smode;

use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use crate::Result;

pub(crate) use actor::check_sizes;
pub use actor::{Actor, ActorOut, Head, LOG_STD_MAX, LOG_STD_MIN};
pub use kind::NetKind;
pub use layers::Activation;
pub use lipsnet::LipsNetConfig;
pub use lipsnet_pp::LipsNetPpConfig;
pub use ltc::LtcConfig;
pub use mlp::MlpConfig;
pub use smode::SmodeConfig;

/// Per-network settings; only the section of the chosen net is used.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct NetsConfig {
    pub mlp: MlpConfig,
    pub smode: SmodeConfig,
    pub lipsnet: LipsNetConfig,
    /// Written to config.yaml only when set, so a grid started by a build without LipsNet++
    /// (whose config.yaml has no such section) continues with this one.
    #[serde(skip_serializing_if = "LipsNetPpConfig::is_default")]
    pub lipsnet_pp: LipsNetPpConfig,
    pub ltc: LtcConfig,
}

/// A set of the actor's variables that gets its own optimiser and learning rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamGroup {
    /// Variable-name prefix below `actor.` (e.g. `k_net.`).
    pub prefix: &'static str,
    /// Checkpoint prefix of the group's optimiser state.
    pub checkpoint: &'static str,
    pub lr: f64,
}

impl NetsConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.mlp.validate()?;
        self.smode.validate()?;
        self.lipsnet.validate()?;
        self.lipsnet_pp.validate()?;
        self.ltc.validate()?;
        Ok(())
    }

    /// Parts of `net` trained at their own learning rate, beside the actor's main optimiser.
    /// LipsNet's K network uses `nets.lipsnet.k_lr` (GOPS `lips_learning_rate`).
    pub fn param_groups(&self, net: NetKind) -> Vec<ParamGroup> {
        match net {
            NetKind::LipsNet => vec![ParamGroup {
                prefix: "k_net.",
                checkpoint: "opt.actor_k.",
                lr: self.lipsnet.k_lr,
            }],
            NetKind::Mlp | NetKind::LipsNetPp | NetKind::Ltc | NetKind::Smode => Vec::new(),
        }
    }
}

/// Build the actor `net` under `vb` (its variables get that prefix).
pub fn build_actor(
    net: NetKind,
    cfg: &NetsConfig,
    obs_dim: usize,
    act_dim: usize,
    head: Head,
    vb: VarBuilder,
) -> Result<Box<dyn Actor>> {
    Ok(match net {
        NetKind::Mlp => Box::new(mlp::MlpActor::new(&cfg.mlp, obs_dim, act_dim, head, vb)?),
        NetKind::Smode => Box::new(smode::Smode::new(&cfg.smode, obs_dim, act_dim, head, vb)?),
        NetKind::LipsNet => Box::new(lipsnet::LipsNet::new(
            &cfg.lipsnet,
            obs_dim,
            act_dim,
            head,
            vb,
        )?),
        NetKind::Ltc => Box::new(ltc::Ltc::new(&cfg.ltc, obs_dim, act_dim, head, vb)?),
        NetKind::LipsNetPp => Box::new(lipsnet_pp::LipsNetPp::new(
            &cfg.lipsnet_pp,
            obs_dim,
            act_dim,
            head,
            vb,
        )?),
    })
}
