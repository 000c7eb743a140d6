//! The non-tensor part of a resume state, typed: what an agent, the environments or the buffer
//! keep exactly in the JSON of `last.safetensors` (counters, f64 statistics, the position of
//! every random generator). Each part is a `#[serde(deny_unknown_fields)]` struct whose fields
//! are all required, so a checkpoint missing one (edited, or from another smode) fails with one
//! line naming it instead of continuing from a zero.

use rand_chacha::ChaCha12Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::params::{rng_from_json, rng_to_json};
use crate::{Error, Result};

/// The exact position of a generator, in [`rng_to_json`]'s form (seed as hex, stream and word
/// position as decimal strings: JSON numbers would lose u128 precision).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RngState {
    seed: String,
    stream: String,
    word_pos: String,
}

impl RngState {
    pub fn of(rng: &ChaCha12Rng) -> Self {
        serde_json::from_value(rng_to_json(rng)).expect("rng_to_json writes an RngState")
    }

    /// The generator at this position; `what` names it in the error.
    pub fn rng(&self, what: &str) -> Result<ChaCha12Rng> {
        let v = serde_json::to_value(self).expect("an RngState serialises");
        rng_from_json(&v, what).map_err(Error::config)
    }
}

/// The typed state `what` (`agent`, `envs`, ...) from its JSON `v`; a missing, unknown or
/// malformed field fails naming its path.
pub fn parse<T: DeserializeOwned>(v: &Value, what: &str) -> Result<T> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let at = match e.path().to_string() {
            p if p == "." => what.to_string(),
            p if p.starts_with('[') => format!("{what}{p}"),
            p => format!("{what}.{p}"),
        };
        Error::config(format!("resume state: {at}: {}", e.inner()))
    })
}

/// JSON of a typed state (plain data: it always serialises).
pub fn to_json<T: Serialize>(state: &T) -> Value {
    serde_json::to_value(state).expect("resume state serialises")
}

/// JSON has no NaN or infinity: those are saved as null (None).
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        #[allow(dead_code)]
        slots: Vec<Inner>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        #[allow(dead_code)]
        ep_ret: f64,
    }

    #[test]
    fn errors_name_the_field_by_its_path() {
        let e = parse::<Outer>(&serde_json::json!({"slots": [{}]}), "envs").unwrap_err();
        assert_eq!(
            e.to_string(),
            "resume state: envs.slots[0]: missing field `ep_ret`"
        );
        let e = parse::<Outer>(&serde_json::json!({}), "envs").unwrap_err();
        assert_eq!(e.to_string(), "resume state: envs: missing field `slots`");
    }

    #[test]
    fn a_generator_continues_where_it_was_saved() {
        let mut a = ChaCha12Rng::seed_from_u64(9);
        let _: u64 = a.random();
        let saved: RngState = serde_json::from_value(to_json(&RngState::of(&a))).unwrap();
        let mut b = saved.rng("test").unwrap();
        assert_eq!(a.random::<u64>(), b.random::<u64>());
    }
}
