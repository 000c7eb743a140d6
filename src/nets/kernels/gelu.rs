//! `gelu`: the exact (erf) GELU y = x·Φ(x) with its derivative Φ(x) + x·φ(x). candle evaluates
//! it with scalar libm `erf` per element and its backward as ~12 separate ops; for the
//! [256, 256, 256] critics of DSAC-T that was about 45% of an update (docs/performance.md). Here
//! forward and backward are each one loop over a contiguous slice, written branch-free so that
//! LLVM vectorises it (built for AVX-512 / AVX2 and picked at run time).
//!
//! y = x·Φ(x) is GELU's definition (Hendrycks & Gimpel, 2016); here it is `Activation::Gelu`,
//! used in the MLP trunks, critics and input modules (docs/networks.md).
//!
//! `gelu_derivative`: σ′(x) = Φ(x) + x·φ(x) as a differentiable op of its own, with
//! σ″(x) = φ(x)·(2 − x²) as its backward. LipsNet's Jacobian J = W_L·D_{L−1}···D_1·W_1 holds
//! D_k = diag(σ′(z_k)) and is differentiated through (src/nets/lipsnet.rs); written with candle
//! ops σ′ is ten ops forward and about twenty backward, scalar libm `erf` and `exp` among them.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, DType, Layout, Result, Shape, Tensor};

use super::shared::{contiguous, exp_f32, multiversion};

/// Φ(x) and φ(x) = e^{−x²/2}/√(2π) of the standard normal, f32. Φ from erf by Abramowitz &
/// Stegun 7.1.26 (|error| ≤ 1.5e-7 in erf): erf(z) = 1 − t·P(t)·e^{−z²}, t = 1/(1 + p·z), z ≥ 0,
/// with z = |x|/√2, so e^{−z²} is φ's exponential too and one exp serves both.
#[inline(always)]
#[allow(clippy::excessive_precision)] // the published coefficients, as printed
fn normal_cdf_pdf_f32(x: f32) -> (f32, f32) {
    const P: f32 = 0.327_591_1;
    const A1: f32 = 0.254_829_592;
    const A2: f32 = -0.284_496_736;
    const A3: f32 = 1.421_413_741;
    const A4: f32 = -1.453_152_027;
    const A5: f32 = 1.061_405_429;
    const INV_SQRT_2PI: f32 = 0.398_942_28;
    let z = x.abs() * std::f32::consts::FRAC_1_SQRT_2;
    let t = 1.0 / (1.0 + P * z);
    let poly = t * (A1 + t * (A2 + t * (A3 + t * (A4 + t * A5))));
    let e = exp_f32(-z * z);
    // q = (1 − erf(z))/2 = Φ(−|x|)
    let q = 0.5 * poly * e;
    let cdf = if x < 0.0 { q } else { 1.0 - q };
    (cdf, e * INV_SQRT_2PI)
}

multiversion! {
    /// y = x·Φ(x)
    pub(super) fn gelu_fwd_f32(x: &[f32], y: &mut [f32]) {
        for (o, &v) in y.iter_mut().zip(x) {
            *o = v * normal_cdf_pdf_f32(v).0;
        }
    }
}

multiversion! {
    /// dx = g·(Φ(x) + x·φ(x))
    pub(super) fn gelu_bwd_f32(x: &[f32], g: &[f32], dx: &mut [f32]) {
        for ((o, &v), &gv) in dx.iter_mut().zip(x).zip(g) {
            let (cdf, pdf) = normal_cdf_pdf_f32(v);
            *o = gv * (cdf + v * pdf);
        }
    }
}

multiversion! {
    /// In place y = x·Φ(x), with d = Φ(x) + x·φ(x) beside it: one exp serves both, so a layer
    /// that will be differentiated pays for the transcendental part once (`linear`).
    pub(super) fn gelu_fwd_deriv_f32(xy: &mut [f32], d: &mut [f32]) {
        for (o, dv) in xy.iter_mut().zip(d.iter_mut()) {
            let v = *o;
            let (cdf, pdf) = normal_cdf_pdf_f32(v);
            *o = v * cdf;
            *dv = cdf + v * pdf;
        }
    }
}

multiversion! {
    /// In place y = x·Φ(x).
    pub(super) fn gelu_inplace_f32(xy: &mut [f32]) {
        for o in xy.iter_mut() {
            let v = *o;
            *o = v * normal_cdf_pdf_f32(v).0;
        }
    }
}

multiversion! {
    /// d = Φ(x) + x·φ(x)
    pub(super) fn gelu_deriv_fwd_f32(x: &[f32], d: &mut [f32]) {
        for (o, &v) in d.iter_mut().zip(x) {
            let (cdf, pdf) = normal_cdf_pdf_f32(v);
            *o = cdf + v * pdf;
        }
    }
}

multiversion! {
    /// dx = g·φ(x)·(2 − x²), the derivative of Φ(x) + x·φ(x) (φ′(x) = −x·φ(x))
    pub(super) fn gelu_deriv_bwd_f32(x: &[f32], g: &[f32], dx: &mut [f32]) {
        for ((o, &v), &gv) in dx.iter_mut().zip(x).zip(g) {
            let pdf = normal_cdf_pdf_f32(v).1;
            *o = gv * pdf * (2.0 - v * v);
        }
    }
}

// f64 (gradient checks): exact libm erf, no approximation, so finite differences see the same
// function the backward differentiates.
pub(super) fn normal_cdf_pdf_f64(x: f64) -> (f64, f64) {
    let cdf = 0.5 * (1.0 + candle_core::cpu::erf::erf_f64(x * std::f64::consts::FRAC_1_SQRT_2));
    let pdf = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    (cdf, pdf)
}

/// Exact GELU x·Φ(x) as one fused op with a one-pass backward; same values as candle's
/// `gelu_erf` (to ~2e-7 in f32, exactly the libm form in f64). Other dtypes use `gelu_erf`.
pub fn gelu(x: &Tensor) -> Result<Tensor> {
    match x.dtype() {
        DType::F32 | DType::F64 if x.device().is_cpu() => x.contiguous()?.apply_op1(Gelu),
        _ => x.gelu_erf(),
    }
}

/// GELU's derivative Φ(x) + x·φ(x) as one fused op whose backward is σ″(x) = φ(x)·(2 − x²);
/// same values as the candle-op form of `Activation::derivative` (to ~2e-7 in f32). Other
/// dtypes and devices get an error, as the caller falls back to candle ops for them.
pub fn gelu_derivative(x: &Tensor) -> Result<Tensor> {
    match x.dtype() {
        DType::F32 | DType::F64 if x.device().is_cpu() => x.contiguous()?.apply_op1(GeluDeriv),
        dt => candle_core::bail!("gelu_derivative: f32 or f64 on the CPU only (got {dt:?})"),
    }
}

struct Gelu;
struct GeluGrad;
struct GeluDeriv;
struct GeluDerivGrad;

impl CustomOp1 for Gelu {
    fn name(&self) -> &'static str {
        "gelu-fused"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let out = match s {
            CpuStorage::F32(x) => {
                let x = contiguous(x, l, "gelu")?;
                let mut y = vec![0f32; x.len()];
                gelu_fwd_f32(x, &mut y);
                CpuStorage::F32(y)
            }
            CpuStorage::F64(x) => CpuStorage::F64(
                contiguous(x, l, "gelu")?
                    .iter()
                    .map(|&v| v * normal_cdf_pdf_f64(v).0)
                    .collect(),
            ),
            _ => candle_core::bail!("gelu: f32 or f64 only"),
        };
        Ok((out, l.shape().clone()))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(arg.apply_op2_no_bwd(&grad.contiguous()?, &GeluGrad)?))
    }
}

impl CustomOp2 for GeluGrad {
    fn name(&self) -> &'static str {
        "gelu-fused-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        if l1.shape() != l2.shape() {
            candle_core::bail!("gelu grad: shapes {:?} and {:?}", l1.shape(), l2.shape());
        }
        let out = match (s1, s2) {
            (CpuStorage::F32(x), CpuStorage::F32(g)) => {
                let (x, g) = (contiguous(x, l1, "gelu")?, contiguous(g, l2, "gelu")?);
                let mut dx = vec![0f32; x.len()];
                gelu_bwd_f32(x, g, &mut dx);
                CpuStorage::F32(dx)
            }
            (CpuStorage::F64(x), CpuStorage::F64(g)) => {
                let (x, g) = (contiguous(x, l1, "gelu")?, contiguous(g, l2, "gelu")?);
                CpuStorage::F64(
                    x.iter()
                        .zip(g)
                        .map(|(&v, &gv)| {
                            let (cdf, pdf) = normal_cdf_pdf_f64(v);
                            gv * (cdf + v * pdf)
                        })
                        .collect(),
                )
            }
            _ => candle_core::bail!("gelu: f32 or f64 of one dtype"),
        };
        Ok((out, l1.shape().clone()))
    }
}

/// One contiguous f32 or f64 slice mapped elementwise, `f32`/`f64` giving the two loops.
fn map1(
    s: &CpuStorage,
    l: &Layout,
    what: &str,
    f32: impl Fn(&[f32], &mut [f32]),
    f64: impl Fn(f64) -> f64,
) -> Result<CpuStorage> {
    Ok(match s {
        CpuStorage::F32(x) => {
            let x = contiguous(x, l, what)?;
            let mut y = vec![0f32; x.len()];
            f32(x, &mut y);
            CpuStorage::F32(y)
        }
        CpuStorage::F64(x) => {
            CpuStorage::F64(contiguous(x, l, what)?.iter().map(|&v| f64(v)).collect())
        }
        _ => candle_core::bail!("{what}: f32 or f64 only"),
    })
}

impl CustomOp1 for GeluDeriv {
    fn name(&self) -> &'static str {
        "gelu-derivative-fused"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let out = map1(s, l, "gelu_derivative", gelu_deriv_fwd_f32, |v| {
            let (cdf, pdf) = normal_cdf_pdf_f64(v);
            cdf + v * pdf
        })?;
        Ok((out, l.shape().clone()))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(
            arg.apply_op2_no_bwd(&grad.contiguous()?, &GeluDerivGrad)?,
        ))
    }
}

impl CustomOp2 for GeluDerivGrad {
    fn name(&self) -> &'static str {
        "gelu-derivative-fused-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        if l1.shape() != l2.shape() {
            candle_core::bail!(
                "gelu_derivative grad: shapes {:?} and {:?}",
                l1.shape(),
                l2.shape()
            );
        }
        let what = "gelu_derivative grad";
        let out = match (s1, s2) {
            (CpuStorage::F32(x), CpuStorage::F32(g)) => {
                let (x, g) = (contiguous(x, l1, what)?, contiguous(g, l2, what)?);
                let mut dx = vec![0f32; x.len()];
                gelu_deriv_bwd_f32(x, g, &mut dx);
                CpuStorage::F32(dx)
            }
            (CpuStorage::F64(x), CpuStorage::F64(g)) => {
                let (x, g) = (contiguous(x, l1, what)?, contiguous(g, l2, what)?);
                CpuStorage::F64(
                    x.iter()
                        .zip(g)
                        .map(|(&v, &gv)| gv * normal_cdf_pdf_f64(v).1 * (2.0 - v * v))
                        .collect(),
                )
            }
            _ => candle_core::bail!("{what}: f32 or f64 of one dtype"),
        };
        Ok((out, l1.shape().clone()))
    }
}
