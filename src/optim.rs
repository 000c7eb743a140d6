//! Adam (Kingma & Ba 2015) as PyTorch's `torch.optim.Adam` with weight_decay = 0. candle's AdamW
//! keeps its moments private (candle PR #3819), so they could not be checkpointed; here the moments
//! and the step count are plain tensors that [`Adam::state`] exposes for saving.

use std::collections::HashMap;

use candle_core::{Tensor, Var, backprop::GradStore};

use crate::nets::kernels::{AdamConsts, adam_step};

pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Clip the global gradient norm to this value (None: no clipping).
    pub max_grad_norm: Option<f64>,
    params: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    t: u64,
}

impl Adam {
    pub fn new(params: Vec<(String, Var)>, lr: f64) -> candle_core::Result<Self> {
        let m = params
            .iter()
            .map(|(_, p)| p.zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        let v = params
            .iter()
            .map(|(_, p)| p.zeros_like())
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            max_grad_norm: None,
            params,
            m,
            v,
            t: 0,
        })
    }

    pub fn step(&mut self, grads: &GradStore) -> candle_core::Result<()> {
        self.t += 1;
        let scale = match self.max_grad_norm {
            Some(max) => {
                let mut sq = 0f64;
                for (_, p) in &self.params {
                    if let Some(g) = grads.get(p.as_tensor()) {
                        sq += g
                            .sqr()?
                            .sum_all()?
                            .to_dtype(candle_core::DType::F64)?
                            .to_scalar::<f64>()?;
                    }
                }
                let n = sq.sqrt();
                if n > max { max / (n + 1e-6) } else { 1.0 }
            }
            None => 1.0,
        };
        let bc1 = 1.0 - self.beta1.powi(self.t as i32);
        let bc2 = 1.0 - self.beta2.powi(self.t as i32);
        let step_size = self.lr / bc1;
        let fused = crate::nets::kernels::fused_enabled();
        for (i, (_, p)) in self.params.iter().enumerate() {
            let Some(g) = grads.get(p.as_tensor()) else {
                continue;
            };
            let h = Hyper {
                beta1: self.beta1,
                beta2: self.beta2,
                eps: self.eps,
                bc2,
                step_size,
                scale,
            };
            let fast = match fused {
                true => fused_step(p.as_tensor(), g, &self.m[i], &self.v[i], h)?,
                false => None,
            };
            let (p_new, m, v) = match fast {
                Some(out) => out,
                None => plain_step(p.as_tensor(), g, &self.m[i], &self.v[i], h)?,
            };
            p.set(&p_new)?;
            self.m[i] = m;
            self.v[i] = v;
        }
        Ok(())
    }

    /// Moments keyed `<param>.adam_m` / `<param>.adam_v`, plus the step count.
    pub fn state(&self) -> (HashMap<String, Tensor>, u64) {
        let mut map = HashMap::new();
        for (i, (name, _)) in self.params.iter().enumerate() {
            map.insert(format!("{name}.adam_m"), self.m[i].clone());
            map.insert(format!("{name}.adam_v"), self.v[i].clone());
        }
        (map, self.t)
    }

    pub fn load_state(
        &mut self,
        map: &HashMap<String, Tensor>,
        t: u64,
    ) -> std::result::Result<(), String> {
        for (i, (name, p)) in self.params.iter().enumerate() {
            for (key, slot) in [
                (format!("{name}.adam_m"), &mut self.m[i]),
                (format!("{name}.adam_v"), &mut self.v[i]),
            ] {
                let Some(x) = map.get(&key) else {
                    return Err(format!("optimiser state lacks {key}"));
                };
                if x.shape() != p.shape() {
                    return Err(format!(
                        "optimiser state {key} has shape {:?}, parameter has {:?}",
                        x.dims(),
                        p.dims()
                    ));
                }
                *slot = x.clone();
            }
        }
        self.t = t;
        Ok(())
    }
}

/// One step's constants.
#[derive(Clone, Copy)]
struct Hyper {
    beta1: f64,
    beta2: f64,
    eps: f64,
    bc2: f64,
    step_size: f64,
    scale: f64,
}

/// The step of [`Adam::step`] for one f32 parameter in one pass (`kernels::adam_step`); `None`
/// when the tensors are not f32 contiguous CPU tensors of one shape.
fn fused_step(
    p: &Tensor,
    g: &Tensor,
    m: &Tensor,
    v: &Tensor,
    h: Hyper,
) -> candle_core::Result<Option<(Tensor, Tensor, Tensor)>> {
    let f = |x: f64| x as f32;
    let c = AdamConsts {
        scale: (h.scale != 1.0).then(|| f(h.scale)),
        beta1: f(h.beta1),
        one_minus_beta1: f(1.0 - h.beta1),
        beta2: f(h.beta2),
        one_minus_beta2: f(1.0 - h.beta2),
        inv_sqrt_bc2: f(1.0 / h.bc2.sqrt()),
        eps: f(h.eps),
        step_size: f(h.step_size),
    };
    adam_step(p, g, m, v, &c)
}

/// The step with candle ops (the reference [`fused_step`] is checked against).
fn plain_step(
    p: &Tensor,
    g: &Tensor,
    m: &Tensor,
    v: &Tensor,
    h: Hyper,
) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
    let g = if h.scale != 1.0 {
        (g * h.scale)?
    } else {
        g.clone()
    };
    let m = ((m * h.beta1)? + (&g * (1.0 - h.beta1))?)?.detach();
    let v = ((v * h.beta2)? + (g.sqr()? * (1.0 - h.beta2))?)?.detach();
    // PyTorch: p -= lr/bc1 · m / (sqrt(v)/sqrt(bc2) + eps)
    let denom = ((v.sqrt()? / h.bc2.sqrt())? + h.eps)?;
    let upd = ((&m / denom)? * h.step_size)?;
    Ok((p.sub(&upd)?.detach(), m, v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The fused step gives the plain ops' bits, with and without gradient-norm scaling, over
    /// several steps (moments fed back).
    #[test]
    fn fused_step_is_bit_identical_to_plain_ops() {
        let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(7);
        let dev = candle_core::Device::Cpu;
        let mut t = |n: usize, s: f32| {
            let v: Vec<f32> = (0..n).map(|_| rng.random_range(-s..s)).collect();
            Tensor::from_vec(v, n, &dev).unwrap()
        };
        let n = 1000;
        let (mut p, mut m, mut v) = (t(n, 1.0), t(n, 0.01), t(n, 1e-4).abs().unwrap());
        for step in 1..=5u64 {
            let g = t(n, 2.0);
            let h = Hyper {
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-8,
                bc2: 1.0 - 0.999f64.powi(step as i32),
                step_size: 3e-4 / (1.0 - 0.9f64.powi(step as i32)),
                scale: if step % 2 == 0 { 0.37 } else { 1.0 },
            };
            let fused = fused_step(&p, &g, &m, &v, h)
                .unwrap()
                .expect("f32 contiguous");
            let plain = plain_step(&p, &g, &m, &v, h).unwrap();
            let bits = |x: &Tensor| -> Vec<u32> {
                x.to_vec1::<f32>()
                    .unwrap()
                    .iter()
                    .map(|f| f.to_bits())
                    .collect()
            };
            assert_eq!(bits(&fused.0), bits(&plain.0), "params, step {step}");
            assert_eq!(bits(&fused.1), bits(&plain.1), "first moment, step {step}");
            assert_eq!(bits(&fused.2), bits(&plain.2), "second moment, step {step}");
            (p, m, v) = fused;
        }
    }
}
