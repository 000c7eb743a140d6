//! How a policy answers one noisy observation: its open-loop impulse response to a perturbed
//! observation, measured along recorded episodes (docs/metrics.md, "Noise response").
//!
//! For step t of an episode, H_k = ∂a_{t+k}/∂o_t (act_dim × sensor entries), k = 0..K, is the
//! change of the action k steps later per unit change of the observation at t, with every later
//! observation held at its recorded value: the policy alone (its state, its filters), not the
//! closed loop. A memoryless policy has H_k = 0 for k ≥ 1; a first-order low-pass of retention r
//! behind a memoryless map G has H_k = (1 − r)·r^k·G.
//!
//! Under white observation noise of std σ on every sensor entry, to first order, the noise part
//! of the step-to-step action change a_t − a_{t−1} has mean square σ²·Σ_{k=0}^{K+1} ‖H_k − H_{k−1}‖²
//! (Frobenius norms, H_{−1} = H_{K+1} = 0), while a sustained change of the observation moves the
//! action by Σ_k H_k. The jitter factor sets the first against a memoryless policy with the same
//! sustained response, whose noise part is 2σ²‖Σ_k H_k‖²:
//!   F = E_t Σ_k ‖H_k − H_{k−1}‖² / E_t 2‖Σ_k H_k‖².
//! F = 1 for every memoryless policy and (1 − r)²/(1 + r) for the first-order filter (K → ∞):
//! F < 1 says the policy's memory removes noise relative to how strongly it follows a lasting
//! change of its input; a memory that the network offsets with a larger input gain does not.
//!
//! Derivatives are central differences of step [`RESPONSE_EPS`]; the 2 × sensor perturbed copies
//! of the policy run as one batch.

use candle_core::{DType, Device, Tensor};

use crate::envs::{Env, NoisyEnv};
use crate::lowpass::{DeployFilters, LowPass};
use crate::metrics::{Policy, head_action};
use crate::nets::Actor;
use crate::{Error, Result};

/// Central-difference step, in observation units.
pub const RESPONSE_EPS: f64 = 1e-2;
/// One response is measured every this many steps of an episode (from this step on).
pub const RESPONSE_STRIDE: usize = 5;

/// The noise response of a policy over the measured steps.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseResponse {
    /// K: the response is followed for lags 0..=K.
    pub lags: usize,
    /// How many steps t were measured (each with K recorded steps after it).
    pub samples: usize,
    /// E_t ‖H_k‖² for k = 0..=K.
    pub energy: Vec<f64>,
    /// √E_t ‖H_0‖²: the action's change at once per unit observation change.
    pub instant_gain: f64,
    /// √E_t ‖Σ_k H_k‖²: the change K steps after a lasting observation change.
    pub sustained_gain: f64,
    /// F (module docs): 1 memoryless, below 1 when the memory filters.
    pub jitter_factor: f64,
    /// √E_t Σ_k ‖H_k − H_{k−1}‖²: the RMS step-to-step action change per unit of noise std.
    pub jitter_per_noise: f64,
}

/// The response of `actor` behind deployment `filters`, over `episodes` (each the observation
/// sequence one episode recorded, as the policy read it), perturbing the first `sensor_dims`
/// entries of the observation at every [`RESPONSE_STRIDE`]-th step that has `lags` recorded
/// steps after it. Step 0 is left out: there the filters pass their first input through and a
/// recurrent state starts from zero, which is not how the policy runs afterwards.
///
/// `task_filter`: β of the task's own observation filter (`env_config.obs_filter`), whose
/// output the episodes recorded. The noise enters before it, so the perturbation is of the raw
/// observation: the policy reads it as (1 − β)·β^k·ε at lag k, as it would read it through a
/// deployment filter of the same β.
pub fn noise_response(
    actor: &dyn Actor,
    filters: &DeployFilters,
    task_filter: Option<f64>,
    episodes: &[Vec<Vec<f64>>],
    sensor_dims: usize,
    lags: usize,
) -> Result<NoiseResponse> {
    let mut acc = Accumulator::new(lags);
    for obs in episodes {
        // What is not perturbed is the clean tail, which the observation filter leaves alone.
        let clean_tail = obs
            .first()
            .map_or(0, |o| o.len().saturating_sub(sensor_dims));
        let mut policy = Policy::with_filters(actor, filters, clean_tail);
        policy.reset();
        for t in 0..obs.len() {
            if t > 0 && t.is_multiple_of(RESPONSE_STRIDE) && t + lags < obs.len() && sensor_dims > 0
            {
                let h = impulse_response(&policy, &obs[t..=t + lags], sensor_dims, task_filter)?;
                acc.add(&h);
            }
            policy.act(&obs[t])?;
        }
    }
    Ok(acc.finish())
}

/// H_0..H_K (each flattened, act_dim × sensor_dims) for a policy about to read `obs[0]`, with
/// `obs[1..]` read after it; `task_filter` as in [`noise_response`].
fn impulse_response(
    policy: &Policy,
    obs: &[Vec<f64>],
    sensor_dims: usize,
    task_filter: Option<f64>,
) -> Result<Vec<Vec<f64>>> {
    let n = 2 * sensor_dims;
    let mut copies = Copies::of(policy, n, obs[0].len())?;
    let mut out = Vec::with_capacity(obs.len());
    for (k, o) in obs.iter().enumerate() {
        // How much of a raw perturbation at lag 0 the policy reads at lag k.
        let share = match task_filter {
            Some(b) => (1.0 - b) * b.powi(k as i32),
            None if k == 0 => 1.0,
            None => 0.0,
        };
        let inputs: Vec<Vec<f64>> = (0..n).map(|c| perturbed_by(o, c, share)).collect();
        let actions = copies.act(&inputs)?;
        out.push(difference(&actions, sensor_dims));
    }
    Ok(out)
}

/// Copy `c`'s perturbation of entry c / 2: copy 2j reads o_j + ε, copy 2j + 1 reads o_j − ε,
/// each scaled by `share`.
fn nudge(c: usize, share: f64) -> f64 {
    share
        * if c.is_multiple_of(2) {
            RESPONSE_EPS
        } else {
            -RESPONSE_EPS
        }
}

/// Copy `c` of an observation with `share` of its perturbation ([`nudge`]).
fn perturbed_by(o: &[f64], c: usize, share: f64) -> Vec<f64> {
    let mut x = o.to_vec();
    x[c / 2] += nudge(c, share);
    x
}

/// The central difference (a(o_j + ε) − a(o_j − ε)) / 2ε of the copies' actions, flattened as
/// H[i · sensor_dims + j] for action entry i and observation entry j.
fn difference(actions: &[Vec<f64>], sensor_dims: usize) -> Vec<f64> {
    let act_dim = actions[0].len();
    let mut h = vec![0.0; act_dim * sensor_dims];
    for j in 0..sensor_dims {
        for i in 0..act_dim {
            h[i * sensor_dims + j] =
                (actions[2 * j][i] - actions[2 * j + 1][i]) / (2.0 * RESPONSE_EPS);
        }
    }
    h
}

/// `n` copies of a policy rolled side by side as one batch, each from the policy's state and
/// filter memories at the moment of copying.
struct Copies<'a> {
    actor: &'a dyn Actor,
    /// The policy's, so the copies filter what it filters.
    sensor_len: usize,
    obs_filters: Vec<Option<LowPass>>,
    act_filters: Vec<Option<LowPass>>,
    state: Option<Tensor>,
}

impl<'a> Copies<'a> {
    /// `obs_len`: the length of the observations the copies will read.
    fn of(policy: &Policy<'a>, n: usize, obs_len: usize) -> Result<Self> {
        let (obs_filter, act_filter) = policy.filters();
        let state = match policy.state() {
            Some(s) => Some(s.broadcast_as((n, s.dim(1)?))?.contiguous()?),
            None => None,
        };
        Ok(Copies {
            actor: policy.actor,
            sensor_len: policy.sensor_len(obs_len),
            obs_filters: vec![obs_filter.cloned(); n],
            act_filters: vec![act_filter.cloned(); n],
            state,
        })
    }

    /// One step of every copy, copy `c` reading `inputs[c]`: the deterministic actions after the
    /// filters, as [`Policy::act`] gives them.
    fn act(&mut self, inputs: &[Vec<f64>]) -> Result<Vec<Vec<f64>>> {
        let dim = inputs[0].len();
        let mut x = Vec::with_capacity(inputs.len() * dim);
        for (o, f) in inputs.iter().zip(self.obs_filters.iter_mut()) {
            let o = match f {
                Some(f) => f.apply_head(o, self.sensor_len),
                None => o.clone(),
            };
            x.extend(o.iter().map(|&v| v as f32));
        }
        let x = Tensor::from_vec(x, (inputs.len(), dim), &Device::Cpu)?;
        let step = self.actor.forward(&x, self.state.as_ref(), false)?;
        self.state = step.state.map(|s| s.detach());
        let params = step.params.to_dtype(DType::F64)?.to_vec2::<f64>()?;
        let head = self.actor.head();
        Ok(params
            .iter()
            .zip(self.act_filters.iter_mut())
            .map(|(p, f)| {
                let a = head_action(head, p);
                match f {
                    Some(f) => f.apply(&a),
                    None => a,
                }
            })
            .collect())
    }
}

/// The closed-loop counterpart of [`noise_response`]: G_k = ∂a_{t+k}/∂o_t with the task in the
/// loop. Each perturbed copy of the policy drives its own copy of the task, restored to the
/// nominal run's state at t and drawing the same later noise, so the later observations are
/// what the perturbed actions make of the plant (the open-loop response holds them at their
/// recorded values). The actions are those the task applies, as the fluctuation measures them.
///
/// Under white noise, σ·[`NoiseResponse::jitter_per_noise`] of this response is the first-order
/// prediction of the measured fluctuation, the plant's feedback included; where the policy and
/// the plant settle into a limit cycle, a perturbation shifts its phase and G_k does not decay.
///
/// Driven by [`crate::fluctuation::trace`], which calls [`ClosedLoopMeter::measure`] before
/// every step of the traced episodes.
pub struct ClosedLoopMeter {
    envs: Vec<NoisyEnv>,
    sensor_dims: usize,
    acc: Accumulator,
    /// Measured steps left out because a perturbed copy's episode ended within K steps.
    skipped: usize,
}

impl ClosedLoopMeter {
    /// `envs`: 2 × `sensor_dims` copies of the traced task, with its noise and observation
    /// filter (their state and noise stream are overwritten at every measured step).
    pub fn new(envs: Vec<NoisyEnv>, sensor_dims: usize, lags: usize) -> Result<Self> {
        if envs.len() != 2 * sensor_dims {
            return Err(Error::config(format!(
                "closed-loop response: {} task copies for {sensor_dims} sensor entries, expected {}",
                envs.len(),
                2 * sensor_dims
            )));
        }
        Ok(ClosedLoopMeter {
            envs,
            sensor_dims,
            acc: Accumulator::new(lags),
            skipped: 0,
        })
    }

    /// At step `t` of an episode, `policy` about to act on `obs`, the noisy observation `env`
    /// returned: measure G_0..G_K there if t is a measured step ([`RESPONSE_STRIDE`], step 0 left
    /// out as in [`noise_response`]).
    pub fn measure(
        &mut self,
        policy: &Policy,
        env: &NoisyEnv,
        obs: &[f64],
        t: usize,
    ) -> Result<()> {
        if t == 0 || !t.is_multiple_of(RESPONSE_STRIDE) || self.sensor_dims == 0 {
            return Ok(());
        }
        let snap = env.snapshot();
        // With the task's own observation filter the noise enters before it: a raw
        // perturbation ε moves the filter's output, and so its memory, by (1 − β)·ε, which
        // the copy's filter then carries on (its memory ends the snapshot).
        let share = env.obs_filter_beta().map_or(1.0, |b| 1.0 - b);
        for (c, e) in self.envs.iter_mut().enumerate() {
            match env.obs_filter_beta() {
                Some(_) => {
                    let mut s = snap.clone();
                    let memory = s.len() - self.sensor_dims;
                    s[memory + c / 2] += nudge(c, share);
                    e.restore(&s)?;
                }
                None => e.restore(&snap)?,
            }
            e.set_noise_rng(env.noise_rng().clone());
        }
        let n = self.envs.len();
        let mut copies = Copies::of(policy, n, obs.len())?;
        let mut inputs: Vec<Vec<f64>> = (0..n).map(|c| perturbed_by(obs, c, share)).collect();
        let lags = self.acc.lags;
        let mut g = Vec::with_capacity(lags + 1);
        for k in 0..=lags {
            let actions = copies.act(&inputs)?;
            let mut applied = Vec::with_capacity(n);
            for ((e, a), input) in self.envs.iter_mut().zip(actions).zip(inputs.iter_mut()) {
                let st = e.step(&a)?;
                applied.push(e.last_applied_action().unwrap_or(a));
                if k < lags && (st.terminated || st.truncated) {
                    self.skipped += 1;
                    return Ok(());
                }
                *input = st.obs;
            }
            g.push(difference(&applied, self.sensor_dims));
        }
        self.acc.add(&g);
        Ok(())
    }

    /// Measured steps left out because a perturbed copy's episode ended within K steps.
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    pub fn finish(self) -> NoiseResponse {
        self.acc.finish()
    }
}

/// Sums over measured steps of ‖H_k‖², Σ_k ‖H_k − H_{k−1}‖² and ‖Σ_k H_k‖².
struct Accumulator {
    lags: usize,
    samples: usize,
    energy: Vec<f64>,
    jitter: f64,
    sustained: f64,
}

impl Accumulator {
    fn new(lags: usize) -> Self {
        Accumulator {
            lags,
            samples: 0,
            energy: vec![0.0; lags + 1],
            jitter: 0.0,
            sustained: 0.0,
        }
    }

    fn add(&mut self, h: &[Vec<f64>]) {
        let sq = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x * x).sum::<f64>();
        let zero = vec![0.0; h[0].len()];
        let mut total = zero.clone();
        for (k, hk) in h.iter().enumerate() {
            self.energy[k] += sq(&mut hk.iter().copied());
            let prev = if k == 0 { &zero } else { &h[k - 1] };
            self.jitter += sq(&mut hk.iter().zip(prev).map(|(a, b)| a - b));
            total.iter_mut().zip(hk).for_each(|(s, x)| *s += x);
        }
        // The response ends after lag K: its last drop back to zero.
        self.jitter += sq(&mut h[h.len() - 1].iter().copied());
        self.sustained += sq(&mut total.into_iter());
        self.samples += 1;
    }

    fn finish(self) -> NoiseResponse {
        let n = self.samples as f64;
        let (energy, jitter, sustained) = if self.samples == 0 {
            (vec![f64::NAN; self.lags + 1], f64::NAN, f64::NAN)
        } else {
            (
                self.energy.iter().map(|e| e / n).collect(),
                self.jitter / n,
                self.sustained / n,
            )
        };
        NoiseResponse {
            lags: self.lags,
            samples: self.samples,
            instant_gain: energy[0].sqrt(),
            sustained_gain: sustained.sqrt(),
            jitter_factor: jitter / (2.0 * sustained),
            jitter_per_noise: jitter.sqrt(),
            energy,
        }
    }
}

impl NoiseResponse {
    /// `noise-response.csv`: one row per lag, E‖H_k‖² and its share of the total.
    pub fn lags_csv(&self) -> String {
        let total: f64 = self.energy.iter().sum();
        let mut s = String::from("lag,energy,share\n");
        for (k, e) in self.energy.iter().enumerate() {
            s.push_str(&format!("{k},{e},{}\n", e / total));
        }
        s
    }

    /// `noise-response-summary.csv`: one row of the summary measures.
    pub fn summary_csv(&self) -> String {
        format!(
            "lags,samples,stride,eps,instant_gain,sustained_gain,jitter_factor,jitter_per_noise,lagged_share\n\
             {},{},{RESPONSE_STRIDE},{RESPONSE_EPS},{},{},{},{},{}\n",
            self.lags,
            self.samples,
            self.instant_gain,
            self.sustained_gain,
            self.jitter_factor,
            self.jitter_per_noise,
            self.lagged_share()
        )
    }

    /// Share of the response energy after lag 0: 0 for a memoryless policy.
    pub fn lagged_share(&self) -> f64 {
        let total: f64 = self.energy.iter().sum();
        (total - self.energy[0]) / total
    }

    /// "gain 0.41 now / 0.52 sustained, jitter factor 0.63" for summaries.
    pub fn describe(&self) -> String {
        format!(
            "gain {:.3} at once / {:.3} sustained, {:.0}% of the response after the step, jitter factor {:.3} (1 = memoryless), {} steps",
            self.instant_gain,
            self.sustained_gain,
            100.0 * self.lagged_share(),
            self.jitter_factor,
            self.samples
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::Head;
    use crate::nets::mlp::{MlpActor, MlpConfig};
    use crate::params::seeded_var_builder;
    use candle_nn::VarMap;

    fn mlp(obs: usize, act: usize) -> (VarMap, MlpActor) {
        let vars = VarMap::new();
        let vb = seeded_var_builder(&vars, 5, DType::F32);
        let cfg = MlpConfig {
            hidden: vec![8, 8],
            ..MlpConfig::default()
        };
        let net = MlpActor::new(&cfg, obs, act, Head::Deterministic, vb).unwrap();
        (vars, net)
    }

    fn episodes(obs: usize) -> Vec<Vec<Vec<f64>>> {
        (0..2)
            .map(|e| {
                (0..23)
                    .map(|t| {
                        (0..obs)
                            .map(|i| ((t * 7 + i * 3 + e * 5) as f64 * 0.37).sin())
                            .collect()
                    })
                    .collect()
            })
            .collect()
    }

    /// A memoryless policy answers only at lag 0, so its jitter factor is 1 exactly.
    #[test]
    fn memoryless_policy_has_no_lagged_response() {
        let (_v, net) = mlp(4, 2);
        let r = noise_response(&net, &DeployFilters::default(), None, &episodes(4), 4, 6).unwrap();
        // Steps 5, 10 and 15 of each 23-step episode have 6 steps after them.
        assert_eq!(r.samples, 6);
        assert!(
            r.energy[0] > 1e-4,
            "the MLP answers its input: {:?}",
            r.energy
        );
        assert!(r.energy[1..].iter().all(|&e| e == 0.0), "{:?}", r.energy);
        assert!((r.jitter_factor - 1.0).abs() < 1e-12, "{}", r.jitter_factor);
        assert!((r.instant_gain - r.sustained_gain).abs() < 1e-12);
        assert_eq!(r.lagged_share(), 0.0);
    }

    /// Behind an action filter of β, H_k = (1 − β)β^k H_0' (H_0' the MLP's own): the energy falls
    /// by β² per lag and the jitter factor is the truncated first-order filter's, in closed form.
    #[test]
    fn action_filter_response_is_the_first_order_filter_in_closed_form() {
        let beta = 0.6;
        let lags = 8;
        let (_v, net) = mlp(3, 2);
        let filters = DeployFilters {
            action: Some(beta),
            obs: None,
        };
        let r = noise_response(&net, &filters, None, &episodes(3), 3, lags).unwrap();
        let bare =
            noise_response(&net, &DeployFilters::default(), None, &episodes(3), 3, lags).unwrap();
        for k in 1..=lags {
            let ratio = r.energy[k] / r.energy[k - 1];
            assert!((ratio - beta * beta).abs() < 1e-9, "lag {k}: {ratio}");
        }
        // Lag 0: the filter passes (1 − β) of the new action.
        let lag0 = r.energy[0] / bare.energy[0];
        assert!((lag0 - (1.0 - beta) * (1.0 - beta)).abs() < 1e-9, "{lag0}");
        // h_k = (1 − β)β^k: F = Σ_{k=0}^{K+1} (h_k − h_{k−1})² / (2 (Σ_k h_k)²).
        let h: Vec<f64> = (0..=lags)
            .map(|k| (1.0 - beta) * beta.powi(k as i32))
            .collect();
        let mut num = h[0] * h[0] + h[lags] * h[lags];
        for k in 1..=lags {
            num += (h[k] - h[k - 1]).powi(2);
        }
        let sum: f64 = h.iter().sum();
        let want = num / (2.0 * sum * sum);
        assert!(
            (r.jitter_factor - want).abs() < 1e-9,
            "{} vs {want}",
            r.jitter_factor
        );
        // Untruncated, the factor tends to (1 − β)²/(1 + β).
        assert!((want - (1.0 - beta).powi(2) / (1.0 + beta)).abs() < 0.02);
    }

    /// Steps without K recorded steps after them are not measured; with none, the measures are NaN.
    #[test]
    fn episodes_shorter_than_the_lags_give_no_samples() {
        let (_v, net) = mlp(3, 1);
        let r = noise_response(&net, &DeployFilters::default(), None, &episodes(3), 3, 40).unwrap();
        assert_eq!(r.samples, 0);
        assert!(r.jitter_factor.is_nan());
    }
}
