//! Building blocks shared by the actors: PyTorch-initialised linear layers, activations,
//! an MLP trunk, and a spectrally normalised linear layer.

use candle_core::{D, DType, Module, Tensor, Var};
use candle_nn::{Init, VarBuilder};
use serde::{Deserialize, Serialize};

use super::kernels::LinearAct;

/// `torch.nn.Linear`'s default init: weight and bias U(±1/√fan_in)
/// (kaiming_uniform with a = √5 reduces to this bound).
pub fn linear(
    in_dim: usize,
    out_dim: usize,
    vb: VarBuilder,
) -> candle_core::Result<candle_nn::Linear> {
    let bound = 1.0 / (in_dim as f64).sqrt();
    let w = vb.get_with_hints(
        (out_dim, in_dim),
        "weight",
        Init::Uniform {
            lo: -bound,
            up: bound,
        },
    )?;
    let b = vb.get_with_hints(
        out_dim,
        "bias",
        Init::Uniform {
            lo: -bound,
            up: bound,
        },
    )?;
    Ok(candle_nn::Linear::new(w, Some(b)))
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Relu,
    Gelu,
    Tanh,
}

impl Activation {
    pub fn apply(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            // The fused kernel: one vectorised pass each way instead of scalar erf forward and a
            // dozen ops backward (src/nets/kernels/).
            Activation::Gelu if super::kernels::fused_enabled() => super::kernels::gelu(x),
            _ => self.apply_plain(x),
        }
    }

    /// The same activation for the fused dense layers of `kernels::linear`.
    pub fn fused(self) -> LinearAct {
        match self {
            Activation::Relu => LinearAct::Relu,
            Activation::Gelu => LinearAct::Gelu,
            Activation::Tanh => LinearAct::Tanh,
        }
    }

    /// The activation with plain candle ops (the reference the fused kernels are tested against).
    pub fn apply_plain(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Activation::Relu => x.relu(),
            // PyTorch's nn.GELU default is the exact (erf) form.
            Activation::Gelu => x.gelu_erf(),
            Activation::Tanh => x.tanh(),
        }
    }

    /// σ'(z), differentiable, for the forward-mode Jacobian of LipsNet: GELU's through the fused
    /// op on the CPU, the rest (and GELU on the plain path) with ordinary ops.
    pub fn derivative(&self, z: &Tensor) -> candle_core::Result<Tensor> {
        let fusable = z.device().is_cpu() && matches!(z.dtype(), DType::F32 | DType::F64);
        match self {
            Activation::Gelu if fusable && super::kernels::fused_enabled() => {
                super::kernels::gelu_derivative(z)
            }
            _ => self.derivative_plain(z),
        }
    }

    /// σ'(z) with plain candle ops (the reference the fused GELU derivative is tested against).
    pub fn derivative_plain(&self, z: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Activation::Relu => z.gt(0.0)?.to_dtype(z.dtype()),
            Activation::Tanh => 1.0 - z.tanh()?.sqr()?,
            Activation::Gelu => {
                // d/dz [z Φ(z)] = Φ(z) + z φ(z)
                let cdf = ((z / std::f64::consts::SQRT_2)?.erf()? + 1.0)? * 0.5;
                let pdf =
                    ((z.sqr()? * -0.5)?.exp()? * (1.0 / (2.0 * std::f64::consts::PI).sqrt()))?;
                cdf? + (z * pdf)?
            }
        }
    }
}

/// Hidden layers of an MLP, each followed by the activation (no output layer).
pub struct Trunk {
    pub layers: Vec<candle_nn::Linear>,
    pub act: Activation,
}

impl Trunk {
    pub fn new(
        in_dim: usize,
        hidden: &[usize],
        act: Activation,
        vb: VarBuilder,
    ) -> candle_core::Result<Self> {
        let mut layers = Vec::with_capacity(hidden.len());
        let mut d = in_dim;
        for (i, &h) in hidden.iter().enumerate() {
            layers.push(linear(d, h, vb.pp(i.to_string()))?);
            d = h;
        }
        Ok(Trunk { layers, act })
    }

    pub fn out_dim(&self, in_dim: usize) -> usize {
        self.layers
            .last()
            .map(|l| l.weight().dim(0).unwrap_or(in_dim))
            .unwrap_or(in_dim)
    }

    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        for l in &self.layers {
            h = apply_linear(l, &h, Some(self.act))?;
        }
        Ok(h)
    }
}

/// act(l(x)), or l(x) for `None`: with the fused kernels, one op each way for a [B, I] input
/// (`kernels::dense`); otherwise (and for other ranks) candle's matmul, bias add and activation.
pub fn apply_linear(
    l: &candle_nn::Linear,
    x: &Tensor,
    act: Option<Activation>,
) -> candle_core::Result<Tensor> {
    if let (true, Some(b), 2) = (super::kernels::fused_enabled(), l.bias(), x.rank())
        && x.device().is_cpu()
    {
        let a = act.map(Activation::fused).unwrap_or(LinearAct::Identity);
        return super::kernels::dense(x, l.weight(), b, a);
    }
    let z = l.forward(x)?;
    match act {
        Some(a) => a.apply(&z),
        None => Ok(z),
    }
}

/// Linear layer with spectral normalisation (Miyato et al. 2018) as PyTorch's
/// `torch.nn.utils.spectral_norm`: W_sn = W / σ(W), σ estimated by one power-iteration step per
/// training forward; u and v are buffers (kept in the checkpoint, not trained), so evaluation
/// reuses the last estimate and is deterministic.
pub struct SnLinear {
    weight: Tensor,
    bias: Tensor,
    u: Var,
    v: Var,
    enabled: bool,
}

pub const SN_EPS: f64 = 1e-12;

fn normalize(x: &Tensor) -> candle_core::Result<Tensor> {
    let n = (x.sqr()?.sum_all()?.sqrt()? + SN_EPS)?;
    x.broadcast_div(&n)
}

impl SnLinear {
    pub fn new(
        in_dim: usize,
        out_dim: usize,
        enabled: bool,
        vb: VarBuilder,
    ) -> candle_core::Result<Self> {
        let lin = linear(in_dim, out_dim, vb.clone())?;
        // PyTorch draws u, v from N(0, 1) and normalises them.
        let u_var = buffer(&vb, "sn_u", out_dim)?;
        let v_var = buffer(&vb, "sn_v", in_dim)?;
        Ok(SnLinear {
            weight: lin.weight().clone(),
            bias: lin.bias().expect("has bias").clone(),
            u: u_var,
            v: v_var,
            enabled,
        })
    }

    /// Start the bias at zero instead of PyTorch's U(±1/√fan_in): with a narrow input (the last
    /// ODE layer has act_dim neurons) the default range is ±1, a large constant initial action.
    pub fn zero_bias(&self) -> candle_core::Result<()> {
        Var::from_tensor(&self.bias)?.set(&self.bias.zeros_like()?)
    }

    pub fn forward(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        let w = if self.enabled {
            if train {
                let wd = self.weight.detach();
                let v = normalize(
                    &wd.t()?
                        .matmul(&self.u.as_tensor().unsqueeze(1)?)?
                        .squeeze(1)?,
                )?;
                let u = normalize(&wd.matmul(&v.unsqueeze(1)?)?.squeeze(1)?)?;
                self.u.set(&u)?;
                self.v.set(&v)?;
            }
            let u = self.u.as_tensor().detach();
            let v = self.v.as_tensor().detach();
            let sigma = u
                .unsqueeze(0)?
                .matmul(&self.weight.matmul(&v.unsqueeze(1)?)?)?
                .squeeze(1)?
                .squeeze(0)?;
            self.weight.broadcast_div(&sigma)?
        } else {
            self.weight.clone()
        };
        x.matmul(&w.t()?)?.broadcast_add(&self.bias)
    }
}

/// Buffers live in the same VarMap as parameters (so checkpoints hold them); the optimiser skips
/// names for which [`is_buffer`] holds. PyTorch draws u, v from N(0, 1) and normalises them.
fn buffer(vb: &VarBuilder, name: &str, dim: usize) -> candle_core::Result<Var> {
    let t = vb.get_with_hints(
        dim,
        name,
        Init::Randn {
            mean: 0.0,
            stdev: 1.0,
        },
    )?;
    let var = Var::from_tensor(&t)?;
    var.set(&normalize(&t.detach())?)?;
    Ok(var)
}

pub fn is_buffer(name: &str) -> bool {
    name.ends_with(".sn_u") || name.ends_with(".sn_v")
}

/// Mean over the batch of a per-sample sum: E_s[Σ_i x_i].
pub fn mean_of_sums(x: &Tensor) -> candle_core::Result<Tensor> {
    x.sum(D::Minus1)?.mean_all()
}

/// Numerically stable softplus: max(x, 0) + log(1 + exp(−|x|)).
pub fn softplus(x: &Tensor) -> candle_core::Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

/// softplus⁻¹(y) = log(exp(y) − 1), for initialising raw parameters at a given effective value.
pub fn inv_softplus(y: f64) -> f64 {
    if y > 20.0 { y } else { y.exp_m1().ln() }
}
