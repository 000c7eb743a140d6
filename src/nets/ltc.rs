//! PLACEHOLDER: being written (issue 3). Replaced before commit.
use super::{Actor, Head};
use candle_core::Tensor;
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LtcConfig {}

impl LtcConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        Ok(())
    }
}

pub struct Ltc;

impl Ltc {
    pub fn new(
        _cfg: &LtcConfig,
        _obs_dim: usize,
        _act_dim: usize,
        _head: Head,
        _vb: VarBuilder,
    ) -> candle_core::Result<Self> {
        candle_core::bail!("ltc is not built yet")
    }
}

impl Actor for Ltc {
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
        candle_core::bail!("ltc is not built yet")
    }
}
