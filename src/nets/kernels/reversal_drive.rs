//! `reversal_drive`: the LTC update's Σ_j A_ji E_ji and Σ_j A_ji in one pass, without the
//! [B, n_pre, n_post] conductance tensor: both synaptic sums of a layer of sigmoid synapses, the
//! numerator and denominator terms of the fused semi-implicit Euler step that `nets::ltc`
//! writes out (LTC, Hasani et al., AAAI 2021, as ncps' `LTCCell` implements it).

use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};

use super::shared::{Real, contiguous, dispatch_wide, transpose};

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
