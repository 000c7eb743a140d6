//! LipsNet++ (Song et al., ICML 2025, "Unifying Filter and Controller into a Policy Network";
//! reference `xjsong99/LipsNet_v2`, `LipsNet++.py`): a learned Fourier filter over a window of
//! the last T observations, then an MLP controller on the filtered current observation.
//!
//!   X ∈ R^{T×D},  X[0] = o_t, X[1] = o_{t−1}, …          (the window, newest first)
//!   X̂ = rfft2(X) (ortho),  Ŷ = W ⊙ X̂,  X̃ = irfft2(Ŷ) (ortho)   (W: learned complex kernel)
//!   a = MLP(X̃[0])
//!   penalty = λ_t·Σ|W|² + λ_k·mean_b ‖∂MLP/∂x (X̃[0] detached)‖_F
//!
//! The 1-D variant (`fft_2d: false`) transforms over time only, W of shape [T/2+1, D].
//!
//! candle has no FFT. The filter is linear in X for a fixed W, so both transforms are products
//! with real DFT matrices, built once:
//!   Re X̂ = X·C,  Im X̂ = X·S,  X̃[0] = Re Ŷ·A_re + Im Ŷ·A_im.
//! Only time index 0 of the inverse is needed. With Z_l = Σ_k Ŷ[k, l]/√T (the inverse over time
//! at t = 0), the inverse real transform over the last axis is
//!   X̃[0, d] = (1/√D)·Σ_l c_l·(Re Z_l·cos(2πld/D) − Im Z_l·sin(2πld/D)),
//! with c_l = 1 for the DC and (even D) Nyquist bins and 2 otherwise. The sine vanishes on those
//! two bins, so their imaginary parts are ignored, as irfft does. tests/nets_lipsnet_pp.rs
//! checks this against a direct complex DFT.
//!
//! The window lives in the actor's recurrent state: the previous T − 1 observations, newest
//! first, [B, (T−1)·D]. Rollouts carry it, the replay stores it, and resume restores it like any
//! other state. The zero state (an episode's start) means zero observations before the first
//! one; the reference's wrapper that fills the window is not published.
//!
//! From the reference: kernel initialised to 1 + i·N(0, 1)·`kernel_scale` (0.02), so the filter
//! starts close to identity; λ_t = 0.1, λ_k = 0; Kaiming/Xavier MLP initialisation as LipsNet's.
//! Assumed here: the window T = 10 (the reference's example; it has no default), hidden [64, 64]
//! gelu (LipsNet's), a linear MLP output before the head's tanh (the reference ends in tanh),
//! and no input normalisation (the reference's default "none").

use candle_core::{D, DType, Device, Module, Tensor};
use candle_nn::{Init, VarBuilder};
use serde::{Deserialize, Serialize};

use super::actor::{Actor, Head, check_lambda, check_sizes};
use super::layers::Activation;
use super::lipsnet::{JacobianOrder, gops_linear, mlp_jacobian};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LipsNetPpConfig {
    /// T, observations in the filter's window (the current one included).
    pub window: usize,
    /// true: the 2-D transform over (time, observation), the reference's default; false:
    /// over time only.
    pub fft_2d: bool,
    /// Std of the kernel's initial imaginary part (the real part starts at 1).
    pub kernel_scale: f64,
    /// λ_t, weight of Σ|W|² over the kernel's real and imaginary parts.
    pub lambda_t: f64,
    /// λ_k, weight of the controller's mean Jacobian norm (0: not computed).
    pub lambda_k: f64,
    /// Hidden sizes of the controller MLP.
    pub hidden: Vec<usize>,
    pub activation: Activation,
}

impl Default for LipsNetPpConfig {
    fn default() -> Self {
        LipsNetPpConfig {
            window: 10,
            fft_2d: true,
            kernel_scale: 0.02,
            lambda_t: 0.1,
            lambda_k: 0.0,
            hidden: vec![64, 64],
            activation: Activation::Gelu,
        }
    }
}

impl LipsNetPpConfig {
    pub fn is_default(&self) -> bool {
        *self == LipsNetPpConfig::default()
    }

    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.window == 0 || self.window > 1000 {
            return Err(format!(
                "nets.lipsnet_pp.window must be between 1 and 1000 observations (got {}); 1 is no history",
                self.window
            ));
        }
        check_lambda("nets.lipsnet_pp.lambda_t", self.lambda_t)?;
        check_lambda("nets.lipsnet_pp.lambda_k", self.lambda_k)?;
        check_lambda("nets.lipsnet_pp.kernel_scale", self.kernel_scale)?;
        check_sizes("nets.lipsnet_pp.hidden", &self.hidden)
    }
}

/// The filter's real DFT operators for a window of `t` × `d` (see the module docs).
pub struct DftOperators {
    /// [T·D, F]: Re and Im of the forward transform, F frequency bins.
    pub fwd_re: Tensor,
    pub fwd_im: Tensor,
    /// [F, D]: the inverse at time 0 from Re and Im of the filtered spectrum.
    pub inv_re: Tensor,
    pub inv_im: Tensor,
}

/// c_l of a real inverse transform of length n: DC and (even n) Nyquist once, others twice.
fn hermitian_weight(l: usize, n: usize) -> f64 {
    if l == 0 || (n.is_multiple_of(2) && l == n / 2) {
        1.0
    } else {
        2.0
    }
}

impl DftOperators {
    /// Frequency bins of the kernel: T·(D/2+1) for the 2-D transform, (T/2+1)·D for 1-D.
    pub fn bins(t: usize, d: usize, fft_2d: bool) -> usize {
        if fft_2d {
            t * (d / 2 + 1)
        } else {
            (t / 2 + 1) * d
        }
    }

    /// The operators for windows of `t` × `d`, in `dtype`.
    pub fn new(
        t: usize,
        d: usize,
        fft_2d: bool,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Self> {
        let f = Self::bins(t, d, fft_2d);
        let (mut cr, mut ci) = (vec![0f64; t * d * f], vec![0f64; t * d * f]);
        let (mut ar, mut ai) = (vec![0f64; f * d], vec![0f64; f * d]);
        let tau = std::f64::consts::TAU;
        if fft_2d {
            // Bin (k, l), k < T, l ≤ D/2, is column k·(D/2+1) + l.
            let (lb, norm) = (d / 2 + 1, 1.0 / ((t * d) as f64).sqrt());
            for k in 0..t {
                for l in 0..lb {
                    let col = k * lb + l;
                    for tt in 0..t {
                        for dd in 0..d {
                            let th =
                                tau * ((k * tt) as f64 / t as f64 + (l * dd) as f64 / d as f64);
                            cr[(tt * d + dd) * f + col] = th.cos() * norm;
                            ci[(tt * d + dd) * f + col] = -th.sin() * norm;
                        }
                    }
                    let c = hermitian_weight(l, d) * norm;
                    for dd in 0..d {
                        let ph = tau * (l * dd) as f64 / d as f64;
                        ar[col * d + dd] = c * ph.cos();
                        ai[col * d + dd] = -c * ph.sin();
                    }
                }
            }
        } else {
            // Bin (k, d), k ≤ T/2, is column k·D + d; the inverse at t = 0 is Σ_k c_k·Re Ŷ/√T.
            let (kb, norm) = (t / 2 + 1, 1.0 / (t as f64).sqrt());
            for k in 0..kb {
                for dd in 0..d {
                    let col = k * d + dd;
                    for tt in 0..t {
                        let th = tau * (k * tt) as f64 / t as f64;
                        cr[(tt * d + dd) * f + col] = th.cos() * norm;
                        ci[(tt * d + dd) * f + col] = -th.sin() * norm;
                    }
                    ar[col * d + dd] = hermitian_weight(k, t) * norm;
                }
            }
        }
        let m = |v: Vec<f64>, r: usize, c: usize| Tensor::from_vec(v, (r, c), dev)?.to_dtype(dtype);
        Ok(DftOperators {
            fwd_re: m(cr, t * d, f)?,
            fwd_im: m(ci, t * d, f)?,
            inv_re: m(ar, f, d)?,
            inv_im: m(ai, f, d)?,
        })
    }
}

pub struct LipsNetPp {
    cfg: LipsNetPpConfig,
    dft: DftOperators,
    /// The kernel W's real and imaginary parts, [F].
    kernel_re: Tensor,
    kernel_im: Tensor,
    /// The controller, the last layer linear.
    mlp: Vec<candle_nn::Linear>,
    obs_dim: usize,
    head: Head,
}

impl LipsNetPp {
    pub fn new(
        cfg: &LipsNetPpConfig,
        obs_dim: usize,
        act_dim: usize,
        head: Head,
        vb: VarBuilder,
    ) -> candle_core::Result<Self> {
        if let Err(e) = cfg.validate() {
            candle_core::bail!("{e}");
        }
        let f = DftOperators::bins(cfg.window, obs_dim, cfg.fft_2d);
        let dft = DftOperators::new(cfg.window, obs_dim, cfg.fft_2d, vb.dtype(), vb.device())?;
        let vf = vb.pp("filter");
        let kernel_re = vf.get_with_hints(f, "kernel_re", Init::Const(1.0))?;
        let kernel_im = vf.get_with_hints(
            f,
            "kernel_im",
            Init::Randn {
                mean: 0.0,
                stdev: cfg.kernel_scale,
            },
        )?;
        let relu = cfg.activation == Activation::Relu;
        let vm = vb.pp("mlp");
        let mut mlp = Vec::with_capacity(cfg.hidden.len() + 1);
        let mut d = obs_dim;
        for (i, &h) in cfg.hidden.iter().enumerate() {
            mlp.push(gops_linear(d, h, relu, 0.0, vm.pp(i.to_string()))?);
            d = h;
        }
        let n = cfg.hidden.len().to_string();
        mlp.push(gops_linear(d, head.out_dim(act_dim), false, 0.0, vm.pp(n))?);
        Ok(LipsNetPp {
            cfg: cfg.clone(),
            dft,
            kernel_re,
            kernel_im,
            mlp,
            obs_dim,
            head,
        })
    }

    /// X̃[0] [B, D], the filtered current observation of windows `x` [B, T·D] (newest first).
    pub fn filter(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let xr = x.matmul(&self.dft.fwd_re)?;
        let xi = x.matmul(&self.dft.fwd_im)?;
        // Ŷ = W ⊙ X̂ in real arithmetic.
        let yr = (xr.broadcast_mul(&self.kernel_re)? - xi.broadcast_mul(&self.kernel_im)?)?;
        let yi = (xr.broadcast_mul(&self.kernel_im)? + xi.broadcast_mul(&self.kernel_re)?)?;
        yr.matmul(&self.dft.inv_re)? + yi.matmul(&self.dft.inv_im)?
    }

    /// The controller's output [B, out] and its hidden pre-activations.
    fn controller(&self, x: &Tensor) -> candle_core::Result<(Tensor, Vec<Tensor>)> {
        let mut h = x.clone();
        let mut pre = Vec::with_capacity(self.mlp.len() - 1);
        for (i, l) in self.mlp.iter().enumerate() {
            let z = l.forward(&h)?;
            if i + 1 < self.mlp.len() {
                h = self.cfg.activation.apply(&z)?;
                pre.push(z);
            } else {
                h = z;
            }
        }
        Ok((h, pre))
    }

    /// The window [B, T·D] from the current observation and the state (zero when None).
    pub fn window(&self, obs: &Tensor, state: Option<&Tensor>) -> candle_core::Result<Tensor> {
        let s = self.state_dim();
        if s == 0 {
            return Ok(obs.clone());
        }
        let past = match state {
            Some(st) => st.clone(),
            None => Tensor::zeros((obs.dim(0)?, s), obs.dtype(), obs.device())?,
        };
        Tensor::cat(&[obs, &past], D::Minus1)
    }

    pub fn config(&self) -> &LipsNetPpConfig {
        &self.cfg
    }
}

impl Actor for LipsNetPp {
    fn state_dim(&self) -> usize {
        (self.cfg.window - 1) * self.obs_dim
    }
    /// The window is a delay line, not an ODE state: no retention diagnostics for it.
    fn state_layers(&self) -> Vec<usize> {
        Vec::new()
    }
    fn head(&self) -> Head {
        self.head
    }
    fn forward_raw(
        &self,
        obs: &Tensor,
        state: Option<&Tensor>,
        train: bool,
    ) -> candle_core::Result<(Tensor, Option<Tensor>, Tensor)> {
        let x = self.window(obs, state)?;
        let filtered = self.filter(&x)?;
        let (out, _) = self.controller(&filtered)?;
        let next = match self.state_dim() {
            0 => None,
            s => Some(x.narrow(D::Minus1, 0, s)?),
        };
        let kernel = (self.kernel_re.sqr()?.sum_all()? + self.kernel_im.sqr()?.sum_all()?)?;
        let mut penalty = (kernel * self.cfg.lambda_t)?;
        if train && self.cfg.lambda_k > 0.0 {
            let (_, pre) = self.controller(&filtered.detach())?;
            let ws: Vec<&Tensor> = self.mlp.iter().map(|l| l.weight()).collect();
            let order = JacobianOrder::OutputSide;
            let j = mlp_jacobian(&ws, self.cfg.activation, &pre, obs.dim(0)?, order)?;
            let norm = j.sqr()?.sum((1, 2))?.sqrt()?.mean_all()?;
            penalty = (penalty + (norm * self.cfg.lambda_k)?)?;
        }
        Ok((out, next, penalty))
    }
}
