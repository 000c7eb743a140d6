//! Seeded parameter creation. candle's CPU generator cannot be seeded (candle issues #2651,
//! #3297), so `candle_nn::linear` & co. would give irreproducible weights. This `VarBuilder`
//! backend draws every initial value from the run's `ChaCha12Rng` instead, honouring the init hint
//! each layer passes, so models keep the candle-transformers shape `Config` + `new(vb)`.

use std::sync::Mutex;

use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::init::{FanInOut, NormalOrUniform};
use candle_nn::{Init, VarBuilder, VarMap};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, Normal, Uniform};

pub struct SeededBackend {
    map: VarMap,
    rng: Mutex<ChaCha12Rng>,
}

impl SeededBackend {
    fn sample(&self, shape: &Shape, init: Init) -> Vec<f64> {
        let n = shape.elem_count();
        let mut rng = self.rng.lock().expect("rng lock");
        let dims = shape.dims();
        let (fan_in, fan_out) = match dims.len() {
            0 => (1, 1),
            1 => (dims[0], dims[0]),
            _ => (
                dims[1..].iter().product(),
                dims[0] * dims[2..].iter().product::<usize>(),
            ),
        };
        match init {
            Init::Const(c) => vec![c; n],
            Init::Randn { mean, stdev } => {
                let d = Normal::new(mean, stdev).expect("valid normal");
                (0..n).map(|_| d.sample(&mut *rng)).collect()
            }
            Init::Uniform { lo, up } => {
                if lo == up {
                    return vec![lo; n];
                }
                let d = Uniform::new(lo, up).expect("lo < up");
                (0..n).map(|_| d.sample(&mut *rng)).collect()
            }
            Init::Kaiming {
                dist,
                fan,
                non_linearity,
            } => {
                let fan = match fan {
                    FanInOut::FanIn => fan_in,
                    FanInOut::FanOut => fan_out,
                } as f64;
                let std = non_linearity.gain() / fan.sqrt();
                match dist {
                    NormalOrUniform::Normal => {
                        let d = Normal::new(0.0, std).expect("valid normal");
                        (0..n).map(|_| d.sample(&mut *rng)).collect()
                    }
                    NormalOrUniform::Uniform => {
                        let b = 3f64.sqrt() * std;
                        let d = Uniform::new(-b, b).expect("b > 0");
                        (0..n).map(|_| d.sample(&mut *rng)).collect()
                    }
                }
            }
        }
    }
}

impl candle_nn::var_builder::SimpleBackend for SeededBackend {
    fn get(
        &self,
        s: Shape,
        name: &str,
        h: Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        let mut data = self.map.data().lock().expect("varmap lock");
        if let Some(v) = data.get(name) {
            if v.shape() != &s {
                candle_core::bail!(
                    "parameter {name} exists with shape {:?}, asked for {:?}",
                    v.shape(),
                    s
                );
            }
            return Ok(v.as_tensor().clone());
        }
        let values = self.sample(&s, h);
        let t = Tensor::from_vec(values, s, dev)?.to_dtype(dtype)?;
        let var = Var::from_tensor(&t)?;
        let out = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(out)
    }

    fn get_unchecked(
        &self,
        name: &str,
        _dtype: DType,
        _dev: &Device,
    ) -> candle_core::Result<Tensor> {
        let data = self.map.data().lock().expect("varmap lock");
        match data.get(name) {
            Some(v) => Ok(v.as_tensor().clone()),
            None => candle_core::bail!("parameter {name} does not exist"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.map
            .data()
            .lock()
            .expect("varmap lock")
            .contains_key(name)
    }
}

/// A `VarBuilder` whose new variables land in `map`, drawn from a generator seeded with `seed`.
pub fn seeded_var_builder(map: &VarMap, seed: u64, dtype: DType) -> VarBuilder<'static> {
    let backend = SeededBackend {
        map: map.clone(),
        rng: Mutex::new(ChaCha12Rng::seed_from_u64(seed)),
    };
    VarBuilder::from_backend(Box::new(backend), dtype, Device::Cpu)
}

/// Variables of `map` whose names start with `prefix`, sorted by name (deterministic order).
pub fn vars_with_prefix(map: &VarMap, prefix: &str) -> Vec<(String, Var)> {
    let data = map.data().lock().expect("varmap lock");
    let mut v: Vec<(String, Var)> = data
        .iter()
        .filter(|(k, _)| k.starts_with(prefix))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Seed purposes for [`sub_seed`], so each random stream is independent of the others.
pub const SEED_WEIGHTS: u64 = 1;
pub const SEED_ENV: u64 = 2;
pub const SEED_TRAIN_NOISE: u64 = 3;
pub const SEED_EXPLORE: u64 = 4;
pub const SEED_REPLAY: u64 = 5;
pub const SEED_EVAL_ENV: u64 = 6;
pub const SEED_EVAL_NOISE: u64 = 7;
/// Noise drawn inside updates (reparameterised actions, target smoothing, rollout noise).
pub const SEED_UPDATE_NOISE: u64 = 8;
/// The observation offsets of the evaluation's sensitivity probe.
pub const SEED_EVAL_PROBE: u64 = 9;

/// Derive independent seeds for separate purposes (weights, env, noise, buffer) from one run seed.
pub fn sub_seed(seed: u64, purpose: u64) -> u64 {
    // splitmix64 of (seed, purpose): distinct purposes give uncorrelated streams.
    let mut z = seed ^ purpose.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The exact position of a generator (seed, stream, word position) as JSON, so that a resumed
/// run draws the same numbers the uninterrupted run would have drawn.
pub fn rng_to_json(rng: &ChaCha12Rng) -> serde_json::Value {
    let seed: String = rng.get_seed().iter().map(|b| format!("{b:02x}")).collect();
    serde_json::json!({
        "seed": seed,
        "stream": rng.get_stream().to_string(),
        "word_pos": rng.get_word_pos().to_string(),
    })
}

/// Inverse of [`rng_to_json`]; `what` names the generator in the error.
pub fn rng_from_json(
    v: &serde_json::Value,
    what: &str,
) -> std::result::Result<ChaCha12Rng, String> {
    let bad = || format!("resume state: random generator {what} is malformed");
    let hex = v.get("seed").and_then(|s| s.as_str()).ok_or_else(bad)?;
    if hex.len() != 64 {
        return Err(bad());
    }
    let mut seed = [0u8; 32];
    for (i, b) in seed.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
    }
    let num = |k: &str| -> std::result::Result<u128, String> {
        v.get(k)
            .and_then(|s| s.as_str())
            .and_then(|s| s.parse::<u128>().ok())
            .ok_or_else(bad)
    };
    let stream = u64::try_from(num("stream")?).map_err(|_| bad())?;
    let pos = num("word_pos")?;
    let mut rng = ChaCha12Rng::from_seed(seed);
    rng.set_stream(stream);
    rng.set_word_pos(pos);
    Ok(rng)
}
