//! Training algorithms and the loop they share (collect → update → evaluate → checkpoint).

pub mod infadp;
pub mod replay;
pub mod trainer;

use crate::{Error, Result};

pub const ALGO_NAMES: &[&str] = &["infadp"];

pub fn canonical_algo(name: &str) -> Result<&'static str> {
    let lower = name.to_ascii_lowercase();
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
