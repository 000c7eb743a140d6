//! Training algorithms and the loops they share (collect → update → evaluate → checkpoint).
//!
//! * [`infadp`]: model-based (LQR, vehicle), [`dsac`] (DSAC-T), [`sac`], [`td3`]: model-free.
//! * [`trainer`]: the one loop that trains them all (collect, update, evaluate, checkpoint,
//!   resume), over the environments of [`collect`]; [`offpolicy`]: the building blocks the
//!   algorithms share and the [`offpolicy::OffPolicyAgent`] interface the loop drives.

pub mod collect;
pub mod dsac;
pub mod infadp;
pub mod offpolicy;
pub mod replay;
pub mod sac;
pub mod td3;
pub mod trainer;

use candle_nn::VarMap;

use crate::{Error, Result};

pub const ALGO_NAMES: &[&str] = &["infadp", "dsac", "sac", "td3"];

pub fn canonical_algo(name: &str) -> Result<&'static str> {
    let lower = name.to_ascii_lowercase();
    // DSAC-T is what `dsac` trains (DSAC with three refinements); accept its spelled-out names.
    let lower = match lower.as_str() {
        "dsac-t" | "dsact" | "dsac_t" => "dsac".to_string(),
        _ => lower,
    };
    ALGO_NAMES
        .iter()
        .copied()
        .find(|n| *n == lower)
        .ok_or_else(|| Error::UnknownName {
            kind: "algo",
            name: name.to_string(),
            valid: ALGO_NAMES.join(", "),
        })
}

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
        let new = if tau == 1.0 {
            v.as_tensor().copy()?
        } else {
            ((t.as_tensor() * (1.0 - tau))? + (v.as_tensor() * tau)?)?
        };
        t.set(&new)?;
    }
    Ok(())
}
