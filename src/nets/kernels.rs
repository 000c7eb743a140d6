//! Fused CPU kernels with their own backward, replacing chains of small candle ops whose
//! per-op overhead and temporaries dominate at RL sizes (see docs/performance.md).
//!
//! `synaptic_drive`: S_bi = Σ_j w_ji σ(γ_ji (x_bj − μ_ji)), the sigmoid-synapse drive of the
//! SmODE/LTC neuron (SmODE eq. 12/15). As candle ops it is 6 ops over a [B, n_pre, n_post]
//! temporary forward and more backward; fused it is one pass each way. Tests check it against
//! the plain ops (values and gradients).
//!
//! `gelu`: the exact (erf) GELU y = x·Φ(x) with its derivative Φ(x) + x·φ(x). candle evaluates
//! it with scalar libm `erf` per element and its backward as ~12 separate ops; for the
//! [256, 256, 256] critics of DSAC-T that was about 45% of an update (docs/performance.md). Here
//! forward and backward are each one loop over a contiguous slice, written branch-free so that
//! LLVM vectorises it (built for AVX-512 / AVX2 and picked at run time).
//!
//! `smode_ode`: SmODE's whole ODE module (three layers × `unfolds` semi-implicit Euler steps,
//! eq. 15, with the eq. 16 sums) as one op; its backward recomputes the forward per sample and
//! runs the adjoint of eq. 15 back through the unfolds. At batch 1 this replaces ~250 candle ops.
//!
//! `reversal_drive`: the LTC update's Σ_j A_ji E_ji and Σ_j A_ji in one pass, without the
//! [B, n_pre, n_post] conductance tensor.
//!
//! Set `SMODE_PLAIN_KERNELS=1` to run every network with the plain candle ops instead (the
//! reference path; see docs/networks.md).

use std::sync::OnceLock;

use candle_core::{
    CpuStorage, CustomOp1, CustomOp2, CustomOp3, DType, Layout, Result, Shape, Tensor,
};

/// Whether the networks use the fused kernels (default) or the plain candle ops they replace
/// (`SMODE_PLAIN_KERNELS=1`, read once per process).
pub fn fused_enabled() -> bool {
    static FUSED: OnceLock<bool> = OnceLock::new();
    *FUSED.get_or_init(|| {
        !matches!(
            std::env::var("SMODE_PLAIN_KERNELS").as_deref(),
            Ok("1") | Ok("true")
        )
    })
}

/// S = drive(x, p) with x [B, n_pre] and p = stack([γ, μ, w]) of shape [3, n_pre, n_post].
pub fn synaptic_drive(x: &Tensor, packed: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op2(&packed.contiguous()?, Drive)
}

/// The same with plain candle ops (the reference the fused kernel is tested against).
pub fn synaptic_drive_reference(x: &Tensor, packed: &Tensor) -> Result<Tensor> {
    let (gamma, mu, w) = (packed.get(0)?, packed.get(1)?, packed.get(2)?);
    let act = candle_nn::ops::sigmoid(&x.unsqueeze(2)?.broadcast_sub(&mu)?.broadcast_mul(&gamma)?)?;
    act.broadcast_mul(&w)?.sum(1)
}

struct Drive;
struct DriveGrad;

trait Float: Copy + Into<f64> + 'static {
    fn from_f64(v: f64) -> Self;
}
impl Float for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}
impl Float for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
}

fn dims(l1: &Layout, l2: &Layout) -> Result<(usize, usize, usize)> {
    let (b, n_pre) = l1.shape().dims2()?;
    let (three, n_pre2, n_post) = l2.shape().dims3()?;
    if three != 3 || n_pre2 != n_pre {
        candle_core::bail!(
            "synaptic_drive: x {:?} and params {:?} do not match",
            l1.shape(),
            l2.shape()
        );
    }
    Ok((b, n_pre, n_post))
}

fn slice<'a, T>(v: &'a [T], l: &Layout) -> Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("synaptic_drive needs contiguous inputs"),
    }
}

#[inline]
fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

fn fwd<T: Float>(x: &[T], p: &[T], b: usize, n_pre: usize, n_post: usize) -> Vec<T> {
    let m = n_pre * n_post;
    let (g, mu, w) = (&p[..m], &p[m..2 * m], &p[2 * m..]);
    let mut out = vec![0f64; b * n_post];
    for bi in 0..b {
        let o = &mut out[bi * n_post..(bi + 1) * n_post];
        for j in 0..n_pre {
            let xj: f64 = x[bi * n_pre + j].into();
            let r = j * n_post;
            for i in 0..n_post {
                let z = g[r + i].into() * (xj - mu[r + i].into());
                o[i] += w[r + i].into() * sigmoid(z);
            }
        }
    }
    out.into_iter().map(T::from_f64).collect()
}

/// Gradients of Σ_bi G_bi S_bi: returns [gx (B·n_pre) | gγ | gμ | gw (n_pre·n_post each)].
fn bwd<T: Float>(x: &[T], p: &[T], gr: &[T], b: usize, n_pre: usize, n_post: usize) -> Vec<T> {
    let m = n_pre * n_post;
    let (g, mu, w) = (&p[..m], &p[m..2 * m], &p[2 * m..]);
    let mut gx = vec![0f64; b * n_pre];
    let mut gp = vec![0f64; 3 * m];
    for bi in 0..b {
        for j in 0..n_pre {
            let xj: f64 = x[bi * n_pre + j].into();
            let r = j * n_post;
            let mut acc = 0.0;
            for i in 0..n_post {
                let (gam, m_, wv): (f64, f64, f64) =
                    (g[r + i].into(), mu[r + i].into(), w[r + i].into());
                let d = xj - m_;
                let s = sigmoid(gam * d);
                let go: f64 = gr[bi * n_post + i].into();
                let dz = go * wv * s * (1.0 - s);
                acc += dz * gam;
                gp[r + i] += dz * d;
                gp[m + r + i] -= dz * gam;
                gp[2 * m + r + i] += go * s;
            }
            gx[bi * n_pre + j] = acc;
        }
    }
    gx.into_iter().chain(gp).map(T::from_f64).collect()
}

impl CustomOp2 for Drive {
    fn name(&self) -> &'static str {
        "synaptic-drive"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, n_pre, n_post) = dims(l1, l2)?;
        let out = match (s1, s2) {
            (CpuStorage::F32(x), CpuStorage::F32(p)) => {
                CpuStorage::F32(fwd(slice(x, l1)?, slice(p, l2)?, b, n_pre, n_post))
            }
            (CpuStorage::F64(x), CpuStorage::F64(p)) => {
                CpuStorage::F64(fwd(slice(x, l1)?, slice(p, l2)?, b, n_pre, n_post))
            }
            _ => candle_core::bail!("synaptic_drive supports f32 and f64 of one dtype"),
        };
        Ok((out, Shape::from((b, n_post))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        p: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (b, n_pre) = x.dims2()?;
        let (_, _, n_post) = p.dims3()?;
        let flat = x.apply_op3_no_bwd(p, &grad.contiguous()?, &DriveGrad)?;
        let gx = flat.narrow(0, 0, b * n_pre)?.reshape((b, n_pre))?;
        let gp = flat
            .narrow(0, b * n_pre, 3 * n_pre * n_post)?
            .reshape((3, n_pre, n_post))?;
        Ok((Some(gx), Some(gp)))
    }
}

impl CustomOp3 for DriveGrad {
    fn name(&self) -> &'static str {
        "synaptic-drive-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, n_pre, n_post) = dims(l1, l2)?;
        let out = match (s1, s2, s3) {
            (CpuStorage::F32(x), CpuStorage::F32(p), CpuStorage::F32(g)) => CpuStorage::F32(bwd(
                slice(x, l1)?,
                slice(p, l2)?,
                slice(g, l3)?,
                b,
                n_pre,
                n_post,
            )),
            (CpuStorage::F64(x), CpuStorage::F64(p), CpuStorage::F64(g)) => CpuStorage::F64(bwd(
                slice(x, l1)?,
                slice(p, l2)?,
                slice(g, l3)?,
                b,
                n_pre,
                n_post,
            )),
            _ => candle_core::bail!("synaptic_drive supports f32 and f64 of one dtype"),
        };
        Ok((out, Shape::from(b * n_pre + 3 * n_pre * n_post)))
    }
}

// ---------------------------------------------------------------------------------------------
// Vectorisable f32 math
// ---------------------------------------------------------------------------------------------

/// Compile `body` three times (AVX-512, AVX2+FMA, baseline) and pick the widest the CPU has at
/// run time: the crate is built for baseline x86-64, where LLVM would only use 4-wide SSE.
macro_rules! multiversion {
    ($(#[$m:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn wide512($($arg: $ty),*) {
                    body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                fn wide256($($arg: $ty),*) {
                    body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports the features the function was compiled for.
                    return unsafe { wide512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: as above.
                    return unsafe { wide256($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

/// e^x in f32 without a libm call (so loops over it vectorise): x = k·ln 2 + r with k the
/// nearest integer to x/ln 2 and |r| ≤ ln 2 / 2, e^r from its Taylor series to r^7 (truncation
/// error below 6e-9 relative), 2^k built in the exponent bits. Cody–Waite split of ln 2 keeps r
/// exact to f32 rounding. Inputs are clamped to [−87, 88], where 2^k stays a normal number.
#[inline(always)]
fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4; // 355/512, exact in f32
    const LN2_LO: f32 = -2.121_944_4e-4; // ln 2 − 355/512
    // 1.5·2^23: adding it rounds to an integer held in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let kr = x * LOG2E + ROUND;
    let k = kr - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    // The integer k sits in the low bits of kr: (bits(kr) − bits(ROUND)) = k; 2^k = (k + 127) << 23.
    let e = kr
        .to_bits()
        .wrapping_sub(ROUND.to_bits())
        .wrapping_add(127)
        .wrapping_shl(23);
    p * f32::from_bits(e)
}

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

/// softplus in f32 without libm: max(x, 0) + ln(1 + u), u = e^{−|x|} ∈ (0, 1]. With
/// s = u/(2 + u) ∈ (0, 1/3], ln(1 + u) = 2·atanh(s) = 2(s + s³/3 + s⁵/5 + …); eight terms leave
/// a truncation below 5e-9 relative, and the form is exact for small u (no 1 + u rounding).
#[inline(always)]
fn softplus_f32(x: f32) -> f32 {
    let u = exp_f32(-x.abs());
    let s = u / (2.0 + u);
    let s2 = s * s;
    let series = 1.0
        + s2 * (1.0 / 3.0
            + s2 * (1.0 / 5.0
                + s2 * (1.0 / 7.0
                    + s2 * (1.0 / 9.0 + s2 * (1.0 / 11.0 + s2 * (1.0 / 13.0 + s2 / 15.0))))));
    x.max(0.0) + 2.0 * s * series
}

multiversion! {
    /// y = softplus(x)
    fn softplus_f32_slice(x: &[f32], y: &mut [f32]) {
        for (o, &v) in y.iter_mut().zip(x) {
            *o = softplus_f32(v);
        }
    }
}

multiversion! {
    /// y = x·Φ(x)
    fn gelu_fwd_f32(x: &[f32], y: &mut [f32]) {
        for (o, &v) in y.iter_mut().zip(x) {
            *o = v * normal_cdf_pdf_f32(v).0;
        }
    }
}

multiversion! {
    /// dx = g·(Φ(x) + x·φ(x))
    fn gelu_bwd_f32(x: &[f32], g: &[f32], dx: &mut [f32]) {
        for ((o, &v), &gv) in dx.iter_mut().zip(x).zip(g) {
            let (cdf, pdf) = normal_cdf_pdf_f32(v);
            *o = gv * (cdf + v * pdf);
        }
    }
}

multiversion! {
    /// s ← σ(s) = 1/(1 + e^{−s}) in place.
    fn sigmoid_inplace_f32(s: &mut [f32]) {
        for v in s.iter_mut() {
            *v = 1.0 / (1.0 + exp_f32(-*v));
        }
    }
}

// f64 (gradient checks): exact libm erf, no approximation, so finite differences see the same
// function the backward differentiates.
fn normal_cdf_pdf_f64(x: f64) -> (f64, f64) {
    let cdf = 0.5 * (1.0 + candle_core::cpu::erf::erf_f64(x * std::f64::consts::FRAC_1_SQRT_2));
    let pdf = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    (cdf, pdf)
}

// ---------------------------------------------------------------------------------------------
// GELU
// ---------------------------------------------------------------------------------------------

/// Exact GELU x·Φ(x) as one fused op with a one-pass backward; same values as candle's
/// `gelu_erf` (to ~2e-7 in f32, exactly the libm form in f64). Other dtypes use `gelu_erf`.
pub fn gelu(x: &Tensor) -> Result<Tensor> {
    match x.dtype() {
        DType::F32 | DType::F64 if x.device().is_cpu() => x.contiguous()?.apply_op1(Gelu),
        _ => x.gelu_erf(),
    }
}

struct Gelu;
struct GeluGrad;

fn contiguous<'a, T>(v: &'a [T], l: &Layout, what: &str) -> Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("{what} needs contiguous inputs"),
    }
}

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

// ---------------------------------------------------------------------------------------------
// SmODE: the whole ODE module (three layers × `unfolds` steps of eq. 15) as one op
// ---------------------------------------------------------------------------------------------

/// Which leak term the layers use (mirrors `smode::LeakMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OdeLeak {
    /// no leak: den = C_m/Δt + ε
    None,
    /// eq. 15: leak conductance C_m toward v_l
    Eq15,
    /// ncps: softplus(g_l) toward v_l
    Ncps,
}

/// Shape and schedule of the SmODE ODE module for [`smode_ode`].
///
/// Parameters arrive as one flat vector, per layer in order (n_pre·n_post = m):
/// γ [m], μ [m], raw w [m] (all [n_pre, n_post] row-major), h's weight [n_post, n_pre], h's bias
/// [n_post], raw C_m [n_post], then raw g_l [n_post] (`Ncps` only) and v_l [n_post] (`Eq15`,
/// `Ncps`). The kernel applies softplus to w, C_m, g_l itself, as `SmoothLayer::effective`.
#[derive(Debug, Clone)]
pub struct OdeSpec {
    /// (n_pre, n_post) per layer; n_pre of layer l > 0 equals n_post of layer l − 1.
    pub sizes: Vec<(usize, usize)>,
    pub leak: OdeLeak,
    /// true: all layers advance together, each reading the previous unfold's states;
    /// false: layer by layer, each on its predecessor's final state.
    pub joint: bool,
    pub unfolds: usize,
    /// 1/Δt = unfolds / elapsed_time
    pub inv_dt: f64,
    /// The regulariser counts only the last unfold (else every unfold).
    pub last_only: bool,
}

impl OdeSpec {
    fn leak_params(&self) -> usize {
        match self.leak {
            OdeLeak::None => 0,
            OdeLeak::Eq15 => 1,
            OdeLeak::Ncps => 2,
        }
    }

    /// Length of the flat parameter vector.
    pub fn n_params(&self) -> usize {
        self.sizes
            .iter()
            .map(|&(np, nq)| 4 * np * nq + (2 + self.leak_params()) * nq)
            .sum()
    }

    /// Σ n_post: the width of the carried state.
    pub fn state_dim(&self) -> usize {
        self.sizes.iter().map(|s| s.1).sum()
    }

    fn counts(&self, k: usize) -> bool {
        !self.last_only || k + 1 == self.unfolds
    }

    /// Layers whose presynaptic input changes from unfold to unfold (joint schedule, l > 0);
    /// the others have S, h, g fixed over the unfolds.
    fn varying(&self, l: usize) -> bool {
        self.joint && l > 0
    }

    fn check(&self, b: usize, feat: &Layout, state: &Layout, params: &Layout) -> Result<()> {
        let ok_chain = self.sizes.windows(2).all(|w| w[0].1 == w[1].0);
        let (fb, nf) = feat.shape().dims2()?;
        let (sb, ns) = state.shape().dims2()?;
        if self.sizes.is_empty()
            || !ok_chain
            || self.unfolds == 0
            || fb != b
            || sb != b
            || nf != self.sizes[0].0
            || ns != self.state_dim()
            || params.shape().elem_count() != self.n_params()
        {
            candle_core::bail!(
                "smode_ode: features {:?}, state {:?}, params {:?} do not fit {:?}",
                feat.shape(),
                state.shape(),
                params.shape(),
                self
            );
        }
        Ok(())
    }
}

/// The ODE module of SmODE (eq. 15 for every layer and unfold) in one op with an exact backward:
/// returns [B, Σn + 2] = [final states of all layers | Σ_counted Σ_i f_i | Σ_counted Σ_i h_i²]
/// per sample (the regulariser's sums before the mean over batch and unfolds of eq. 16).
pub fn smode_ode(feat: &Tensor, state: &Tensor, params: &Tensor, spec: &OdeSpec) -> Result<Tensor> {
    feat.contiguous()?.apply_op3(
        &state.contiguous()?,
        &params.contiguous()?,
        SmodeOde(spec.clone()),
    )
}

struct SmodeOde(OdeSpec);

/// The float operations the ODE kernel needs, for f32 (training) and f64 (gradient checks).
trait Real:
    Copy
    + PartialOrd
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
    + std::ops::AddAssign
    + std::ops::SubAssign
    + 'static
{
    const ZERO: Self;
    const ONE: Self;
    fn of(v: f64) -> Self;
    /// ln(1 + e^{−|x|}) + max(x, 0) and 1/(1 + e^{−x}), inlined so that loops over them vectorise
    fn softplus(self) -> Self;
    fn sigmoid(self) -> Self;
    fn softplus_slice(x: &[Self]) -> Vec<Self>;
    fn sigmoid_inplace(s: &mut [Self]);
    /// g ← tanh(h)
    fn tanh_slice(h: &[Self], g: &mut [Self]);
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn of(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn softplus(self) -> Self {
        softplus_f32(self)
    }
    #[inline(always)]
    fn sigmoid(self) -> Self {
        1.0 / (1.0 + exp_f32(-self))
    }
    fn softplus_slice(x: &[Self]) -> Vec<Self> {
        let mut y = vec![0.0; x.len()];
        softplus_f32_slice(x, &mut y);
        y
    }
    fn sigmoid_inplace(s: &mut [Self]) {
        sigmoid_inplace_f32(s)
    }
    #[inline(always)]
    fn tanh_slice(h: &[Self], g: &mut [Self]) {
        // tanh|x| = 1 − 2/(e^{2|x|} + 1) with the libm-free exp (absolute error ~1e-7)
        for (o, &x) in g.iter_mut().zip(h) {
            let t = 1.0 - 2.0 / (exp_f32(2.0 * x.abs()) + 1.0);
            *o = if x < 0.0 { -t } else { t };
        }
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn of(v: f64) -> Self {
        v
    }
    fn softplus(self) -> Self {
        let relu = if self > 0.0 { self } else { 0.0 };
        relu + (1.0 + (-f64::abs(self)).exp()).ln()
    }
    fn sigmoid(self) -> Self {
        1.0 / (1.0 + (-self).exp())
    }
    fn softplus_slice(x: &[Self]) -> Vec<Self> {
        x.iter().map(|&v| v.softplus()).collect()
    }
    #[inline(always)]
    fn sigmoid_inplace(s: &mut [Self]) {
        for v in s.iter_mut() {
            *v = 1.0 / (1.0 + (-*v).exp());
        }
    }
    #[inline(always)]
    fn tanh_slice(h: &[Self], g: &mut [Self]) {
        for (o, &x) in g.iter_mut().zip(h) {
            *o = f64::tanh(x);
        }
    }
}

/// max(x, 0) + ln(1 + e^{−|x|}), the same form as `layers::softplus`.
#[inline(always)]
fn softplus_s<T: Real>(x: T) -> T {
    x.softplus()
}

#[inline(always)]
fn sigmoid_s<T: Real>(x: T) -> T {
    x.sigmoid()
}

/// Σ a_i b_i with 8 independent partial sums, so the loop vectorises without reassociation.
#[inline(always)]
fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    let mut acc = [T::ZERO; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = T::ZERO;
    for (x, y) in ra.iter().zip(rb) {
        s += *x * *y;
    }
    for v in acc {
        s += v;
    }
    s
}

/// One layer's parameters as the update uses them (eq. 15), computed once per call.
struct LayerEff<'a, T> {
    np: usize,
    nq: usize,
    /// offset of this layer's block in the flat parameter vector
    off: usize,
    // γ, μ and softplus(w) transposed to [n_post, n_pre], so that every inner loop runs over the
    // presynaptic index with contiguous operands (vectorises for n_pre = 256).
    gamma: Vec<T>,
    mu: Vec<T>,
    w: Vec<T>,
    w_raw: &'a [T],
    wh: &'a [T],
    bh: &'a [T],
    cm_raw: &'a [T],
    gl_raw: Option<&'a [T]>,
    vl: Option<&'a [T]>,
    cm: Vec<T>,
    /// C_m/Δt
    cm_t: Vec<T>,
    /// g_l·v_l (0 without leak)
    ln: Vec<T>,
    /// C_m/Δt + g_l + ε
    den: Vec<T>,
    inv_cm: Vec<T>,
}

#[inline(always)]
fn layer_effs<'a, T: Real>(p: &'a [T], spec: &OdeSpec) -> Vec<LayerEff<'a, T>> {
    let mut off = 0;
    let eps = T::of(EPS_ODE);
    let inv_dt = T::of(spec.inv_dt);
    spec.sizes
        .iter()
        .map(|&(np, nq)| {
            let m = np * nq;
            let start = off;
            let mut take = |n: usize| {
                let s = &p[off..off + n];
                off += n;
                s
            };
            let (gamma, mu, w_raw, wh, bh, cm_raw) =
                (take(m), take(m), take(m), take(m), take(nq), take(nq));
            let gl_raw = (spec.leak == OdeLeak::Ncps).then(|| take(nq));
            let vl = (spec.leak != OdeLeak::None).then(|| take(nq));
            let cm: Vec<T> = cm_raw.iter().map(|&c| softplus_s(c)).collect();
            let cm_t: Vec<T> = cm.iter().map(|&c| inv_dt * c).collect();
            let (ln, den): (Vec<T>, Vec<T>) = (0..nq)
                .map(|i| match spec.leak {
                    OdeLeak::None => (T::ZERO, cm_t[i] + eps),
                    OdeLeak::Eq15 => (cm[i] * vl.unwrap()[i], cm_t[i] + cm[i] + eps),
                    OdeLeak::Ncps => {
                        let gl = softplus_s(gl_raw.unwrap()[i]);
                        (gl * vl.unwrap()[i], cm_t[i] + gl + eps)
                    }
                })
                .unzip();
            LayerEff {
                np,
                nq,
                off: start,
                gamma: transpose(gamma, np, nq),
                mu: transpose(mu, np, nq),
                w: transpose(&T::softplus_slice(w_raw), np, nq),
                w_raw,
                wh,
                bh,
                cm_raw,
                gl_raw,
                vl,
                inv_cm: cm.iter().map(|&c| T::ONE / c).collect(),
                cm,
                cm_t,
                ln,
                den,
            }
        })
        .collect()
}

/// [rows, cols] row-major → [cols, rows].
#[inline(always)]
fn transpose<T: Real>(a: &[T], rows: usize, cols: usize) -> Vec<T> {
    let mut out = vec![T::ZERO; rows * cols];
    for j in 0..rows {
        let row = &a[j * cols..(j + 1) * cols];
        for i in 0..cols {
            out[i * rows + j] = row[i];
        }
    }
    out
}

/// ε of the denominator (the same as `smode::EPS`, ncps' epsilon).
const EPS_ODE: f64 = 1e-8;

/// Presynaptic terms of one layer: sig = σ(γ(pre − μ)) [m], S = Σ_j w sig [nq],
/// h = W_h pre + b_h, g = tanh h.
#[inline(always)]
fn pre_terms<T: Real>(
    e: &LayerEff<T>,
    pre: &[T],
    sig: &mut [T],
    s: &mut [T],
    h: &mut [T],
    g: &mut [T],
) {
    let np = e.np;
    for i in 0..e.nq {
        let r = i * np..(i + 1) * np;
        let (z, ga, mu) = (&mut sig[r.clone()], &e.gamma[r.clone()], &e.mu[r]);
        for j in 0..np {
            z[j] = ga[j] * (pre[j] - mu[j]);
        }
    }
    T::sigmoid_inplace(sig);
    for i in 0..e.nq {
        let r = i * np..(i + 1) * np;
        s[i] = dot(&e.w[r.clone()], &sig[r.clone()]);
        h[i] = e.bh[i] + dot(&e.wh[r], pre);
    }
    T::tanh_slice(h, g);
}

/// Gradient accumulators of one layer, in effective-parameter form until [`finish_grads`].
struct LayerGrad<T> {
    gamma: Vec<T>,
    mu: Vec<T>,
    /// w.r.t. softplus(w)
    w: Vec<T>,
    wh: Vec<T>,
    bh: Vec<T>,
    /// C_m/Δt through the numerator's C_m/Δt·x
    cm_t: Vec<T>,
    den: Vec<T>,
    ln: Vec<T>,
    inv_cm: Vec<T>,
}

impl<T: Real> LayerGrad<T> {
    fn new(np: usize, nq: usize) -> Self {
        let z = |n: usize| vec![T::ZERO; n];
        let m = np * nq;
        LayerGrad {
            gamma: z(m),
            mu: z(m),
            w: z(m),
            wh: z(m),
            bh: z(nq),
            cm_t: z(nq),
            den: z(nq),
            ln: z(nq),
            inv_cm: z(nq),
        }
    }
}

/// Backward of [`pre_terms`] for adjoints aS, ah (ah already through tanh): adds to the layer's
/// parameter gradients and to gpre.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn pre_terms_bwd<T: Real>(
    e: &LayerEff<T>,
    pre: &[T],
    sig: &[T],
    a_s: &[T],
    a_h: &[T],
    gpre: &mut [T],
    gr: &mut LayerGrad<T>,
) {
    let np = e.np;
    let (pre, gpre) = (&pre[..np], &mut gpre[..np]);
    for i in 0..e.nq {
        let r = i * np..(i + 1) * np;
        let (sg, w, ga, mu, wh) = (
            &sig[r.clone()],
            &e.w[r.clone()],
            &e.gamma[r.clone()],
            &e.mu[r.clone()],
            &e.wh[r.clone()],
        );
        let (ggam, gmu, gw, gwh) = (
            &mut gr.gamma[r.clone()],
            &mut gr.mu[r.clone()],
            &mut gr.w[r.clone()],
            &mut gr.wh[r],
        );
        let (asi, ahi) = (a_s[i], a_h[i]);
        gr.bh[i] += ahi;
        for j in 0..np {
            // dS_i/dz_ij = w_ij σ'(z_ij), z_ij = γ_ij (pre_j − μ_ij); h_i = Σ_j W_ij pre_j + b_i
            let sv = sg[j];
            gw[j] += asi * sv;
            let d = asi * w[j] * sv * (T::ONE - sv);
            ggam[j] += d * (pre[j] - mu[j]);
            gmu[j] -= d * ga[j];
            gwh[j] += ahi * pre[j];
            gpre[j] += d * ga[j] + ahi * wh[j];
        }
    }
}

/// Per-sample record of a forward pass, kept for the backward.
struct Trace<T> {
    /// per layer: states before each unfold, [K · nq]
    x_old: Vec<Vec<T>>,
    /// per layer: final state [nq]
    x_fin: Vec<Vec<T>>,
    /// per layer: σ buffers [slots · m] and S, h, g [slots · nq]; slots = K if varying, else 1
    sig: Vec<Vec<T>>,
    s: Vec<Vec<T>>,
    h: Vec<Vec<T>>,
    g: Vec<Vec<T>>,
}

impl<T: Real> Trace<T> {
    fn new(spec: &OdeSpec) -> Self {
        let k = spec.unfolds;
        let mut t = Trace {
            x_old: vec![],
            x_fin: vec![],
            sig: vec![],
            s: vec![],
            h: vec![],
            g: vec![],
        };
        for (l, &(np, nq)) in spec.sizes.iter().enumerate() {
            let slots = if spec.varying(l) { k } else { 1 };
            t.x_old.push(vec![T::ZERO; k * nq]);
            t.x_fin.push(vec![T::ZERO; nq]);
            t.sig.push(vec![T::ZERO; slots * np * nq]);
            for v in [&mut t.s, &mut t.h, &mut t.g] {
                v.push(vec![T::ZERO; slots * nq]);
            }
        }
        t
    }

    /// S, h, g and σ of layer l at slot `slot`, computed from `pre`.
    #[inline(always)]
    fn pre_terms(&mut self, e: &LayerEff<T>, l: usize, slot: usize, pre: &[T]) {
        let (m, nq) = (e.np * e.nq, e.nq);
        pre_terms(
            e,
            pre,
            &mut self.sig[l][slot * m..(slot + 1) * m],
            &mut self.s[l][slot * nq..(slot + 1) * nq],
            &mut self.h[l][slot * nq..(slot + 1) * nq],
            &mut self.g[l][slot * nq..(slot + 1) * nq],
        );
    }

    /// The same with layer l − 1's current state as the presynaptic input.
    #[inline(always)]
    fn pre_terms_from_prev(&mut self, e: &LayerEff<T>, l: usize, slot: usize) {
        let (m, nq) = (e.np * e.nq, e.nq);
        pre_terms(
            e,
            &self.x_fin[l - 1],
            &mut self.sig[l][slot * m..(slot + 1) * m],
            &mut self.s[l][slot * nq..(slot + 1) * nq],
            &mut self.h[l][slot * nq..(slot + 1) * nq],
            &mut self.g[l][slot * nq..(slot + 1) * nq],
        );
    }
}

/// One sample forward: fills `tr` and returns (Σ f, Σ h²) over the counted unfolds.
#[inline(always)]
fn ode_sample<T: Real>(
    es: &[LayerEff<T>],
    spec: &OdeSpec,
    feat: &[T],
    state: &[T],
    tr: &mut Trace<T>,
) -> (T, T) {
    let n_l = es.len();
    let mut off = 0;
    for (l, e) in es.iter().enumerate() {
        tr.x_fin[l].copy_from_slice(&state[off..off + e.nq]);
        off += e.nq;
    }
    let (mut f, mut h2) = (T::ZERO, T::ZERO);
    // x_new = (C_m/Δt·x + S·g + g_l·v_l) / (S + den), eq. 15; x_fin holds the running state.
    let step = |tr: &mut Trace<T>, l: usize, k: usize, slot: usize, f: &mut T, h2: &mut T| {
        let e = &es[l];
        let nq = e.nq;
        let cnt = spec.counts(k);
        for i in 0..nq {
            let x = tr.x_fin[l][i];
            tr.x_old[l][k * nq + i] = x;
            let (s, g, h) = (
                tr.s[l][slot * nq + i],
                tr.g[l][slot * nq + i],
                tr.h[l][slot * nq + i],
            );
            tr.x_fin[l][i] = (e.cm_t[i] * x + s * g + e.ln[i]) / (s + e.den[i]);
            if cnt {
                *f += s * e.inv_cm[i];
                *h2 += h * h;
            }
        }
    };
    if spec.joint {
        tr.pre_terms(&es[0], 0, 0, feat);
        for k in 0..spec.unfolds {
            // Layers l > 0 read layer l − 1's state from before this unfold: evaluate their
            // presynaptic terms before any layer moves.
            for (l, e) in es.iter().enumerate().skip(1) {
                tr.pre_terms_from_prev(e, l, k);
            }
            for l in 0..n_l {
                let slot = if spec.varying(l) { k } else { 0 };
                step(tr, l, k, slot, &mut f, &mut h2);
            }
        }
    } else {
        for l in 0..n_l {
            if l == 0 {
                tr.pre_terms(&es[0], 0, 0, feat);
            } else {
                tr.pre_terms_from_prev(&es[l], l, 0);
            }
            for k in 0..spec.unfolds {
                step(tr, l, k, 0, &mut f, &mut h2);
            }
        }
    }
    (f, h2)
}

/// Backward of one eq. 15 step of layer l for every neuron: `a` is the adjoint of the new state;
/// adds the old state's adjoint to `a_old`, S's and h's (through tanh) to `a_s`, `a_h`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn step_bwd<T: Real>(
    e: &LayerEff<T>,
    tr: &Trace<T>,
    l: usize,
    k: usize,
    slot: usize,
    cnt: bool,
    (gf, gh): (T, T),
    a: &[T],
    a_old: &mut [T],
    a_s: &mut [T],
    a_h: &mut [T],
    gr: &mut LayerGrad<T>,
) {
    let nq = e.nq;
    for i in 0..nq {
        let x = tr.x_old[l][k * nq + i];
        let (s, g, h) = (
            tr.s[l][slot * nq + i],
            tr.g[l][slot * nq + i],
            tr.h[l][slot * nq + i],
        );
        let d = s + e.den[i];
        let xn = (e.cm_t[i] * x + s * g + e.ln[i]) / d;
        let dn = a[i] / d;
        let dd = -a[i] * xn / d;
        a_old[i] += dn * e.cm_t[i];
        gr.cm_t[i] += dn * x;
        gr.ln[i] += dn;
        gr.den[i] += dd;
        let mut das = dn * g + dd;
        let mut dah = dn * s * (T::ONE - g * g);
        if cnt {
            das += gf * e.inv_cm[i];
            gr.inv_cm[i] += gf * s;
            dah += T::of(2.0) * gh * h;
        }
        a_s[i] += das;
        a_h[i] += dah;
    }
}

/// Forward of the whole batch: [B, Σn + 2].
#[inline(always)]
fn ode_fwd<T: Real>(feat: &[T], state: &[T], p: &[T], spec: &OdeSpec, b: usize) -> Vec<T> {
    let es = layer_effs(p, spec);
    let (n0, ns) = (spec.sizes[0].0, spec.state_dim());
    let mut out = vec![T::ZERO; b * (ns + 2)];
    let mut tr = Trace::new(spec);
    for bi in 0..b {
        let (f, h2) = ode_sample(
            &es,
            spec,
            &feat[bi * n0..(bi + 1) * n0],
            &state[bi * ns..(bi + 1) * ns],
            &mut tr,
        );
        let o = &mut out[bi * (ns + 2)..(bi + 1) * (ns + 2)];
        let mut off = 0;
        for x in &tr.x_fin {
            o[off..off + x.len()].copy_from_slice(x);
            off += x.len();
        }
        o[ns] = f;
        o[ns + 1] = h2;
    }
    out
}

/// Backward of the whole batch for the output adjoint `go` [B, Σn + 2]: returns
/// (d feat [B·n0], d state [B·Σn], d params [P]).
#[inline(always)]
fn ode_bwd<T: Real>(
    feat: &[T],
    state: &[T],
    p: &[T],
    go: &[T],
    spec: &OdeSpec,
    b: usize,
) -> (Vec<T>, Vec<T>, Vec<T>) {
    let es = layer_effs(p, spec);
    let n_l = es.len();
    let (n0, ns) = (spec.sizes[0].0, spec.state_dim());
    let mut gfeat = vec![T::ZERO; b * n0];
    let mut gstate = vec![T::ZERO; b * ns];
    let mut grads: Vec<LayerGrad<T>> = es.iter().map(|e| LayerGrad::new(e.np, e.nq)).collect();
    let mut tr = Trace::new(spec);
    let offs: Vec<usize> = es
        .iter()
        .scan(0, |o, e| {
            let s = *o;
            *o += e.nq;
            Some(s)
        })
        .collect();
    // Scratch, allocated once: adjoints of every layer's state before (a_old) and after (a) an
    // unfold, and of S and h.
    let zeros = || -> Vec<Vec<T>> { es.iter().map(|e| vec![T::ZERO; e.nq]).collect() };
    let (mut a, mut a_old, mut a_s, mut a_h) = (zeros(), zeros(), zeros(), zeros());
    for bi in 0..b {
        let fb = &feat[bi * n0..(bi + 1) * n0];
        ode_sample(&es, spec, fb, &state[bi * ns..(bi + 1) * ns], &mut tr);
        let gob = &go[bi * (ns + 2)..(bi + 1) * (ns + 2)];
        let gfh = (gob[ns], gob[ns + 1]);
        for ((al, e), &o) in a.iter_mut().zip(&es).zip(&offs) {
            al.copy_from_slice(&gob[o..o + e.nq]);
        }
        for v in a_s.iter_mut().chain(a_h.iter_mut()) {
            v.fill(T::ZERO);
        }
        let gf_row = &mut gfeat[bi * n0..(bi + 1) * n0];
        if spec.joint {
            for k in (0..spec.unfolds).rev() {
                let cnt = spec.counts(k);
                for v in a_old.iter_mut() {
                    v.fill(T::ZERO);
                }
                for l in 0..n_l {
                    let e = &es[l];
                    // Layer 0's S and h are the same at every unfold: their adjoints accumulate
                    // over the unfolds and go back to the features once, below.
                    let slot = if spec.varying(l) { k } else { 0 };
                    if l > 0 {
                        a_s[l].fill(T::ZERO);
                        a_h[l].fill(T::ZERO);
                    }
                    step_bwd(
                        e,
                        &tr,
                        l,
                        k,
                        slot,
                        cnt,
                        gfh,
                        &a[l],
                        &mut a_old[l],
                        &mut a_s[l],
                        &mut a_h[l],
                        &mut grads[l],
                    );
                    if l > 0 {
                        let m = e.np * e.nq;
                        let pre = &tr.x_old[l - 1][k * e.np..(k + 1) * e.np];
                        pre_terms_bwd(
                            e,
                            pre,
                            &tr.sig[l][k * m..(k + 1) * m],
                            &a_s[l],
                            &a_h[l],
                            &mut a_old[l - 1],
                            &mut grads[l],
                        );
                    }
                }
                std::mem::swap(&mut a, &mut a_old);
            }
            pre_terms_bwd(
                &es[0],
                fb,
                &tr.sig[0],
                &a_s[0],
                &a_h[0],
                gf_row,
                &mut grads[0],
            );
        } else {
            for l in (0..n_l).rev() {
                let e = &es[l];
                for k in (0..spec.unfolds).rev() {
                    a_old[l].fill(T::ZERO);
                    step_bwd(
                        e,
                        &tr,
                        l,
                        k,
                        0,
                        spec.counts(k),
                        gfh,
                        &a[l],
                        &mut a_old[l],
                        &mut a_s[l],
                        &mut a_h[l],
                        &mut grads[l],
                    );
                    std::mem::swap(&mut a[l], &mut a_old[l]);
                }
                if l == 0 {
                    pre_terms_bwd(e, fb, &tr.sig[0], &a_s[0], &a_h[0], gf_row, &mut grads[0]);
                } else {
                    pre_terms_bwd(
                        e,
                        &tr.x_fin[l - 1],
                        &tr.sig[l],
                        &a_s[l],
                        &a_h[l],
                        &mut a[l - 1],
                        &mut grads[l],
                    );
                }
            }
        }
        let gs = &mut gstate[bi * ns..(bi + 1) * ns];
        for (al, &o) in a.iter().zip(&offs) {
            gs[o..o + al.len()].copy_from_slice(al);
        }
    }
    let mut gp = vec![T::ZERO; p.len()];
    for (e, gr) in es.iter().zip(&grads) {
        finish_grads(e, gr, spec, &mut gp);
    }
    (gfeat, gstate, gp)
}

/// Chain the effective-parameter gradients back to the raw parameters (softplus' = σ) and write
/// them in the flat layout.
#[inline(always)]
fn finish_grads<T: Real>(e: &LayerEff<T>, gr: &LayerGrad<T>, spec: &OdeSpec, gp: &mut [T]) {
    let (m, nq) = (e.np * e.nq, e.nq);
    let mut off = e.off;
    let mut put = |v: &mut dyn Iterator<Item = T>, n: usize| {
        for (d, x) in gp[off..off + n].iter_mut().zip(v) {
            *d = x;
        }
        off += n;
    };
    // back from [n_post, n_pre] to the parameters' [n_pre, n_post]
    let (np, nq_) = (e.np, e.nq);
    put(&mut transpose(&gr.gamma, nq_, np).into_iter(), m);
    put(&mut transpose(&gr.mu, nq_, np).into_iter(), m);
    put(
        &mut transpose(&gr.w, nq_, np)
            .into_iter()
            .zip(e.w_raw)
            .map(|(g, &r)| g * sigmoid_s(r)),
        m,
    );
    put(&mut gr.wh.iter().copied(), m);
    put(&mut gr.bh.iter().copied(), nq);
    let inv_dt = T::of(spec.inv_dt);
    // den = C_m/Δt + leak + ε, so C_m/Δt also gets den's adjoint.
    let gcm = (0..nq).map(|i| {
        let cm = e.cm[i];
        let mut g = inv_dt * (gr.cm_t[i] + gr.den[i]) - gr.inv_cm[i] / (cm * cm);
        if spec.leak == OdeLeak::Eq15 {
            g += gr.den[i] + gr.ln[i] * e.vl.unwrap()[i];
        }
        g * sigmoid_s(e.cm_raw[i])
    });
    put(&mut gcm.collect::<Vec<_>>().into_iter(), nq);
    if let (OdeLeak::Ncps, Some(gl_raw)) = (spec.leak, e.gl_raw) {
        let ggl = (0..nq).map(|i| (gr.den[i] + gr.ln[i] * e.vl.unwrap()[i]) * sigmoid_s(gl_raw[i]));
        put(&mut ggl.collect::<Vec<_>>().into_iter(), nq);
    }
    if spec.leak != OdeLeak::None {
        let gvl = (0..nq).map(|i| {
            let c = match (spec.leak, e.gl_raw) {
                (OdeLeak::Ncps, Some(gl)) => softplus_s(gl[i]),
                _ => e.cm[i],
            };
            gr.ln[i] * c
        });
        put(&mut gvl.collect::<Vec<_>>().into_iter(), nq);
    }
}

/// Run `$call` compiled for AVX-512 / AVX2+FMA when the CPU has them (as `multiversion!`, for the
/// generic ODE kernels, whose helpers are all `#[inline(always)]` so they inherit the features).
macro_rules! dispatch_wide {
    (fn $name:ident<T>($($arg:ident: $ty:ty),*) -> $ret:ty = $inner:ident) => {
        fn $name<T: Real>($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn wide512<T: Real>($($arg: $ty),*) -> $ret {
                    $inner($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                fn wide256<T: Real>($($arg: $ty),*) -> $ret {
                    $inner($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports the features the function was compiled for.
                    return unsafe { wide512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: as above.
                    return unsafe { wide256($($arg),*) };
                }
            }
            $inner($($arg),*)
        }
    };
}

dispatch_wide!(fn ode_fwd_wide<T>(feat: &[T], state: &[T], p: &[T], spec: &OdeSpec, b: usize) -> Vec<T> = ode_fwd);
dispatch_wide!(fn ode_bwd_wide<T>(feat: &[T], state: &[T], p: &[T], go: &[T], spec: &OdeSpec, b: usize) -> (Vec<T>, Vec<T>, Vec<T>) = ode_bwd);

fn cpu_slice<'a, T: candle_core::WithDType>(
    s: &'a candle_core::Storage,
    l: &Layout,
) -> Result<&'a [T]> {
    match s {
        candle_core::Storage::Cpu(c) => contiguous(c.as_slice::<T>()?, l, "smode_ode"),
        _ => candle_core::bail!("smode_ode runs on the CPU only"),
    }
}

impl CustomOp3 for SmodeOde {
    fn name(&self) -> &'static str {
        "smode-ode"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let spec = &self.0;
        let b = l1.shape().dims2()?.0;
        spec.check(b, l1, l2, l3)?;
        let c = |s, l| contiguous(s, l, "smode_ode");
        let out = match (s1, s2, s3) {
            (CpuStorage::F32(f), CpuStorage::F32(st), CpuStorage::F32(p)) => {
                CpuStorage::F32(ode_fwd_wide(c(f, l1)?, c(st, l2)?, c(p, l3)?, spec, b))
            }
            (CpuStorage::F64(f), CpuStorage::F64(st), CpuStorage::F64(p)) => {
                let c = |s, l| contiguous(s, l, "smode_ode");
                CpuStorage::F64(ode_fwd_wide(c(f, l1)?, c(st, l2)?, c(p, l3)?, spec, b))
            }
            _ => candle_core::bail!("smode_ode supports f32 and f64 of one dtype"),
        };
        Ok((out, Shape::from((b, spec.state_dim() + 2))))
    }

    fn bwd(
        &self,
        feat: &Tensor,
        state: &Tensor,
        params: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let spec = &self.0;
        let grad = grad.contiguous()?;
        let b = feat.dim(0)?;
        let dev = feat.device();
        let (sf, lf) = feat.storage_and_layout();
        let (ss, ls) = state.storage_and_layout();
        let (sp, lp) = params.storage_and_layout();
        let (sg, lg) = grad.storage_and_layout();
        macro_rules! run {
            ($t:ty) => {{
                let (gf, gs, gp) = ode_bwd_wide::<$t>(
                    cpu_slice(&sf, lf)?,
                    cpu_slice(&ss, ls)?,
                    cpu_slice(&sp, lp)?,
                    cpu_slice(&sg, lg)?,
                    spec,
                    b,
                );
                (
                    Tensor::from_vec(gf, feat.shape(), dev)?,
                    Tensor::from_vec(gs, state.shape(), dev)?,
                    Tensor::from_vec(gp, params.shape(), dev)?,
                )
            }};
        }
        let (gf, gs, gp) = match feat.dtype() {
            DType::F32 => run!(f32),
            DType::F64 => run!(f64),
            d => candle_core::bail!("smode_ode: unsupported dtype {d:?}"),
        };
        Ok((Some(gf), Some(gs), Some(gp)))
    }
}

// ---------------------------------------------------------------------------------------------
// LTC: both synaptic sums of a layer of sigmoid synapses in one pass
// ---------------------------------------------------------------------------------------------

/// num_bi = Σ_j A_bji E_ji and den_bi = Σ_j A_bji with A_bji = w_ji σ(γ_ji (x_bj − μ_ji)): the
/// two sums of the LTC update (ncps `LTCCell`: the sensory synapses once per call, the recurrent
/// ones every unfold), without the [B, n_pre, n_post] tensor of conductances. `packed` =
/// stack([γ, μ, w, E]) of shape [4, n_pre, n_post] (w already made positive by the caller).
/// Returns [B, 2·n_post] = [num | den].
pub fn reversal_drive(x: &Tensor, packed: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op2(&packed.contiguous()?, RevDrive)
}

/// The same with plain candle ops (the reference the fused kernel is tested against).
pub fn reversal_drive_reference(x: &Tensor, packed: &Tensor) -> Result<Tensor> {
    let (gamma, mu, w, e) = (
        packed.get(0)?,
        packed.get(1)?,
        packed.get(2)?,
        packed.get(3)?,
    );
    let z = x.unsqueeze(2)?.broadcast_sub(&mu)?.broadcast_mul(&gamma)?;
    let a = candle_nn::ops::sigmoid(&z)?.broadcast_mul(&w)?;
    Tensor::cat(&[a.broadcast_mul(&e)?.sum(1)?, a.sum(1)?], 1)
}

struct RevDrive;
struct RevDriveGrad;

fn rev_dims(l1: &Layout, l2: &Layout) -> Result<(usize, usize, usize)> {
    let (b, n_pre) = l1.shape().dims2()?;
    let (four, n_pre2, n_post) = l2.shape().dims3()?;
    if four != 4 || n_pre2 != n_pre {
        candle_core::bail!(
            "reversal_drive: x {:?} and params {:?} do not match",
            l1.shape(),
            l2.shape()
        );
    }
    Ok((b, n_pre, n_post))
}

/// [γ, μ, w, E] each transposed to [n_post, n_pre] (inner loops over the presynaptic index).
#[inline(always)]
fn rev_params<T: Real>(p: &[T], n_pre: usize, n_post: usize) -> [Vec<T>; 4] {
    let m = n_pre * n_post;
    std::array::from_fn(|k| transpose(&p[k * m..(k + 1) * m], n_pre, n_post))
}

#[inline(always)]
fn rev_fwd<T: Real>(x: &[T], p: &[T], b: usize, n_pre: usize, n_post: usize) -> Vec<T> {
    let [g, mu, w, e] = rev_params(p, n_pre, n_post);
    let mut out = vec![T::ZERO; b * 2 * n_post];
    let mut sig = vec![T::ZERO; n_pre * n_post];
    for bi in 0..b {
        let xb = &x[bi * n_pre..(bi + 1) * n_pre];
        for i in 0..n_post {
            let r = i * n_pre..(i + 1) * n_pre;
            let (z, ga, m_) = (&mut sig[r.clone()], &g[r.clone()], &mu[r]);
            for j in 0..n_pre {
                z[j] = ga[j] * (xb[j] - m_[j]);
            }
        }
        T::sigmoid_inplace(&mut sig);
        let o = &mut out[bi * 2 * n_post..(bi + 1) * 2 * n_post];
        for i in 0..n_post {
            let r = i * n_pre..(i + 1) * n_pre;
            let (sg, wv, ev) = (&sig[r.clone()], &w[r.clone()], &e[r]);
            let (mut num, mut den) = ([T::ZERO; 8], [T::ZERO; 8]);
            for j in 0..n_pre {
                let a = wv[j] * sg[j];
                num[j % 8] += a * ev[j];
                den[j % 8] += a;
            }
            let (mut sn, mut sd) = (T::ZERO, T::ZERO);
            for k in 0..8 {
                sn += num[k];
                sd += den[k];
            }
            o[i] = sn;
            o[n_post + i] = sd;
        }
    }
    out
}

/// Gradients for the output adjoint [B, 2·n_post]: [gx (B·n_pre) | gγ | gμ | gw | gE].
#[inline(always)]
fn rev_bwd<T: Real>(x: &[T], p: &[T], go: &[T], b: usize, n_pre: usize, n_post: usize) -> Vec<T> {
    let m = n_pre * n_post;
    let [g, mu, w, e] = rev_params(p, n_pre, n_post);
    let mut gx = vec![T::ZERO; b * n_pre];
    let mut gp: [Vec<T>; 4] = std::array::from_fn(|_| vec![T::ZERO; m]);
    let mut sig = vec![T::ZERO; m];
    for bi in 0..b {
        let xb = &x[bi * n_pre..(bi + 1) * n_pre];
        for i in 0..n_post {
            let r = i * n_pre..(i + 1) * n_pre;
            let (z, ga, m_) = (&mut sig[r.clone()], &g[r.clone()], &mu[r]);
            for j in 0..n_pre {
                z[j] = ga[j] * (xb[j] - m_[j]);
            }
        }
        T::sigmoid_inplace(&mut sig);
        let gob = &go[bi * 2 * n_post..(bi + 1) * 2 * n_post];
        let gxb = &mut gx[bi * n_pre..(bi + 1) * n_pre];
        let [ggam, gmu, gw, ge] = &mut gp;
        for i in 0..n_post {
            let (gn, gd) = (gob[i], gob[n_post + i]);
            let r = i * n_pre..(i + 1) * n_pre;
            let (sg, ga, m_, wv, ev) = (
                &sig[r.clone()],
                &g[r.clone()],
                &mu[r.clone()],
                &w[r.clone()],
                &e[r.clone()],
            );
            let (ggam, gmu, gw, ge) = (
                &mut ggam[r.clone()],
                &mut gmu[r.clone()],
                &mut gw[r.clone()],
                &mut ge[r],
            );
            for j in 0..n_pre {
                let sv = sg[j];
                // ∂/∂A of (gn·Σ A E + gd·Σ A), A = w σ(z)
                let da = gn * ev[j] + gd;
                gw[j] += da * sv;
                ge[j] += gn * wv[j] * sv;
                let d = da * wv[j] * sv * (T::ONE - sv);
                ggam[j] += d * (xb[j] - m_[j]);
                gmu[j] -= d * ga[j];
                gxb[j] += d * ga[j];
            }
        }
    }
    let mut out = gx;
    for v in &gp {
        out.extend(transpose(v, n_post, n_pre));
    }
    out
}

dispatch_wide!(fn rev_fwd_wide<T>(x: &[T], p: &[T], b: usize, n_pre: usize, n_post: usize) -> Vec<T> = rev_fwd);
dispatch_wide!(fn rev_bwd_wide<T>(x: &[T], p: &[T], go: &[T], b: usize, n_pre: usize, n_post: usize) -> Vec<T> = rev_bwd);

impl CustomOp2 for RevDrive {
    fn name(&self) -> &'static str {
        "reversal-drive"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, n_pre, n_post) = rev_dims(l1, l2)?;
        let c = |s, l| contiguous(s, l, "reversal_drive");
        let out = match (s1, s2) {
            (CpuStorage::F32(x), CpuStorage::F32(p)) => {
                CpuStorage::F32(rev_fwd_wide(c(x, l1)?, c(p, l2)?, b, n_pre, n_post))
            }
            (CpuStorage::F64(x), CpuStorage::F64(p)) => {
                let c = |s, l| contiguous(s, l, "reversal_drive");
                CpuStorage::F64(rev_fwd_wide(c(x, l1)?, c(p, l2)?, b, n_pre, n_post))
            }
            _ => candle_core::bail!("reversal_drive supports f32 and f64 of one dtype"),
        };
        Ok((out, Shape::from((b, 2 * n_post))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        p: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (b, n_pre) = x.dims2()?;
        let (_, _, n_post) = p.dims3()?;
        let flat = x.apply_op3_no_bwd(p, &grad.contiguous()?, &RevDriveGrad)?;
        let gx = flat.narrow(0, 0, b * n_pre)?.reshape((b, n_pre))?;
        let gp = flat
            .narrow(0, b * n_pre, 4 * n_pre * n_post)?
            .reshape((4, n_pre, n_post))?;
        Ok((Some(gx), Some(gp)))
    }
}

impl CustomOp3 for RevDriveGrad {
    fn name(&self) -> &'static str {
        "reversal-drive-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, n_pre, n_post) = rev_dims(l1, l2)?;
        if l3.shape().dims() != [b, 2 * n_post] {
            candle_core::bail!("reversal_drive grad: bad shape {:?}", l3.shape());
        }
        let out = match (s1, s2, s3) {
            (CpuStorage::F32(x), CpuStorage::F32(p), CpuStorage::F32(g)) => {
                let c = |s, l| contiguous(s, l, "reversal_drive");
                CpuStorage::F32(rev_bwd_wide(
                    c(x, l1)?,
                    c(p, l2)?,
                    c(g, l3)?,
                    b,
                    n_pre,
                    n_post,
                ))
            }
            (CpuStorage::F64(x), CpuStorage::F64(p), CpuStorage::F64(g)) => {
                let c = |s, l| contiguous(s, l, "reversal_drive");
                CpuStorage::F64(rev_bwd_wide(
                    c(x, l1)?,
                    c(p, l2)?,
                    c(g, l3)?,
                    b,
                    n_pre,
                    n_post,
                ))
            }
            _ => candle_core::bail!("reversal_drive supports f32 and f64 of one dtype"),
        };
        Ok((out, Shape::from(b * n_pre + 4 * n_pre * n_post)))
    }
}
