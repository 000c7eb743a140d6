//! `synaptic_drive`: S_bi = Σ_j w_ji σ(γ_ji (x_bj − μ_ji)), the sigmoid-synapse drive of the
//! SmODE/LTC neuron (SmODE eq. 12/15). As candle ops it is 6 ops over a [B, n_pre, n_post]
//! temporary forward and more backward; fused it is one pass each way. Tests check it against
//! the plain ops (values and gradients).

use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};

use super::shared::{Float, slice};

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
