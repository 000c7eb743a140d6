//! How strongly an actor's deterministic action answers its observation. A SmODE network whose
//! eq. 16 penalty has closed its synapses acts the same whatever it observes (its stateless
//! fluctuation is exactly 0, and an evaluation gives the same digits with and without noise);
//! this measure tells such a policy from one that reads its input, for every kind of actor.
//!
//! Along a rollout the probe records what the actor read at each step: the observation and the
//! recurrent state it started from. Afterwards each recorded row is run twice, as it was and
//! with the observation moved by δ ~ N(0, PROBE_STD² I) from a seeded generator:
//!
//!   S = mean_t ‖a(o_t + δ_t, h_t) − a(o_t, h_t)‖₂ / ‖δ_t‖₂,
//!
//! with a the deterministic action in [-1, 1]^A (tanh of the mean for Gaussian heads), so S is a
//! secant estimate of the action's gain on the observation (docs/metrics.md). The rows run as
//! batches after the rollout, so the rollout itself, and everything it measures, is unchanged.

use candle_core::{D, Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, Normal};

use super::actor::{Actor, Head};
use super::kind::NetKind;

/// Standard deviation of each entry of the probe's observation offset δ: small against the
/// MuJoCo tasks' observation scales (joint angles and velocities of order 0.1 to 10).
pub const PROBE_STD: f64 = 1e-2;

/// Below this S, once updates have begun, the actor is taken to have stopped reading its
/// observation. f32 rounding of the action (about 1e-7 per entry) against ‖δ‖ (0.04 on
/// Walker2d's 17 entries) puts the floor of S near 3e-6, where a network whose output does not
/// depend on its input measures; a freshly initialised SmODE actor of the Walker2d defaults
/// measures 9.5e-5, a fresh MLP 1.4e-2 (docs/metrics.md).
pub const SHUTDOWN_SENSITIVITY: f64 = 1e-5;

/// Evaluations in a row below [`SHUTDOWN_SENSITIVITY`] before a run warns: a shut network
/// stays shut, while a network that only passes through a near-silence reads its input again
/// at the next evaluation.
pub const SHUTDOWN_EVALS: u32 = 2;

/// Rows per batched forward, so a long evaluation's probe stays within a few MB.
const CHUNK: usize = 2048;

/// The rows an actor read along a rollout, for [`SensitivityProbe::sensitivity`].
pub struct SensitivityProbe {
    obs_dim: usize,
    state_dim: usize,
    obs: Vec<f32>,
    states: Vec<f32>,
}

impl SensitivityProbe {
    pub fn new(obs_dim: usize, state_dim: usize) -> Self {
        SensitivityProbe {
            obs_dim,
            state_dim,
            obs: Vec::new(),
            states: Vec::new(),
        }
    }

    pub fn rows(&self) -> usize {
        self.obs.len() / self.obs_dim.max(1)
    }

    /// Record one step: the observation the actor reads and the state it starts from (None:
    /// zero).
    pub fn record(&mut self, obs: &[f64], state: Option<&Tensor>) -> candle_core::Result<()> {
        if obs.len() != self.obs_dim {
            candle_core::bail!(
                "sensitivity probe: observation of {} entries, expected {}",
                obs.len(),
                self.obs_dim
            );
        }
        self.obs.extend(obs.iter().map(|&v| v as f32));
        match state {
            Some(s) if self.state_dim > 0 => self.states.extend(s.flatten_all()?.to_vec1::<f32>()?),
            _ => self.states.extend(std::iter::repeat_n(0.0, self.state_dim)),
        }
        Ok(())
    }

    /// S over the recorded rows, with the offsets drawn from `seed` (NaN when nothing was
    /// recorded).
    pub fn sensitivity(&self, actor: &dyn Actor, seed: u64) -> candle_core::Result<f64> {
        let n = self.rows();
        if n == 0 {
            return Ok(f64::NAN);
        }
        let mut rng = ChaCha12Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, PROBE_STD).expect("PROBE_STD is a valid std");
        let (d, s) = (self.obs_dim, self.state_dim);
        let mut total = 0.0;
        for start in (0..n).step_by(CHUNK) {
            let m = CHUNK.min(n - start);
            let obs = &self.obs[start * d..(start + m) * d];
            let delta: Vec<f32> = (0..m * d).map(|_| normal.sample(&mut rng) as f32).collect();
            let moved: Vec<f32> = obs.iter().zip(&delta).map(|(o, e)| o + e).collect();
            let state = match s {
                0 => None,
                _ => Some(Tensor::from_slice(
                    &self.states[start * s..(start + m) * s],
                    (m, s),
                    &Device::Cpu,
                )?),
            };
            let a0 = deterministic_action(actor, obs, m, state.as_ref())?;
            let a1 = deterministic_action(actor, &moved, m, state.as_ref())?;
            let gain = (a1 - a0)?.sqr()?.sum(D::Minus1)?.sqrt()?;
            let size = Tensor::from_vec(delta, (m, d), &Device::Cpu)?
                .sqr()?
                .sum(D::Minus1)?
                .sqrt()?;
            total += (gain / size)?.sum_all()?.to_scalar::<f32>()? as f64;
        }
        Ok(total / n as f64)
    }
}

/// The deterministic action [m, A] of `m` rows of observations.
fn deterministic_action(
    actor: &dyn Actor,
    obs: &[f32],
    m: usize,
    state: Option<&Tensor>,
) -> candle_core::Result<Tensor> {
    let x = Tensor::from_slice(obs, (m, obs.len() / m), &Device::Cpu)?;
    let p = actor.forward(&x, state, false)?.params;
    match actor.head() {
        Head::Deterministic => Ok(p),
        Head::Gaussian => p.narrow(D::Minus1, 0, p.dim(D::Minus1)? / 2)?.tanh(),
    }
}

/// What a run's warning names as the setting to change when `net` stops reading its
/// observation.
pub fn shutdown_advice(net: NetKind) -> &'static str {
    match net {
        NetKind::Smode => {
            "the eq. 16 penalty can close SmODE's synapses: lower nets.smode.lambda1 and nets.smode.lambda2 (e.g. --set nets.smode.lambda1=1e-3 --set nets.smode.lambda2=1e-3)"
        }
        NetKind::LipsNet => {
            "the Lipschitz penalty can flatten the policy: lower nets.lipsnet.lambda"
        }
        NetKind::LipsNetPp => {
            "the smoothness penalties can flatten the policy: lower nets.lipsnet_pp.lambda_t and nets.lipsnet_pp.lambda_k"
        }
        NetKind::Mlp | NetKind::Ltc => {
            "lower the actor's learning rate (<algo>.actor_lr) or start from another seed"
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::{NetsConfig, build_actor};
    use candle_core::DType;
    use candle_nn::{VarBuilder, VarMap};

    fn mlp(head: Head) -> (VarMap, Box<dyn Actor>) {
        let vars = VarMap::new();
        let vb = VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu);
        let a = build_actor(NetKind::Mlp, &NetsConfig::default(), 3, 2, head, vb).unwrap();
        (vars, a)
    }

    #[test]
    fn a_reading_actor_has_a_positive_gain_and_a_blind_one_none() {
        let (vars, actor) = mlp(Head::Gaussian);
        let mut probe = SensitivityProbe::new(3, 0);
        for t in 0..50 {
            let x = t as f64 * 0.1;
            probe.record(&[x.sin(), x.cos(), 0.5 * x], None).unwrap();
        }
        let s = probe.sensitivity(&*actor, 7).unwrap();
        assert!(s > 10.0 * SHUTDOWN_SENSITIVITY, "fresh MLP: {s}");
        // The same seed gives the same offsets, so the same S.
        assert_eq!(s, probe.sensitivity(&*actor, 7).unwrap());
        // Zero the first layer's weights: the action no longer depends on the input.
        let mut zeroed = 0;
        for (name, var) in vars.data().lock().unwrap().iter() {
            if name == "trunk.0.weight" {
                var.set(&var.as_tensor().zeros_like().unwrap()).unwrap();
                zeroed += 1;
            }
        }
        assert_eq!(zeroed, 1);
        let blind = probe.sensitivity(&*actor, 7).unwrap();
        assert!(blind < SHUTDOWN_SENSITIVITY, "blind MLP: {blind}");
    }

    #[test]
    fn an_empty_probe_is_nan_and_a_wrong_row_is_refused() {
        let (_vars, actor) = mlp(Head::Deterministic);
        let mut probe = SensitivityProbe::new(3, 0);
        assert!(probe.sensitivity(&*actor, 1).unwrap().is_nan());
        assert!(probe.record(&[1.0, 2.0], None).is_err());
    }
}
