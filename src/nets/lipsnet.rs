//! LipsNet (Song, Duan, Wang, Yin, Li, ICML 2023, "LipsNet: A Smooth and Robust Neural Network
//! with Adaptive Lipschitz Constant for High Accuracy Optimal Control"), as GOPS implements it
//! (`gops/apprfunc/lipsnet.py`): multi-dimensional gradient normalisation (MGN) of an MLP,
//!
//!   f(x) = K(x) · f_raw(x) / (‖J_{f_raw}(x)‖_F + ε),
//!
//! where J_{f_raw}(x) = ∂f_raw/∂x is the per-sample Jacobian [out, in] and ‖·‖_F its Frobenius
//! norm (GOPS: `torch.norm(J, 2, dim=(1, 2))`, the 2-norm of all entries).
//!
//! * **f_raw**: an MLP obs → `hidden` (`activation`) → head.out_dim(act_dim), linear output (the
//!   Gaussian head's log-std goes through MGN as well, as GOPS' `mlp_shared`). Weights as GOPS:
//!   Kaiming-normal (fan-in, ReLU gain) before a ReLU, Xavier-normal (gain 1) otherwise, the
//!   output layer included; biases PyTorch's default U(±1/√fan_in).
//! * **K(x)**: LipsNet-L (`local_lips = true`): an MLP obs → `k_hidden` (tanh) → 1 → softplus,
//!   Xavier-normal weights, PyTorch-default biases, the last bias shifted by `k_init` (GOPS adds
//!   `lips_init_value` to it, so K starts near softplus(k_init) = 1.31 for k_init = 1).
//!   LipsNet-G (`local_lips = false`): one trainable scalar k = k_init, K = softplus(k).
//!   Its parameters live under `k_net.` so an optimiser can give them their own rate `k_lr`.
//! * **Penalty**: λ·mean_batch(K(x)²) (GOPS adds it through a backward hook; here it is
//!   returned for the actor loss).
//!
//! candle's backward detaches gradients (no double backward), so J is built from ordinary
//! tensor ops with the pre-activations z_k of the forward pass,
//!
//!   J = W_L · D_{L−1} · W_{L−1} ··· D_1 · W_1,   D_k = diag(σ′(z_k)),
//!
//! accumulated from the input side (J ← D_k W_k J) or from the output side
//! (G ← G D_k W_k), whichever is cheaper (input side when in ≤ out). A single first-order
//! backward then differentiates through ‖J‖ exactly (σ′ of ReLU is a constant 0/1 mask).

use candle_core::{D, Module, Tensor};
use candle_nn::init::{FanInOut, NonLinearity, NormalOrUniform};
use candle_nn::{Init, VarBuilder};
use serde::{Deserialize, Serialize};

use super::actor::{Actor, Head, check_lambda, check_sizes};
use super::layers::{Activation, softplus};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LipsNetConfig {
    /// Hidden sizes of f_raw (GOPS INFADP-LQR example: [64, 64]).
    pub hidden: Vec<usize>,
    /// Hidden activation of f_raw (GOPS example: relu; gelu here as the other actors).
    pub activation: Activation,
    /// true: LipsNet-L, K(x) from a tanh MLP; false: LipsNet-G, one global K.
    pub local_lips: bool,
    /// Hidden sizes of the K network (LipsNet-L only; GOPS example: [32]).
    pub k_hidden: Vec<usize>,
    /// Added to the K network's last bias (L) or the initial raw k (G); GOPS `lips_init_value`
    /// (example: 1). The initial K is about softplus(k_init).
    pub k_init: f64,
    /// Weight λ of the penalty λ·E[K(x)²] (GOPS example `lambda`: 1e-3).
    pub lambda: f64,
    /// ε of the denominator ‖J‖_F + ε (GOPS policies and example: 1e-4).
    pub eps: f64,
    /// Learning rate of the K network's parameters (those under `k_net.`), read by the
    /// algorithm (GOPS example `lips_learning_rate`: 1e-5, with policy rate 3e-5).
    pub k_lr: f64,
}

impl Default for LipsNetConfig {
    fn default() -> Self {
        LipsNetConfig {
            hidden: vec![64, 64],
            activation: Activation::Gelu,
            local_lips: true,
            k_hidden: vec![32],
            k_init: 1.0,
            lambda: 1e-3,
            eps: 1e-4,
            k_lr: 1e-5,
        }
    }
}

impl LipsNetConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_sizes("nets.lipsnet.hidden", &self.hidden)?;
        check_sizes("nets.lipsnet.k_hidden", &self.k_hidden)?;
        if !self.k_init.is_finite() {
            return Err(format!(
                "nets.lipsnet.k_init must be finite (got {})",
                self.k_init
            ));
        }
        check_lambda("nets.lipsnet.lambda", self.lambda)?;
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return Err(format!("nets.lipsnet.eps must be > 0 (got {})", self.eps));
        }
        if !(self.k_lr.is_finite() && self.k_lr > 0.0) {
            return Err(format!("nets.lipsnet.k_lr must be > 0 (got {})", self.k_lr));
        }
        Ok(())
    }
}

/// Which side the Jacobian product is accumulated from; both give the same J.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JacobianOrder {
    /// J ← D_k W_k J from the input: cost ∝ in per layer.
    InputSide,
    /// G ← G D_k W_k from the output: cost ∝ out per layer.
    OutputSide,
}

/// GOPS' weight init: Kaiming-normal (fan-in, ReLU gain √2) when a ReLU follows, else
/// Xavier-normal with gain 1; bias PyTorch default U(±1/√fan_in), shifted by `bias_shift`.
pub(crate) fn gops_linear(
    in_dim: usize,
    out_dim: usize,
    relu_follows: bool,
    bias_shift: f64,
    vb: VarBuilder,
) -> candle_core::Result<candle_nn::Linear> {
    let w_init = if relu_follows {
        Init::Kaiming {
            dist: NormalOrUniform::Normal,
            fan: FanInOut::FanIn,
            non_linearity: NonLinearity::ReLU,
        }
    } else {
        Init::Randn {
            mean: 0.0,
            stdev: (2.0 / (in_dim + out_dim) as f64).sqrt(),
        }
    };
    let w = vb.get_with_hints((out_dim, in_dim), "weight", w_init)?;
    let bound = 1.0 / (in_dim as f64).sqrt();
    let b = vb.get_with_hints(
        out_dim,
        "bias",
        Init::Uniform {
            lo: bias_shift - bound,
            up: bias_shift + bound,
        },
    )?;
    Ok(candle_nn::Linear::new(w, Some(b)))
}

/// K(x): a tanh MLP ending in softplus (L), or one softplus scalar (G).
enum KNet {
    Local(Vec<candle_nn::Linear>),
    Global(Tensor),
}

pub struct LipsNet {
    /// f_raw's layers, the last one the (linear) output layer.
    f_net: Vec<candle_nn::Linear>,
    act: Activation,
    k_net: KNet,
    cfg: LipsNetConfig,
    obs_dim: usize,
    out_dim: usize,
    head: Head,
}

impl LipsNet {
    pub fn new(
        cfg: &LipsNetConfig,
        obs_dim: usize,
        act_dim: usize,
        head: Head,
        vb: VarBuilder,
    ) -> candle_core::Result<Self> {
        if let Err(e) = cfg.validate() {
            candle_core::bail!("{e}");
        }
        let out_dim = head.out_dim(act_dim);
        let relu = cfg.activation == Activation::Relu;
        let mut f_net = Vec::with_capacity(cfg.hidden.len() + 1);
        let mut d = obs_dim;
        let vf = vb.pp("f_net");
        for (i, &h) in cfg.hidden.iter().enumerate() {
            f_net.push(gops_linear(d, h, relu, 0.0, vf.pp(i.to_string()))?);
            d = h;
        }
        f_net.push(gops_linear(
            d,
            out_dim,
            false,
            0.0,
            vf.pp(cfg.hidden.len().to_string()),
        )?);
        let vk = vb.pp("k_net");
        let k_net = if cfg.local_lips {
            let mut layers = Vec::with_capacity(cfg.k_hidden.len() + 1);
            let mut d = obs_dim;
            for (i, &h) in cfg.k_hidden.iter().enumerate() {
                layers.push(gops_linear(d, h, false, 0.0, vk.pp(i.to_string()))?);
                d = h;
            }
            layers.push(gops_linear(
                d,
                1,
                false,
                cfg.k_init,
                vk.pp(cfg.k_hidden.len().to_string()),
            )?);
            KNet::Local(layers)
        } else {
            KNet::Global(vk.get_with_hints(1, "k", Init::Const(cfg.k_init))?)
        };
        Ok(LipsNet {
            f_net,
            act: cfg.activation,
            k_net,
            cfg: cfg.clone(),
            obs_dim,
            out_dim,
            head,
        })
    }

    /// K(x) > 0, [B, 1].
    pub fn k_value(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        match &self.k_net {
            KNet::Local(layers) => {
                let mut h = obs.clone();
                let n = layers.len();
                for (i, l) in layers.iter().enumerate() {
                    h = l.forward(&h)?;
                    if i + 1 < n {
                        h = h.tanh()?;
                    }
                }
                softplus(&h)
            }
            KNet::Global(k) => softplus(k)?
                .unsqueeze(0)?
                .broadcast_as((obs.dim(0)?, 1))?
                .contiguous(),
        }
    }

    /// f_raw(x) [B, out] and the hidden pre-activations z_k.
    fn f_raw_with_pre(&self, obs: &Tensor) -> candle_core::Result<(Tensor, Vec<Tensor>)> {
        let mut h = obs.clone();
        let mut pre = Vec::with_capacity(self.f_net.len() - 1);
        let n = self.f_net.len();
        for (i, l) in self.f_net.iter().enumerate() {
            let z = l.forward(&h)?;
            if i + 1 < n {
                h = self.act.apply(&z)?;
                pre.push(z);
            } else {
                h = z;
            }
        }
        Ok((h, pre))
    }

    /// The unnormalised MLP f_raw(x), [B, out].
    pub fn f_raw(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        Ok(self.f_raw_with_pre(obs)?.0)
    }

    fn jacobian_from_pre(
        &self,
        pre: &[Tensor],
        b: usize,
        order: JacobianOrder,
    ) -> candle_core::Result<Tensor> {
        let ws: Vec<&Tensor> = self.f_net.iter().map(|l| l.weight()).collect();
        mlp_jacobian(&ws, self.act, pre, b, order)
    }

    /// The cheaper accumulation order for this network's sizes.
    pub fn jacobian_order(&self) -> JacobianOrder {
        if self.obs_dim <= self.out_dim {
            JacobianOrder::InputSide
        } else {
            JacobianOrder::OutputSide
        }
    }

    /// Per-sample Jacobian ∂f_raw/∂x, [B, out, in], differentiable w.r.t. the parameters and x.
    pub fn jacobian(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        self.jacobian_with(obs, self.jacobian_order())
    }

    /// [`Self::jacobian`] accumulated in the given order.
    pub fn jacobian_with(&self, obs: &Tensor, order: JacobianOrder) -> candle_core::Result<Tensor> {
        let (_, pre) = self.f_raw_with_pre(obs)?;
        self.jacobian_from_pre(&pre, obs.dim(0)?, order)
    }

    /// The MGN output K·f_raw/(‖J‖_F + ε) [B, out] and K [B, 1].
    pub fn mgn(&self, obs: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let b = obs.dim(0)?;
        let (f, pre) = self.f_raw_with_pre(obs)?;
        let j = self.jacobian_from_pre(&pre, b, self.jacobian_order())?;
        let norm = j.sqr()?.sum((1, 2))?.sqrt()?.unsqueeze(1)?; // [B, 1]
        let k = self.k_value(obs)?;
        let y = f
            .broadcast_mul(&k)?
            .broadcast_div(&(norm + self.cfg.eps)?)?;
        Ok((y, k))
    }

    pub fn config(&self) -> &LipsNetConfig {
        &self.cfg
    }
}

/// The per-sample Jacobian [B, out, in] of an MLP whose layers have weights `ws` ([out, in]
/// each, the last one linear) and hidden pre-activations `pre`, built from ordinary tensor ops
/// so one first-order backward differentiates it: J = W_L·D_{L−1}·W_{L−1}···D_1·W_1.
pub(crate) fn mlp_jacobian(
    ws: &[&Tensor],
    act: Activation,
    pre: &[Tensor],
    b: usize,
    order: JacobianOrder,
) -> candle_core::Result<Tensor> {
    let (in_dim, out_dim) = (ws[0].dim(1)?, ws[ws.len() - 1].dim(0)?);
    let n = ws.len();
    match order {
        JacobianOrder::InputSide => {
            // Jᵀ [B, in, h]: starts as W_1ᵀ, then ⊙ σ′(z_k) and · W_{k+1}ᵀ.
            let mut jt = ws[0]
                .t()?
                .unsqueeze(0)?
                .broadcast_as((b, in_dim, ws[0].dim(0)?))?;
            for k in 0..n - 1 {
                let dk = act.derivative(&pre[k])?.unsqueeze(1)?;
                let h = ws[k + 1].dim(1)?;
                let masked = jt.broadcast_mul(&dk)?.reshape((b * in_dim, h))?;
                jt = masked
                    .matmul(&ws[k + 1].t()?)?
                    .reshape((b, in_dim, ws[k + 1].dim(0)?))?;
            }
            jt.transpose(1, 2)?.contiguous()
        }
        JacobianOrder::OutputSide => {
            // G [B, out, h]: starts as W_L, then ⊙ σ′(z_k) and · W_k.
            let mut g = ws[n - 1]
                .unsqueeze(0)?
                .broadcast_as((b, out_dim, ws[n - 1].dim(1)?))?;
            for k in (0..n - 1).rev() {
                let dk = act.derivative(&pre[k])?.unsqueeze(1)?;
                let h = ws[k].dim(0)?;
                let masked = g.broadcast_mul(&dk)?.reshape((b * out_dim, h))?;
                g = masked.matmul(ws[k])?.reshape((b, out_dim, ws[k].dim(1)?))?;
            }
            g.contiguous()
        }
    }
}

impl Actor for LipsNet {
    fn state_dim(&self) -> usize {
        0
    }
    fn head(&self) -> Head {
        self.head
    }
    fn forward_raw(
        &self,
        obs: &Tensor,
        _state: Option<&Tensor>,
        _train: bool,
    ) -> candle_core::Result<(Tensor, Option<Tensor>, Tensor)> {
        let (y, k) = self.mgn(obs)?;
        let penalty = (k.sqr()?.mean_all()? * self.cfg.lambda)?;
        debug_assert_eq!(y.dim(D::Minus1)?, self.out_dim);
        Ok((y, None, penalty))
    }
}
