//! The forward half of the `smode_ode` kernel: SmODE's ODE module, three layers × `unfolds`
//! semi-implicit Euler steps of eq. 15, with the eq. 16 sums. Here are the module's shape and
//! schedule ([`OdeSpec`]), each layer's effective parameters (softplus of w, C_m, g_l), the
//! presynaptic terms and the per-sample forward pass with the record the backward replays.
//! The op and its backward (the adjoint of eq. 15) are in `smode_ode`, which imports this file;
//! this file does not import it back, so the kernel's two halves form no import cycle.

use candle_core::{Layout, Result};

use super::shared::{Real, transpose};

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

/// Shape and schedule of the SmODE ODE module for [`smode_ode`](super::smode_ode()).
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

    pub(super) fn counts(&self, k: usize) -> bool {
        !self.last_only || k + 1 == self.unfolds
    }

    /// Layers whose presynaptic input changes from unfold to unfold (joint schedule, l > 0);
    /// the others have S, h, g fixed over the unfolds.
    pub(super) fn varying(&self, l: usize) -> bool {
        self.joint && l > 0
    }

    pub(super) fn check(
        &self,
        b: usize,
        feat: &Layout,
        state: &Layout,
        params: &Layout,
    ) -> Result<()> {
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

/// max(x, 0) + ln(1 + e^{−|x|}), the same form as `layers::softplus`.
#[inline(always)]
pub(super) fn softplus_s<T: Real>(x: T) -> T {
    x.softplus()
}

#[inline(always)]
pub(super) fn sigmoid_s<T: Real>(x: T) -> T {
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
pub(super) struct LayerEff<'a, T> {
    pub(super) np: usize,
    pub(super) nq: usize,
    /// offset of this layer's block in the flat parameter vector
    pub(super) off: usize,
    // γ, μ and softplus(w) transposed to [n_post, n_pre], so that every inner loop runs over the
    // presynaptic index with contiguous operands (vectorises for n_pre = 256).
    pub(super) gamma: Vec<T>,
    pub(super) mu: Vec<T>,
    pub(super) w: Vec<T>,
    pub(super) w_raw: &'a [T],
    pub(super) wh: &'a [T],
    pub(super) bh: &'a [T],
    pub(super) cm_raw: &'a [T],
    pub(super) gl_raw: Option<&'a [T]>,
    pub(super) vl: Option<&'a [T]>,
    pub(super) cm: Vec<T>,
    /// C_m/Δt
    pub(super) cm_t: Vec<T>,
    /// g_l·v_l (0 without leak)
    pub(super) ln: Vec<T>,
    /// C_m/Δt + g_l + ε
    pub(super) den: Vec<T>,
    pub(super) inv_cm: Vec<T>,
}

#[inline(always)]
pub(super) fn layer_effs<'a, T: Real>(p: &'a [T], spec: &OdeSpec) -> Vec<LayerEff<'a, T>> {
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

/// Per-sample record of a forward pass, kept for the backward.
pub(super) struct Trace<T> {
    /// per layer: states before each unfold, [K · nq]
    pub(super) x_old: Vec<Vec<T>>,
    /// per layer: final state [nq]
    pub(super) x_fin: Vec<Vec<T>>,
    /// per layer: σ buffers [slots · m] and S, h, g [slots · nq]; slots = K if varying, else 1
    pub(super) sig: Vec<Vec<T>>,
    pub(super) s: Vec<Vec<T>>,
    pub(super) h: Vec<Vec<T>>,
    pub(super) g: Vec<Vec<T>>,
}

impl<T: Real> Trace<T> {
    pub(super) fn new(spec: &OdeSpec) -> Self {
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
pub(super) fn ode_sample<T: Real>(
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

/// Forward of the whole batch: [B, Σn + 2].
#[inline(always)]
pub(super) fn ode_fwd<T: Real>(
    feat: &[T],
    state: &[T],
    p: &[T],
    spec: &OdeSpec,
    b: usize,
) -> Vec<T> {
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
