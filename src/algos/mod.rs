//! Training algorithms and the loops they share (collect → update → evaluate → checkpoint).
//!
//! * [`infadp`]: model-based (LQR, vehicle), [`dsac`] (DSAC-T), [`sac`], [`td3`]: model-free.
//! * [`offpolicy`]: the building blocks the algorithms share and the
//!   [`offpolicy::OffPolicyAgent`] interface that [`crate::trainer`]'s loop drives, over the
//!   environments of [`collect`] and the buffer of [`replay`].

pub mod collect;
pub mod dsac;
pub mod infadp;
pub mod kind;
pub mod offpolicy;
pub mod replay;
pub mod sac;
pub mod saved;
pub mod td3;

pub use kind::AlgoKind;

use candle_nn::VarMap;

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
