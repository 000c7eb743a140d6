//! Adam (Kingma & Ba 2015) as PyTorch's `torch.optim.Adam` with weight_decay = 0. candle's AdamW
//! keeps its moments private (candle PR #3819), so they could not be checkpointed; here the moments
//! and the step count are plain tensors that [`Adam::state`] exposes for saving.

use std::collections::HashMap;

use candle_core::{Tensor, Var, backprop::GradStore};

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
        for (i, (_, p)) in self.params.iter().enumerate() {
            let Some(g) = grads.get(p.as_tensor()) else {
                continue;
            };
            let g = if scale != 1.0 {
                (g * scale)?
            } else {
                g.clone()
            };
            let m = ((&self.m[i] * self.beta1)? + (&g * (1.0 - self.beta1))?)?.detach();
            let v = ((&self.v[i] * self.beta2)? + (g.sqr()? * (1.0 - self.beta2))?)?.detach();
            // PyTorch: p -= lr/bc1 · m / (sqrt(v)/sqrt(bc2) + eps)
            let denom = ((v.sqrt()? / bc2.sqrt())? + self.eps)?;
            let upd = ((&m / denom)? * step_size)?;
            p.set(&p.as_tensor().sub(&upd)?)?;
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
