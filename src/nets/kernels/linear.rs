//! `linear`: G stacked dense layers y_g = σ(x_g·W_g + b_g) as one op with its backward, for
//! x [G, B, I], W [G, I, O], b [G, 1, O] (G = 2 for the twin critics of `algos::offpolicy`).
//!
//! candle runs a layer as matmul, broadcast bias add and activation, three ops with three
//! zeroed [G, B, O] temporaries, and its matmul backward computes both operand gradients even
//! when an operand is detached. Here:
//! - forward: the bias rows are written into the output and gemm accumulates x·W onto them
//!   (dst = dst + x·W), then σ is applied in place. When a backward can follow, the same pass
//!   also writes σ'(z) (for GELU one exp serves both), so the backward evaluates no activation
//!   at all; an identity layer keeps nothing;
//! - backward: g_z = g_y ⊙ σ'(z); ∂x = g_z·Wᵀ, ∂W = xᵀ·g_z, ∂b = Σ_B g_z, each computed only for
//!   an operand that takes part in the graph (`track_op`): the actor's step through the frozen
//!   critics gets ∂x alone, the critic loss on replayed (constant) inputs skips the first ∂x;
//! - the G groups are independent: with more than one compute thread they run on separate
//!   threads (one gemm each, no intra-gemm threading), which is how the two critics use two
//!   cores. The arithmetic of each group is the same whatever the thread count, so results do
//!   not depend on it.
//!
//! [`dense`] is the same op for one layer with `torch.nn.Linear`'s [O, I] weight (the actors'
//! trunks), read through gemm's strides without a transposed copy.
//!
//! σ' from z: GELU Φ(z) + z·φ(z) (`gelu`), ReLU 1[z > 0], tanh 1 − tanh²(z), identity 1.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Storage, Tensor};
use gemm::{Parallelism, gemm};

use super::gelu::{gelu_fwd_deriv_f32, gelu_inplace_f32, normal_cdf_pdf_f64};

/// The activation after the affine map (a kernel-local copy of `nets::layers::Activation`, plus
/// the identity of an output layer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinearAct {
    Identity,
    Relu,
    Gelu,
    Tanh,
}

/// σ(x·W + b) for stacked groups: x [G, B, I], w [G, I, O], b [G, 1, O] → [G, B, O]; f32 or
/// f64 on the CPU.
pub fn stacked_linear(x: &Tensor, w: &Tensor, b: &Tensor, act: LinearAct) -> Result<Tensor> {
    linear_op(x, w, b, act, false)
}

/// σ(x·Wᵀ + b) for one layer in `torch.nn.Linear`'s layout: x [B, I], w [O, I], b [O] → [B, O].
pub fn dense(x: &Tensor, w: &Tensor, b: &Tensor, act: LinearAct) -> Result<Tensor> {
    let y = linear_op(
        &x.unsqueeze(0)?,
        &w.unsqueeze(0)?,
        &b.reshape((1, 1, ()))?,
        act,
        true,
    )?;
    y.squeeze(0)
}

/// `w_t`: w is [G, O, I] (each group's weight transposed).
fn linear_op(x: &Tensor, w: &Tensor, b: &Tensor, act: LinearAct, w_t: bool) -> Result<Tensor> {
    let (g, _, i) = x.dims3()?;
    let (gw, iw, o) = match w_t {
        false => w.dims3()?,
        true => {
            let (gw, o, iw) = w.dims3()?;
            (gw, iw, o)
        }
    };
    if gw != g || iw != i || b.dims3()? != (g, 1, o) {
        candle_core::bail!(
            "stacked_linear: x {:?}, w {:?}, b {:?} do not fit [G, B, I], [G, I, O], [G, 1, O]",
            x.dims(),
            w.dims(),
            b.dims()
        );
    }
    let keep_deriv = x.track_op() || w.track_op() || b.track_op();
    let op = StackedLinear {
        act,
        w_t,
        keep_deriv,
        deriv: Mutex::new(None),
    };
    x.contiguous()?
        .apply_op3(&w.contiguous()?, &b.contiguous()?, op)
}

struct StackedLinear {
    act: LinearAct,
    /// w is [G, O, I].
    w_t: bool,
    keep_deriv: bool,
    /// σ'(z) of the forward's pre-activation z, for the backward (none for the identity).
    deriv: Mutex<Option<Tensor>>,
}

/// What the two dtypes share: gemm, σ and σ' on slices.
trait Elem: candle_core::WithDType + Copy + Send + Sync + 'static {
    const ZERO: Self;
    const ONE: Self;
    /// zy ← σ(zy).
    fn act_inplace(act: LinearAct, zy: &mut [Self]);
    /// zy ← σ(zy) and d ← σ'(zy) in one pass (not called for the identity).
    fn act_fwd_deriv(act: LinearAct, zy: &mut [Self], d: &mut [Self]);
    /// g_z = g ⊙ σ'(z), given d = σ'(z) (ReLU selects, so that g's zeros keep their sign).
    fn act_bwd(act: LinearAct, d: &[Self], g: &[Self], gz: &mut [Self]);
    fn plus(a: Self, b: Self) -> Self;
    fn to_storage(v: Vec<Self>) -> CpuStorage;
    fn slice(s: &CpuStorage) -> Result<&[Self]>;
}

/// The backward's shared step for both dtypes: ReLU selects, the others multiply.
fn times_deriv<T: Elem + std::ops::Mul<Output = T> + PartialOrd>(
    act: LinearAct,
    d: &[T],
    g: &[T],
    gz: &mut [T],
) {
    match act {
        LinearAct::Identity => gz.copy_from_slice(g),
        LinearAct::Relu => {
            for ((o, &dv), &gv) in gz.iter_mut().zip(d).zip(g) {
                *o = if dv > T::ZERO { gv } else { T::ZERO };
            }
        }
        LinearAct::Gelu | LinearAct::Tanh => {
            for ((o, &dv), &gv) in gz.iter_mut().zip(d).zip(g) {
                *o = gv * dv;
            }
        }
    }
}

impl Elem for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn act_inplace(act: LinearAct, zy: &mut [f32]) {
        match act {
            LinearAct::Identity => {}
            LinearAct::Relu => zy.iter_mut().for_each(|v| *v = v.max(0.0)),
            LinearAct::Gelu => gelu_inplace_f32(zy),
            LinearAct::Tanh => zy.iter_mut().for_each(|v| *v = v.tanh()),
        }
    }
    fn act_fwd_deriv(act: LinearAct, zy: &mut [f32], d: &mut [f32]) {
        match act {
            LinearAct::Identity => d.fill(1.0),
            LinearAct::Relu => {
                for (v, dv) in zy.iter_mut().zip(d.iter_mut()) {
                    *dv = if *v > 0.0 { 1.0 } else { 0.0 };
                    *v = v.max(0.0);
                }
            }
            LinearAct::Gelu => gelu_fwd_deriv_f32(zy, d),
            LinearAct::Tanh => {
                for (v, dv) in zy.iter_mut().zip(d.iter_mut()) {
                    let t = v.tanh();
                    *v = t;
                    *dv = 1.0 - t * t;
                }
            }
        }
    }
    fn act_bwd(act: LinearAct, d: &[f32], g: &[f32], gz: &mut [f32]) {
        times_deriv(act, d, g, gz)
    }
    fn plus(a: f32, b: f32) -> f32 {
        a + b
    }
    fn to_storage(v: Vec<f32>) -> CpuStorage {
        CpuStorage::F32(v)
    }
    fn slice(s: &CpuStorage) -> Result<&[f32]> {
        s.as_slice::<f32>()
    }
}

impl Elem for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn act_inplace(act: LinearAct, zy: &mut [f64]) {
        for v in zy.iter_mut() {
            *v = match act {
                LinearAct::Identity => *v,
                LinearAct::Relu => v.max(0.0),
                LinearAct::Gelu => *v * normal_cdf_pdf_f64(*v).0,
                LinearAct::Tanh => v.tanh(),
            };
        }
    }
    fn act_fwd_deriv(act: LinearAct, zy: &mut [f64], d: &mut [f64]) {
        for (v, dv) in zy.iter_mut().zip(d.iter_mut()) {
            let z = *v;
            (*v, *dv) = match act {
                LinearAct::Identity => (z, 1.0),
                LinearAct::Relu => (z.max(0.0), if z > 0.0 { 1.0 } else { 0.0 }),
                LinearAct::Gelu => {
                    let (cdf, pdf) = normal_cdf_pdf_f64(z);
                    (z * cdf, cdf + z * pdf)
                }
                LinearAct::Tanh => {
                    let t = z.tanh();
                    (t, 1.0 - t * t)
                }
            };
        }
    }
    fn act_bwd(act: LinearAct, d: &[f64], g: &[f64], gz: &mut [f64]) {
        times_deriv(act, d, g, gz)
    }
    fn plus(a: f64, b: f64) -> f64 {
        a + b
    }
    fn to_storage(v: Vec<f64>) -> CpuStorage {
        CpuStorage::F64(v)
    }
    fn slice(s: &CpuStorage) -> Result<&[f64]> {
        s.as_slice::<f64>()
    }
}

/// dst [m, n] (row-major) = (accumulate ? dst : 0) + lhs·rhs, where lhs is [m, k] and rhs
/// [k, n], each given by its row and column strides, on one thread.
#[allow(clippy::too_many_arguments)]
fn mm<T: Elem>(
    dst: &mut [T],
    accumulate: bool,
    (m, n, k): (usize, usize, usize),
    lhs: &[T],
    (lhs_rs, lhs_cs): (usize, usize),
    rhs: &[T],
    (rhs_rs, rhs_cs): (usize, usize),
    parallelism: Parallelism,
) {
    debug_assert!(dst.len() >= m * n);
    debug_assert!(m == 0 || k == 0 || lhs.len() > (m - 1) * lhs_rs + (k - 1) * lhs_cs);
    debug_assert!(k == 0 || n == 0 || rhs.len() > (k - 1) * rhs_rs + (n - 1) * rhs_cs);
    // SAFETY: the three pointers cover the index ranges the strides reach (asserted above in
    // debug builds; every caller passes whole [G, ·, ·] blocks of matching dims).
    unsafe {
        gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            T::ONE,
            T::ONE,
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// Run `f(g, out_g, parallelism)` for every group g over `out` split into G equal chunks. With
/// more than one compute thread, several groups run on separate threads (each gemm on one),
/// and a single group gets gemm's own threading.
fn per_group<T: Send, F: Fn(usize, &mut [T], Parallelism) + Sync>(
    out: &mut [T],
    groups: usize,
    f: F,
) {
    if groups == 0 || out.is_empty() {
        return;
    }
    let chunk = out.len() / groups;
    let threads = super::shared::compute_threads();
    if threads > 1 && groups > 1 {
        use rayon::prelude::*;
        out.par_chunks_mut(chunk)
            .enumerate()
            .for_each(|(g, o)| f(g, o, Parallelism::None));
    } else {
        let par = if threads > 1 {
            Parallelism::Rayon(threads)
        } else {
            Parallelism::None
        };
        out.chunks_mut(chunk)
            .enumerate()
            .for_each(|(g, o)| f(g, o, par));
    }
}

/// Row and column strides of each group's weight read as [I, O] (`w_t`: stored [O, I]).
fn w_strides(i: usize, o: usize, w_t: bool) -> (usize, usize) {
    if w_t { (1, i) } else { (o, 1) }
}

/// y = σ(x·W + b), and σ'(x·W + b) when `keep_deriv` (and σ is not the identity).
fn forward<T: Elem>(
    x: &[T],
    w: &[T],
    b: &[T],
    (g, bs, i, o): (usize, usize, usize, usize),
    act: LinearAct,
    w_t: bool,
    keep_deriv: bool,
) -> (Vec<T>, Option<Vec<T>>) {
    // The bias rows are the initial value gemm accumulates onto (no zeroed buffer first).
    let mut y = Vec::with_capacity(g * bs * o);
    for k in 0..g {
        let bias = &b[k * o..(k + 1) * o];
        for _ in 0..bs {
            y.extend_from_slice(bias);
        }
    }
    per_group(&mut y, g, |k, yk, par| {
        let (xk, wk) = (
            &x[k * bs * i..(k + 1) * bs * i],
            &w[k * i * o..(k + 1) * i * o],
        );
        mm(
            yk,
            true,
            (bs, o, i),
            xk,
            (i, 1),
            wk,
            w_strides(i, o, w_t),
            par,
        );
    });
    if keep_deriv && act != LinearAct::Identity {
        let mut d = vec![T::ZERO; y.len()];
        T::act_fwd_deriv(act, &mut y, &mut d);
        (y, Some(d))
    } else {
        T::act_inplace(act, &mut y);
        (y, None)
    }
}

impl CustomOp3 for StackedLinear {
    fn name(&self) -> &'static str {
        "stacked-linear"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sw: &CpuStorage,
        lw: &Layout,
        sb: &CpuStorage,
        lb: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (g, bs, i) = lx.shape().dims3()?;
        let lw3 = lw.shape().dims3()?;
        let o = if self.w_t { lw3.1 } else { lw3.2 };
        let shape = Shape::from((g, bs, o));
        fn run<T: Elem>(
            op: &StackedLinear,
            s: [&CpuStorage; 3],
            l: [&Layout; 3],
            dims: (usize, usize, usize, usize),
            shape: &Shape,
        ) -> Result<CpuStorage> {
            let x = part(T::slice(s[0])?, l[0])?;
            let w = part(T::slice(s[1])?, l[1])?;
            let b = part(T::slice(s[2])?, l[2])?;
            let (y, d) = forward(x, w, b, dims, op.act, op.w_t, op.keep_deriv);
            if let Some(d) = d {
                let dt = Tensor::from_vec(d, shape, &candle_core::Device::Cpu)?;
                *op.deriv.lock().expect("deriv lock") = Some(dt);
            }
            Ok(T::to_storage(y))
        }
        let (s, l) = ([sx, sw, sb], [lx, lw, lb]);
        let out = match (sx, sw, sb) {
            (CpuStorage::F32(_), CpuStorage::F32(_), CpuStorage::F32(_)) => {
                run::<f32>(self, s, l, (g, bs, i, o), &shape)?
            }
            (CpuStorage::F64(_), CpuStorage::F64(_), CpuStorage::F64(_)) => {
                run::<f64>(self, s, l, (g, bs, i, o), &shape)?
            }
            _ => candle_core::bail!("stacked_linear: x, w, b must all be f32 or all f64"),
        };
        Ok((out, shape))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let d = self.deriv.lock().expect("deriv lock").clone();
        if d.is_none() && self.act != LinearAct::Identity {
            candle_core::bail!("stacked_linear: backward through a forward that kept no state");
        }
        let grad = grad.contiguous()?;
        let want = [x.track_op(), w.track_op(), b.track_op()];
        match x.dtype() {
            DType::F32 => backward::<f32>(self.act, self.w_t, [x, w, &grad], d.as_ref(), want),
            DType::F64 => backward::<f64>(self.act, self.w_t, [x, w, &grad], d.as_ref(), want),
            d => candle_core::bail!("stacked_linear: unsupported dtype {d:?}"),
        }
    }
}

fn part<'a, T>(v: &'a [T], l: &Layout) -> Result<&'a [T]> {
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("stacked_linear needs contiguous inputs"),
    }
}

/// The three gradients of a [`StackedLinear`], each only where `want` asks for it.
/// `t` = [x, w, grad_y]; `deriv`: σ'(z) (None for the identity).
type Grads = (Option<Tensor>, Option<Tensor>, Option<Tensor>);
fn backward<T: Elem>(
    act: LinearAct,
    w_t: bool,
    t: [&Tensor; 3],
    deriv: Option<&Tensor>,
    want: [bool; 3],
) -> Result<Grads> {
    let (g, bs, i) = t[0].dims3()?;
    let o = t[2].dims3()?.2;
    let guards: Vec<_> = t
        .iter()
        .copied()
        .chain(deriv)
        .map(|v| v.storage_and_layout())
        .collect();
    let mut sl: Vec<&[T]> = Vec::with_capacity(4);
    for (s, l) in &guards {
        match &**s {
            Storage::Cpu(c) => sl.push(part(T::slice(c)?, l)?),
            _ => candle_core::bail!("stacked_linear runs on the CPU only"),
        }
    }
    let (x, w, gy) = (sl[0], sl[1], sl[2]);
    // The identity's g_z is g_y itself.
    let gz_own;
    let gz: &[T] = match sl.get(3) {
        Some(d) => {
            let mut v = vec![T::ZERO; g * bs * o];
            T::act_bwd(act, d, gy, &mut v);
            gz_own = v;
            &gz_own
        }
        None => gy,
    };
    let dev = candle_core::Device::Cpu;
    let gx = if want[0] {
        let mut gx = vec![T::ZERO; g * bs * i];
        per_group(&mut gx, g, |k, out, par| {
            let gzk = &gz[k * bs * o..(k + 1) * bs * o];
            let wk = &w[k * i * o..(k + 1) * i * o];
            // [B, O]·Wᵀ, Wᵀ read as [O, I] with W's strides swapped
            let (rs, cs) = w_strides(i, o, w_t);
            mm(out, false, (bs, i, o), gzk, (o, 1), wk, (cs, rs), par);
        });
        Some(Tensor::from_vec(gx, (g, bs, i), &dev)?)
    } else {
        None
    };
    let gw = if want[1] {
        let mut gw = vec![T::ZERO; g * i * o];
        per_group(&mut gw, g, |k, out, par| {
            let gzk = &gz[k * bs * o..(k + 1) * bs * o];
            let xk = &x[k * bs * i..(k + 1) * bs * i];
            if w_t {
                // g_zᵀ·x [O, I]: g_zᵀ[o][b] = g_z[b·O + o]
                mm(out, false, (o, i, bs), gzk, (1, o), xk, (i, 1), par);
            } else {
                // xᵀ·g_z [I, O]: xᵀ[i][b] = x[b·I + i]
                mm(out, false, (i, o, bs), xk, (1, i), gzk, (o, 1), par);
            }
        });
        let shape = if w_t { (g, o, i) } else { (g, i, o) };
        Some(Tensor::from_vec(gw, shape, &dev)?)
    } else {
        None
    };
    let gb = if want[2] {
        let mut gb = vec![T::ZERO; g * o];
        for k in 0..g {
            let acc = &mut gb[k * o..(k + 1) * o];
            for row in gz[k * bs * o..(k + 1) * bs * o].chunks(o) {
                for (a, &v) in acc.iter_mut().zip(row) {
                    *a = T::plus(*a, v);
                }
            }
        }
        Some(Tensor::from_vec(gb, (g, 1, o), &dev)?)
    } else {
        None
    };
    Ok((gx, gw, gb))
}
