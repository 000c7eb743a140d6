//! What more than one kernel uses: the plain-path switch (`SMODE_PLAIN_KERNELS`), the float
//! traits the kernels are generic over (`Float` for `synaptic_drive`, `Real` for `smode_ode`
//! and `reversal_drive`), the slice helpers (a candle storage to its contiguous slice, and the
//! transpose that puts the presynaptic index innermost), the libm-free f32 math that lets the
//! loops vectorise, and the run-time AVX dispatch (`multiversion!`, `dispatch_wide!`).
//!
//! The kernel files import these as `super::shared::…`, never through the re-exports of
//! `kernels`: a child naming its parent while the parent re-exports the child would make the
//! two import each other.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

use candle_core::{Layout, Result};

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

/// The kernel family gemm runs the matrix products on here, as it picks it at run time: its
/// AVX-512 kernels need the `avx512` feature (default) and the CPU's AVX-512F. The choice
/// changes the floating-point summation order, so a seed's run reproduces bit for bit only on
/// the same family (docs/reliability.md, "Same seed, same numbers").
pub fn matmul_kernels() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if cfg!(feature = "avx512") && std::arch::is_x86_feature_detected!("avx512f") {
            return "AVX-512";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return "AVX2+FMA";
        }
    }
    "generic"
}

/// Threads the fused kernels may use (0: not set, follow candle's own count). Set once by the
/// binary from `--threads`; candle itself is then kept on one thread, because its element-wise
/// ops synchronise their workers with spinning barriers, which cost more than they save at RL
/// sizes and stall whenever another process takes a core (docs/performance.md).
static COMPUTE_THREADS: AtomicUsize = AtomicUsize::new(0);

/// Let the fused kernels use `n` threads of rayon's global pool (which must have at least `n`).
pub fn set_compute_threads(n: usize) {
    COMPUTE_THREADS.store(n, Ordering::Relaxed);
}

/// The threads the fused kernels use: [`set_compute_threads`]'s, else candle's count.
pub fn compute_threads() -> usize {
    match COMPUTE_THREADS.load(Ordering::Relaxed) {
        0 => candle_core::utils::get_num_threads(),
        n => n,
    }
}

pub(super) trait Float: Copy + Into<f64> + 'static {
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

pub(super) fn slice<'a, T>(v: &'a [T], l: &Layout) -> Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("synaptic_drive needs contiguous inputs"),
    }
}

pub(super) fn contiguous<'a, T>(v: &'a [T], l: &Layout, what: &str) -> Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("{what} needs contiguous inputs"),
    }
}

pub(super) fn cpu_slice<'a, T: candle_core::WithDType>(
    s: &'a candle_core::Storage,
    l: &Layout,
) -> Result<&'a [T]> {
    match s {
        candle_core::Storage::Cpu(c) => contiguous(c.as_slice::<T>()?, l, "smode_ode"),
        _ => candle_core::bail!("smode_ode runs on the CPU only"),
    }
}

/// [rows, cols] row-major → [cols, rows].
#[inline(always)]
pub(super) fn transpose<T: Real>(a: &[T], rows: usize, cols: usize) -> Vec<T> {
    let mut out = vec![T::ZERO; rows * cols];
    for j in 0..rows {
        let row = &a[j * cols..(j + 1) * cols];
        for i in 0..cols {
            out[i * rows + j] = row[i];
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Vectorisable f32 math
// ---------------------------------------------------------------------------------------------

/// Compile `body` three times (AVX-512, AVX2+FMA, baseline) and pick the widest the CPU has at
/// run time: the crate is built for baseline x86-64, where LLVM would only use 4-wide SSE.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) {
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
pub(super) use multiversion;

/// e^x in f32 without a libm call (so loops over it vectorise): x = k·ln 2 + r with k the
/// nearest integer to x/ln 2 and |r| ≤ ln 2 / 2, e^r from its Taylor series to r^7 (truncation
/// error below 6e-9 relative), 2^k built in the exponent bits. Cody–Waite split of ln 2 keeps r
/// exact to f32 rounding. Inputs are clamped to [−87, 88], where 2^k stays a normal number.
#[inline(always)]
pub(super) fn exp_f32(x: f32) -> f32 {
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
    /// s ← σ(s) = 1/(1 + e^{−s}) in place.
    fn sigmoid_inplace_f32(s: &mut [f32]) {
        for v in s.iter_mut() {
            *v = 1.0 / (1.0 + exp_f32(-*v));
        }
    }
}

/// The float operations the ODE kernel needs, for f32 (training) and f64 (gradient checks).
pub(super) trait Real:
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
pub(super) use dispatch_wide;
