//! An agent's variables by name: target-network copies, and the named tensors a checkpoint
//! holds for them (every variable, each Adam's moments and step count under its prefix).
//!
//! Names are the checkpoint format: `actor.*`, `critic.*`, `*_target.*`, `log_alpha` for the
//! variables; `opt.actor.`, `opt.critic.`, `opt.alpha.` (and one prefix per extra actor group)
//! for the optimisers.

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;

use crate::nets::kernels;
use crate::optim::Adam;
use crate::{Error, Result};

/// target ← source for every `src*` variable.
pub fn hard_copy(vars: &VarMap, src: &str, dst: &str) -> candle_core::Result<()> {
    soft_update(vars, src, dst, 1.0)
}

/// θ' ← (1 − τ) θ' + τ θ over matching names.
pub fn soft_update(vars: &VarMap, src: &str, dst: &str, tau: f64) -> candle_core::Result<()> {
    let data = vars.data().lock().expect("varmap lock");
    for (name, v) in data.iter().filter(|(k, _)| k.starts_with(src)) {
        let tname = format!("{dst}{}", &name[src.len()..]);
        let Some(t) = data.get(&tname) else {
            candle_core::bail!("no target variable {tname}")
        };
        if tau == 1.0 {
            t.set(&v.as_tensor().copy()?)?;
        } else if !(kernels::fused_enabled() && kernels::polyak(t.as_tensor(), v.as_tensor(), tau)?)
        {
            t.set(&((t.as_tensor() * (1.0 - tau))? + (v.as_tensor() * tau)?)?)?;
        }
    }
    Ok(())
}

/// Every variable of `vars` by name.
pub fn var_tensors(vars: &VarMap) -> HashMap<String, Tensor> {
    vars.data()
        .lock()
        .expect("varmap lock")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
        .collect()
}

/// Copy every variable of `vars` from `saved` (same names and shapes).
pub fn restore_vars(vars: &VarMap, saved: &HashMap<String, Tensor>) -> Result<()> {
    let data = vars.data().lock().expect("varmap lock");
    for (name, var) in data.iter() {
        let t = saved.get(name).ok_or_else(|| {
            Error::config(format!(
                "resume state lacks tensor {name}; the checkpoint was made by another network"
            ))
        })?;
        if t.dims() != var.dims() {
            return Err(Error::config(format!(
                "resume state: tensor {name} has shape {:?} in the checkpoint but {:?} in the network: the run's config.yaml describes another network than the one trained; restore the config.yaml it was made with, or retrain",
                t.dims(),
                var.dims()
            )));
        }
        var.set(&t.to_dtype(var.dtype())?)?;
    }
    Ok(())
}

/// Adam moments under `<prefix><param>.adam_m|v` and the step count under `<prefix>step`.
pub fn save_adam(
    prefix: &str,
    opt: &Adam,
    out: &mut HashMap<String, Tensor>,
) -> candle_core::Result<()> {
    let (m, t) = opt.state();
    for (k, v) in m {
        out.insert(format!("{prefix}{k}"), v);
    }
    out.insert(
        format!("{prefix}step"),
        Tensor::new(&[t as f32], &Device::Cpu)?,
    );
    Ok(())
}

/// Inverse of [`save_adam`].
pub fn restore_adam(prefix: &str, opt: &mut Adam, saved: &HashMap<String, Tensor>) -> Result<()> {
    let moments: HashMap<String, Tensor> = saved
        .iter()
        .filter_map(|(k, v)| k.strip_prefix(prefix).map(|k| (k.to_string(), v.clone())))
        .collect();
    let step = saved
        .get(&format!("{prefix}step"))
        .ok_or_else(|| Error::config(format!("resume state lacks {prefix}step")))?;
    // Stored as f32: exact for step counts below 2^24 (16.7 million updates).
    let t = scalar(&step.flatten_all()?.get(0)?)?.round() as u64;
    opt.load_state(&moments, t)
        .map_err(|e| Error::config(format!("resume state: {e}")))
}

/// A one-element tensor as f64.
pub fn scalar(t: &Tensor) -> candle_core::Result<f64> {
    t.to_dtype(DType::F64)?.to_scalar::<f64>()
}

/// A counter as a one-element f32 tensor (for reading a checkpoint; resuming uses the exact
/// JSON copy).
pub fn counter_tensor(n: u64) -> candle_core::Result<Tensor> {
    Tensor::new(&[n as f32], &Device::Cpu)
}
