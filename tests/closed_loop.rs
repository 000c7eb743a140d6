//! The closed-loop noise response (`smode fluctuation --response-lags K --closed-loop`) on a
//! hand-built plant whose answer is known: the chain rule through the plant, and the open-loop
//! response where the plant ignores the action.

use candle_core::DType;
use candle_nn::VarMap;
use rand_chacha::ChaCha12Rng;
use smode::envs::{Env, NoiseKind, NoiseSpec, NoisyEnv, Step};
use smode::fluctuation::trace;
use smode::lowpass::DeployFilters;
use smode::metrics::Policy;
use smode::nets::mlp::{MlpActor, MlpConfig};
use smode::nets::smode::{Smode, SmodeConfig};
use smode::nets::{Actor, Head};
use smode::params::seeded_var_builder;
use smode::response::{ClosedLoopMeter, RESPONSE_EPS, noise_response};

const STEPS: usize = 40;

/// One observed scalar x with x_{t+1} = coupling · a_t + 0.4 sin(0.7 t): ∂o_{t+1}/∂a_t is the
/// coupling, and with coupling 0 the observations do not depend on the policy at all.
/// With `tail`, the observation is [x_t, a_{t−1}], the last action a clean tail (no noise, as
/// a task's previous filtered action is).
struct Echo {
    coupling: f64,
    x: f64,
    t: usize,
    tail: bool,
    last_action: f64,
}

impl Echo {
    fn boxed(coupling: f64) -> Box<dyn Env> {
        Echo::with_tail(coupling, false)
    }

    fn with_tail(coupling: f64, tail: bool) -> Box<dyn Env> {
        Box::new(Echo {
            coupling,
            x: 0.0,
            t: 0,
            tail,
            last_action: 0.0,
        })
    }

    fn obs(&self) -> Vec<f64> {
        match self.tail {
            true => vec![self.x, self.last_action],
            false => vec![self.x],
        }
    }
}

impl Env for Echo {
    fn name(&self) -> &str {
        "echo"
    }
    fn obs_dim(&self) -> usize {
        1 + usize::from(self.tail)
    }
    fn clean_obs_tail(&self) -> usize {
        usize::from(self.tail)
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn state_dim(&self) -> usize {
        1
    }
    fn max_steps(&self) -> usize {
        STEPS
    }
    fn reset(&mut self, _rng: &mut ChaCha12Rng) -> Vec<f64> {
        self.x = 0.3;
        self.t = 0;
        self.last_action = 0.0;
        self.obs()
    }
    fn step(&mut self, action: &[f64]) -> smode::Result<Step> {
        self.x = self.coupling * action[0] + 0.4 * (0.7 * self.t as f64).sin();
        self.t += 1;
        self.last_action = action[0];
        Ok(Step {
            obs: self.obs(),
            reward: 0.0,
            terminated: false,
            truncated: self.t >= STEPS,
            fault: false,
        })
    }
    fn true_state(&self) -> Vec<f64> {
        vec![self.x]
    }
    fn snapshot(&self) -> Vec<f64> {
        vec![self.x, self.t as f64, self.last_action]
    }
    fn restore(&mut self, snap: &[f64]) -> smode::Result<()> {
        self.x = snap[0];
        self.t = snap[1] as usize;
        self.last_action = snap[2];
        Ok(())
    }
}

fn mlp() -> (VarMap, MlpActor) {
    mlp_reading(1)
}

/// The test MLP for observations of `obs` entries.
fn mlp_reading(obs: usize) -> (VarMap, MlpActor) {
    let vars = VarMap::new();
    let vb = seeded_var_builder(&vars, 7, DType::F32);
    let cfg = MlpConfig {
        hidden: vec![8, 8],
        ..MlpConfig::default()
    };
    let net = MlpActor::new(&cfg, obs, 1, Head::Deterministic, vb).unwrap();
    (vars, net)
}

fn gaussian(level: f64) -> NoiseSpec {
    NoiseSpec {
        kind: NoiseKind::Gaussian,
        level,
        level_name: None,
    }
}

/// Trace one episode of `actor` on Echo(coupling) under `noise` with the closed-loop meter on.
fn closed_loop(
    actor: &dyn Actor,
    coupling: f64,
    noise: &NoiseSpec,
    lags: usize,
) -> (smode::fluctuation::Trace, ClosedLoopMeter) {
    let envs = (0..2)
        .map(|_| NoisyEnv::new(Echo::boxed(coupling), noise.clone(), 0))
        .collect();
    let mut meter = ClosedLoopMeter::new(envs, 1, lags).unwrap();
    let tr = trace(
        actor,
        Echo::boxed(coupling),
        noise.clone(),
        None,
        1,
        3,
        0.1,
        &DeployFilters::default(),
        Some(&mut meter),
    )
    .unwrap();
    (tr, meter)
}

/// An MLP is memoryless, so in the loop G_0 = J_t and G_k = J_{t+k} · c · G_{k−1}, J_s the
/// policy's slope at the observation of step s: the closed-loop energies are this product's.
#[test]
fn closed_loop_response_is_the_chain_rule_through_the_plant() {
    let (_v, net) = mlp();
    // The seeded MLP's slope is small (about 0.02): a strong coupling makes c·J of order one.
    let (c, lags) = (20.0, 4);
    let (tr, meter) = closed_loop(&net, c, &NoiseSpec::default(), lags);
    assert_eq!(meter.skipped(), 0);
    let r = meter.finish();
    let slope = |o: f64| {
        let mut p = Policy::new(&net);
        let up = p.act(&[o + RESPONSE_EPS]).unwrap()[0];
        let mut p = Policy::new(&net);
        let down = p.act(&[o - RESPONSE_EPS]).unwrap()[0];
        (up - down) / (2.0 * RESPONSE_EPS)
    };
    let mut want = vec![0.0; lags + 1];
    let mut samples = 0;
    for t in (5..STEPS).step_by(5).filter(|t| t + lags < STEPS) {
        let mut g = slope(tr.rows[t].obs[0]);
        want[0] += g * g;
        for (k, w) in want.iter_mut().enumerate().skip(1) {
            g *= c * slope(tr.rows[t + k].obs[0]);
            *w += g * g;
        }
        samples += 1;
    }
    assert_eq!(r.samples, samples);
    for (k, (got, w)) in r.energy.iter().zip(&want).enumerate() {
        let w = w / samples as f64;
        assert!(
            (got - w).abs() <= 1e-2 * w + 1e-7,
            "lag {k}: {got} vs the chain rule's {w}"
        );
    }
    assert!(
        r.energy[1] > 1e-2 * r.energy[0],
        "the plant feeds the action back: {:?}",
        r.energy
    );
    // The open-loop response of the same memoryless policy has nothing after lag 0.
    let episodes = vec![tr.rows.iter().map(|row| row.obs.clone()).collect()];
    let open = noise_response(&net, &DeployFilters::default(), None, &episodes, 1, lags).unwrap();
    assert!(open.energy[1..].iter().all(|&e| e == 0.0));
}

/// Where the plant ignores the action, the closed loop is the open loop: a recurrent policy's
/// closed-loop response along a noisy episode equals its open-loop response along the recorded
/// observations, which holds only if every copy sees the nominal run's state and later noise.
#[test]
fn closed_loop_equals_open_loop_where_the_plant_ignores_the_action() {
    let vars = VarMap::new();
    let vb = seeded_var_builder(&vars, 11, DType::F32);
    let cfg = SmodeConfig {
        input_hidden: vec![8],
        neurons: vec![4, 2, 1],
        elapsed_time: 1.0,
        ..Default::default()
    };
    let net = Smode::new(&cfg, 1, 1, Head::Deterministic, vb.pp("actor")).unwrap();
    let lags = 6;
    let (tr, meter) = closed_loop(&net, 0.0, &gaussian(0.3), lags);
    let closed = meter.finish();
    let episodes = vec![tr.rows.iter().map(|row| row.obs.clone()).collect()];
    let open = noise_response(&net, &DeployFilters::default(), None, &episodes, 1, lags).unwrap();
    assert_eq!(closed.samples, open.samples);
    assert!(
        open.lagged_share() > 1e-3,
        "the SmODE remembers: {:?}",
        open.energy
    );
    for (k, (c, o)) in closed.energy.iter().zip(&open.energy).enumerate() {
        assert!(
            (c - o).abs() <= 1e-9 * o.abs().max(1e-12),
            "lag {k}: {c} vs {o}"
        );
    }
    assert_eq!(closed.jitter_factor, open.jitter_factor);
}

#[test]
fn a_wrong_number_of_task_copies_is_refused() {
    let envs = vec![NoisyEnv::new(Echo::boxed(0.5), NoiseSpec::default(), 0)];
    let err = ClosedLoopMeter::new(envs, 1, 3)
        .err()
        .expect("one copy for one entry");
    assert!(err.to_string().contains("expected 2"), "{err}");
}

/// A task's own observation filter (`env_config.obs_filter`) and a deployment filter of the same
/// β put the same low-pass between the raw noisy observation and the policy, so both responses,
/// open loop and closed loop, must be the same: the noise, and the perturbation, enter before
/// either filter.
#[test]
fn a_task_observation_filter_is_measured_from_the_raw_observation() {
    task_filter_and_deployment_filter_agree(false);
}

/// The same where the observation ends in a clean tail (the last action): both filters leave
/// it alone, and the perturbation and the task filter's memory are the sensor entries only.
#[test]
fn a_clean_observation_tail_is_left_to_both_filters() {
    task_filter_and_deployment_filter_agree(true);
}

fn task_filter_and_deployment_filter_agree(tail: bool) {
    let (_v, net) = mlp_reading(1 + usize::from(tail));
    let (beta, c, lags) = (0.5, 20.0, 5);
    let noise = gaussian(0.2);
    let run = |task: Option<f64>, deploy: &DeployFilters| {
        let envs = (0..2)
            .map(|_| {
                NoisyEnv::new(Echo::with_tail(c, tail), noise.clone(), 0).with_obs_filter(task)
            })
            .collect();
        let mut meter = ClosedLoopMeter::new(envs, 1, lags).unwrap();
        let tr = trace(
            &net,
            Echo::with_tail(c, tail),
            noise.clone(),
            task,
            1,
            3,
            0.1,
            deploy,
            Some(&mut meter),
        )
        .unwrap();
        let episodes = vec![tr.rows.iter().map(|row| row.obs.clone()).collect()];
        let open = noise_response(&net, deploy, task, &episodes, 1, lags).unwrap();
        (open, meter.finish())
    };
    let (open_task, closed_task) = run(Some(beta), &DeployFilters::default());
    let deploy = DeployFilters {
        obs: Some(beta),
        ..DeployFilters::default()
    };
    let (open_deploy, closed_deploy) = run(None, &deploy);
    assert!(
        open_task.energy[1] > 1e-3 * open_task.energy[0],
        "the filter spreads the perturbation over later steps: {:?}",
        open_task.energy
    );
    for (what, a, b) in [
        ("open loop", &open_task, &open_deploy),
        ("closed loop", &closed_task, &closed_deploy),
    ] {
        assert_eq!(a.samples, b.samples, "{what}");
        for (k, (x, y)) in a.energy.iter().zip(&b.energy).enumerate() {
            assert!(
                (x - y).abs() <= 1e-6 * y.abs().max(1e-12),
                "{what}, lag {k}: task filter {x} vs deployment filter {y}"
            );
        }
    }
}
