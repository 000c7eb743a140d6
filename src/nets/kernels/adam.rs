//! `adam_step`: one Adam step (PyTorch's `torch.optim.Adam`, weight decay 0) for an f32
//! parameter in a single vectorised pass over p, g, m and v, where candle ops take a dozen
//! passes and temporaries (`optim::Adam`'s plain path).
//!
//! Per element, in this order and in f32, as the plain path's candle ops compute it (a tensor
//! times a scalar is `x·a + 0`, plus a scalar `x·1 + b`; `+ 0` is kept, since it turns −0 into
//! +0), so both paths give the same bits:
//!   g ← g·s + 0                      (only with gradient-norm clipping)
//!   m ← (m·β1 + 0) + (g·(1 − β1) + 0)
//!   v ← (v·β2 + 0) + (g²·(1 − β2) + 0)
//!   p ← p − ((m / ((√v·(1/√bc2) + 0)·1 + ε))·step + 0),   step = lr / bc1
//! IEEE square root and division are exactly rounded in their vector forms too.

use candle_core::{DType, Result, Storage, Tensor};

use super::shared::multiversion;

/// One step's f32 constants (see the file's doc).
#[derive(Debug, Clone, Copy)]
pub struct AdamConsts {
    /// Gradient scale from norm clipping; None: no scaling.
    pub scale: Option<f32>,
    pub beta1: f32,
    pub one_minus_beta1: f32,
    pub beta2: f32,
    pub one_minus_beta2: f32,
    pub inv_sqrt_bc2: f32,
    pub eps: f32,
    pub step_size: f32,
}

multiversion! {
    fn step_f32(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], c: &AdamConsts) {
        let s = c.scale.unwrap_or(1.0);
        let scaled = c.scale.is_some();
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            let g = if scaled { g * s + 0.0 } else { g };
            let mn = (*m * c.beta1 + 0.0) + (g * c.one_minus_beta1 + 0.0);
            let vn = (*v * c.beta2 + 0.0) + ((g * g) * c.one_minus_beta2 + 0.0);
            let denom = (vn.sqrt() * c.inv_sqrt_bc2 + 0.0) * 1.0 + c.eps;
            *p -= (mn / denom) * c.step_size + 0.0;
            *m = mn;
            *v = vn;
        }
    }
}

fn f32_contiguous(t: &Tensor) -> Result<Option<Vec<f32>>> {
    let (s, l) = t.storage_and_layout();
    match (&*s, l.contiguous_offsets()) {
        (Storage::Cpu(c), Some((a, b))) => Ok(Some(c.as_slice::<f32>()?[a..b].to_vec())),
        _ => Ok(None),
    }
}

/// The new (p, m, v) after one step from gradient `g`; `None` when the four are not f32 CPU
/// tensors of one shape (the caller then takes the plain path).
pub fn adam_step(
    p: &Tensor,
    g: &Tensor,
    m: &Tensor,
    v: &Tensor,
    c: &AdamConsts,
) -> Result<Option<(Tensor, Tensor, Tensor)>> {
    let all = [p, g, m, v];
    if all
        .iter()
        .any(|t| t.dtype() != DType::F32 || !t.device().is_cpu() || t.shape() != p.shape())
    {
        return Ok(None);
    }
    let (Some(mut pn), Some(mut mn), Some(mut vn)) =
        (f32_contiguous(p)?, f32_contiguous(m)?, f32_contiguous(v)?)
    else {
        return Ok(None);
    };
    {
        let (s, l) = g.storage_and_layout();
        let (Storage::Cpu(cs), Some((a, b))) = (&*s, l.contiguous_offsets()) else {
            return Ok(None);
        };
        step_f32(&mut pn, &cs.as_slice::<f32>()?[a..b], &mut mn, &mut vn, c);
    }
    let (shape, dev) = (p.shape(), p.device());
    Ok(Some((
        Tensor::from_vec(pn, shape, dev)?,
        Tensor::from_vec(mn, shape, dev)?,
        Tensor::from_vec(vn, shape, dev)?,
    )))
}
