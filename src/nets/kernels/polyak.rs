//! `polyak`: the soft target update θ' ← (1 − τ)·θ' + τ·θ in place on θ', one vectorised pass
//! and no temporary, where the candle ops (two scalings and a sum, then `Var::set`) make three
//! tensors and four passes.
//!
//! Per element in f32, as those ops compute it (a tensor times a scalar is `x·a + 0`, kept
//! because it turns −0 into +0), so both give the same bits:
//!   θ' ← (θ'·(1 − τ) + 0) + (θ·τ + 0)

use candle_core::{CpuStorage, DType, InplaceOp2, Layout, Result, Tensor};

use super::shared::multiversion;

multiversion! {
    fn polyak_f32(dst: &mut [f32], src: &[f32], keep: f32, tau: f32) {
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = (*d * keep + 0.0) + (s * tau + 0.0);
        }
    }
}

struct Polyak {
    keep: f32,
    tau: f32,
}

impl InplaceOp2 for Polyak {
    fn name(&self) -> &'static str {
        "polyak"
    }
    fn cpu_fwd(&self, d: &mut CpuStorage, dl: &Layout, s: &CpuStorage, sl: &Layout) -> Result<()> {
        match (d, s, dl.contiguous_offsets(), sl.contiguous_offsets()) {
            (CpuStorage::F32(d), CpuStorage::F32(s), Some((a, b)), Some((c, e))) => {
                polyak_f32(&mut d[a..b], &s[c..e], self.keep, self.tau);
                Ok(())
            }
            _ => candle_core::bail!("polyak: f32 contiguous tensors only"),
        }
    }
}

/// target ← (1 − τ)·target + τ·source in place; `false` (nothing done) unless both are f32
/// contiguous CPU tensors of one shape (the caller then takes the candle ops).
pub fn polyak(target: &Tensor, source: &Tensor, tau: f64) -> Result<bool> {
    let fits = |t: &Tensor| t.dtype() == DType::F32 && t.device().is_cpu() && t.is_contiguous();
    if !fits(target) || !fits(source) || target.shape() != source.shape() {
        return Ok(false);
    }
    let op = Polyak {
        keep: (1.0 - tau) as f32,
        tau: tau as f32,
    };
    target.inplace_op2(source, &op)?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Same bits as the candle ops, signed zeros included, over several steps.
    #[test]
    fn polyak_is_bit_identical_to_candle_ops() {
        let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(3);
        let dev = candle_core::Device::Cpu;
        let mut draw = |n: usize| {
            let mut v: Vec<f32> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
            v[0] = -0.0;
            v[1] = 0.0;
            Tensor::from_vec(v, (n / 10, 10), &dev).unwrap()
        };
        let target = draw(1000);
        let mut plain = target.copy().unwrap();
        let bits = |t: &Tensor| -> Vec<u32> {
            let v = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            v.iter().map(|f| f.to_bits()).collect()
        };
        for tau in [0.005, 0.3, 0.005] {
            let source = draw(1000);
            plain = ((&plain * (1.0 - tau)).unwrap() + (&source * tau).unwrap()).unwrap();
            assert!(polyak(&target, &source, tau).unwrap());
            assert_eq!(bits(&target), bits(&plain), "tau {tau}");
        }
        let f64s = target.to_dtype(DType::F64).unwrap();
        assert!(!polyak(&f64s, &f64s.copy().unwrap(), 0.5).unwrap());
    }
}
