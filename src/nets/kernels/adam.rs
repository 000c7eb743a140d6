//! `adam_step`: one Adam step (PyTorch's `torch.optim.Adam`, weight decay 0) for an f32
//! parameter in place, in three vectorised passes (m, v, then p) that allocate nothing, where
//! candle ops take a dozen passes and temporaries (`optim::Adam`'s plain path).
//!
//! Per element, in this order and in f32, as the plain path's candle ops compute it (a tensor
//! times a scalar is `x·a + 0`, plus a scalar `x·1 + b`; `+ 0` is kept, since it turns −0 into
//! +0), so both paths give the same bits:
//!   g ← g·s + 0                      (only with gradient-norm clipping)
//!   m ← (m·β1 + 0) + (g·(1 − β1) + 0)
//!   v ← (v·β2 + 0) + (g²·(1 − β2) + 0)
//!   p ← p − ((m / ((√v·(1/√bc2) + 0)·1 + ε))·step + 0),   step = lr / bc1
//! IEEE square root and division are exactly rounded in their vector forms too.

use candle_core::{CpuStorage, DType, InplaceOp2, InplaceOp3, Layout, Result, Tensor};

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
    /// m ← (m·β1 + 0) + (g·(1 − β1) + 0)
    fn first_moment_f32(m: &mut [f32], g: &[f32], c: &AdamConsts) {
        let s = c.scale.unwrap_or(1.0);
        let scaled = c.scale.is_some();
        for (m, &g) in m.iter_mut().zip(g) {
            let g = if scaled { g * s + 0.0 } else { g };
            *m = (*m * c.beta1 + 0.0) + (g * c.one_minus_beta1 + 0.0);
        }
    }
}

multiversion! {
    /// v ← (v·β2 + 0) + (g²·(1 − β2) + 0)
    fn second_moment_f32(v: &mut [f32], g: &[f32], c: &AdamConsts) {
        let s = c.scale.unwrap_or(1.0);
        let scaled = c.scale.is_some();
        for (v, &g) in v.iter_mut().zip(g) {
            let g = if scaled { g * s + 0.0 } else { g };
            *v = (*v * c.beta2 + 0.0) + ((g * g) * c.one_minus_beta2 + 0.0);
        }
    }
}

multiversion! {
    /// p ← p − ((m / ((√v·(1/√bc2) + 0)·1 + ε))·step + 0), from the new moments
    fn param_f32(p: &mut [f32], m: &[f32], v: &[f32], c: &AdamConsts) {
        for ((p, &m), &v) in p.iter_mut().zip(m).zip(v) {
            let denom = (v.sqrt() * c.inv_sqrt_bc2 + 0.0) * 1.0 + c.eps;
            *p -= (m / denom) * c.step_size + 0.0;
        }
    }
}

/// The moment passes: m (first) or v (second) in place from g.
struct MomentPass<'a> {
    second: bool,
    c: &'a AdamConsts,
}

/// The parameter pass: p in place from the new m and v.
struct ParamPass<'a>(&'a AdamConsts);

fn f32_part<'a>(s: &'a CpuStorage, l: &Layout) -> Result<&'a [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&v[a..b]),
        _ => candle_core::bail!("adam_step: f32 contiguous tensors only"),
    }
}

fn f32_part_mut<'a>(s: &'a mut CpuStorage, l: &Layout) -> Result<&'a mut [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&mut v[a..b]),
        _ => candle_core::bail!("adam_step: f32 contiguous tensors only"),
    }
}

impl InplaceOp2 for MomentPass<'_> {
    fn name(&self) -> &'static str {
        "adam-moment"
    }
    fn cpu_fwd(&self, dst: &mut CpuStorage, l: &Layout, g: &CpuStorage, gl: &Layout) -> Result<()> {
        let (d, g) = (f32_part_mut(dst, l)?, f32_part(g, gl)?);
        match self.second {
            false => first_moment_f32(d, g, self.c),
            true => second_moment_f32(d, g, self.c),
        }
        Ok(())
    }
}

impl InplaceOp3 for ParamPass<'_> {
    fn name(&self) -> &'static str {
        "adam-param"
    }
    fn cpu_fwd(
        &self,
        dst: &mut CpuStorage,
        l: &Layout,
        m: &CpuStorage,
        ml: &Layout,
        v: &CpuStorage,
        vl: &Layout,
    ) -> Result<()> {
        let (m, v) = (f32_part(m, ml)?, f32_part(v, vl)?);
        param_f32(f32_part_mut(dst, l)?, m, v, self.0);
        Ok(())
    }
}

/// One step in place on p, m and v (the optimiser's own tensors: nothing else may share their
/// storage) from gradient `g`: three passes, no allocation. `false` when the four are not f32
/// contiguous CPU tensors of one shape (the caller then takes the plain path).
pub fn adam_step(p: &Tensor, g: &Tensor, m: &Tensor, v: &Tensor, c: &AdamConsts) -> Result<bool> {
    let all = [p, g, m, v];
    if all.iter().any(|t| {
        t.dtype() != DType::F32
            || !t.device().is_cpu()
            || t.shape() != p.shape()
            || !t.is_contiguous()
    }) {
        return Ok(false);
    }
    m.inplace_op2(g, &MomentPass { second: false, c })?;
    v.inplace_op2(g, &MomentPass { second: true, c })?;
    p.inplace_op3(m, v, &ParamPass(c))?;
    Ok(true)
}
