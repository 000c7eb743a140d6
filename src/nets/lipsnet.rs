//! PLACEHOLDER: being written (issue 3). Replaced before commit.
use super::{Actor, Head};
use candle_core::Tensor;
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LipsNetConfig {}

impl LipsNetConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        Ok(())
    }
}

pub struct LipsNet;

impl LipsNet {
    pub fn new(
        _cfg: &LipsNetConfig,
        _obs_dim: usize,
        _act_dim: usize,
        _head: Head,
        _vb: VarBuilder,
    ) -> candle_core::Result<Self> {
        candle_core::bail!("lipsnet is not built yet")
    }
}

impl Actor for LipsNet {
    fn state_dim(&self) -> usize {
        0
    }
    fn head(&self) -> Head {
        Head::Deterministic
    }
    fn forward_raw(
        &self,
        _obs: &Tensor,
        _state: Option<&Tensor>,
        _train: bool,
    ) -> candle_core::Result<(Tensor, Option<Tensor>, Tensor)> {
        candle_core::bail!("lipsnet is not built yet")
    }
}
