//! `smode_ode`: SmODE's whole ODE module (three layers × `unfolds` semi-implicit Euler steps,
//! eq. 15, with the eq. 16 sums) as one op; its backward recomputes the forward per sample and
//! runs the adjoint of eq. 15 back through the unfolds. At batch 1 this replaces ~250 candle ops.
//!
//! This file holds the op and its backward; the spec, the effective parameters and the forward
//! pass (which the backward recomputes) are in `smode_ode_fwd`.

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};

use super::shared::{Real, contiguous, cpu_slice, dispatch_wide, transpose};
use super::smode_ode_fwd::{
    LayerEff, OdeLeak, OdeSpec, Trace, layer_effs, ode_fwd, ode_sample, sigmoid_s, softplus_s,
};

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

/// Backward of `pre_terms` (in `smode_ode_fwd`) for adjoints aS, ah (ah already through tanh):
/// adds to the layer's parameter gradients and to gpre.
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

dispatch_wide!(fn ode_fwd_wide<T>(feat: &[T], state: &[T], p: &[T], spec: &OdeSpec, b: usize) -> Vec<T> = ode_fwd);
dispatch_wide!(fn ode_bwd_wide<T>(feat: &[T], state: &[T], p: &[T], go: &[T], spec: &OdeSpec, b: usize) -> (Vec<T>, Vec<T>, Vec<T>) = ode_bwd);

/// Rows per thread below which a batch stays on one thread (a thread hand-off costs more than
/// a few samples' unfolds).
const MIN_ROWS_PER_THREAD: usize = 32;

/// The batch split into one contiguous block of rows per compute thread (one block with one
/// thread or a small batch).
fn row_blocks(b: usize) -> Vec<(usize, usize)> {
    let threads = super::shared::compute_threads()
        .min(b / MIN_ROWS_PER_THREAD)
        .max(1);
    let per = b.div_ceil(threads);
    (0..threads)
        .map(|t| (t * per, ((t + 1) * per).min(b)))
        .filter(|(a, e)| a < e)
        .collect()
}

/// The forward, its row blocks on separate threads. Samples are independent, so the output is
/// the same whatever the split.
fn fwd_chunked<T: Real + Send + Sync>(
    feat: &[T],
    state: &[T],
    p: &[T],
    spec: &OdeSpec,
    b: usize,
) -> Vec<T> {
    use rayon::prelude::*;
    let blocks = row_blocks(b);
    if blocks.len() == 1 {
        return ode_fwd_wide(feat, state, p, spec, b);
    }
    let (n0, ns) = (spec.sizes[0].0, spec.state_dim());
    let parts: Vec<Vec<T>> = blocks
        .par_iter()
        .map(|&(a, e)| {
            ode_fwd_wide(
                &feat[a * n0..e * n0],
                &state[a * ns..e * ns],
                p,
                spec,
                e - a,
            )
        })
        .collect();
    parts.concat()
}

/// The backward, its row blocks on separate threads: the per-sample gradients are concatenated,
/// the parameter gradients summed over the blocks in block order (so a given thread count always
/// gives the same bits; different counts differ by rounding).
type OdeGrads<T> = (Vec<T>, Vec<T>, Vec<T>);
fn bwd_chunked<T: Real + Send + Sync>(
    feat: &[T],
    state: &[T],
    p: &[T],
    go: &[T],
    spec: &OdeSpec,
    b: usize,
) -> OdeGrads<T> {
    use rayon::prelude::*;
    let blocks = row_blocks(b);
    if blocks.len() == 1 {
        return ode_bwd_wide(feat, state, p, go, spec, b);
    }
    let (n0, ns) = (spec.sizes[0].0, spec.state_dim());
    let parts: Vec<OdeGrads<T>> = blocks
        .par_iter()
        .map(|&(a, e)| {
            let (f, s) = (&feat[a * n0..e * n0], &state[a * ns..e * ns]);
            ode_bwd_wide(f, s, p, &go[a * (ns + 2)..e * (ns + 2)], spec, e - a)
        })
        .collect();
    let mut gp = vec![T::ZERO; p.len()];
    let (mut gf, mut gs) = (Vec::with_capacity(b * n0), Vec::with_capacity(b * ns));
    for (f, s, g) in parts {
        gf.extend_from_slice(&f);
        gs.extend_from_slice(&s);
        for (acc, v) in gp.iter_mut().zip(g) {
            *acc += v;
        }
    }
    (gf, gs, gp)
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
                CpuStorage::F32(fwd_chunked(c(f, l1)?, c(st, l2)?, c(p, l3)?, spec, b))
            }
            (CpuStorage::F64(f), CpuStorage::F64(st), CpuStorage::F64(p)) => {
                let c = |s, l| contiguous(s, l, "smode_ode");
                CpuStorage::F64(fwd_chunked(c(f, l1)?, c(st, l2)?, c(p, l3)?, spec, b))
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
                let (gf, gs, gp) = bwd_chunked::<$t>(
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
