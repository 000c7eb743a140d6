//! The LQR task of the paper's Appendix B.2, as GOPS `pyth_lq` with `lq_config = "s2a1"`:
//! a double integrator, A = [[0,1],[0,0]], B = [[0],[1]], Q = diag(2,1), R = 1, dt = 0.05 s,
//! discretised with backward Euler, x' = (I − A dt)⁻¹ (x + B u dt), which for this A is
//!   p' = p + dt·v + dt²·u,   v' = v + dt·u.
//! Reward on the state the action was taken in: r = −(2p² + v² + u²), u in physical units (±5).
//! Leaving |p| ≤ 20, |v| ≤ 20 ends the episode and that step's reward is −100. 200 steps.

use candle_core::Tensor;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, Uniform};

use super::env::{Env, Model, ModelStep, Step, bad_snapshot};
use crate::{Error, Result};

/// Default observation-noise levels `[level1, level2]` (`--noise level1|level2`). The paper's
/// LQR ablation (§4.4, Fig. 3) sweeps uniform noise of half-width 0 … 0.6 and reports its
/// result at 0.6. A random-action scale (as for the MuJoCo tasks) means nothing here: the
/// double integrator leaves the ±20 box within an episode. So the levels are picked to have the
/// standard deviation of two points of that sweep: U[−0.6, 0.6] has std 0.6/√3 ≈ 0.35 (level2
/// 0.3, the paper's strongest ablation noise), U[−0.2, 0.2] has std ≈ 0.12 (level1 0.1),
/// against a state that starts in [−1, 1]².
pub const NOISE_LEVELS: [f64; 2] = [0.1, 0.3];

#[derive(Debug, Clone, PartialEq)]
pub struct LqrConfig {
    pub dt: f64,
    pub q: [f64; 2],
    pub r: f64,
    pub u_max: f64,
    pub state_bound: f64,
    pub out_of_bounds_reward: f64,
    pub max_steps: usize,
    pub init_low: [f64; 2],
    pub init_high: [f64; 2],
}

impl Default for LqrConfig {
    fn default() -> Self {
        LqrConfig {
            dt: 0.05,
            q: [2.0, 1.0],
            r: 1.0,
            u_max: 5.0,
            state_bound: 20.0,
            out_of_bounds_reward: -100.0,
            max_steps: 200,
            init_low: [-1.0, -1.0],
            init_high: [1.0, 1.0],
        }
    }
}

impl LqrConfig {
    /// GOPS' s2a1 settings with the initial state drawn uniformly from `[low, high]`.
    pub fn with_init_box(low: &[f64], high: &[f64]) -> Result<Self> {
        if low.len() != 2 || high.len() != 2 {
            return Err(Error::config(
                "env_config.init_low/init_high must have 2 entries (p, v) for lqr",
            ));
        }
        Ok(LqrConfig {
            init_low: [low[0], low[1]],
            init_high: [high[0], high[1]],
            ..Default::default()
        })
    }

    /// One step of the exact discretised dynamics, in physical action units.
    pub fn dynamics(&self, x: [f64; 2], u: f64) -> [f64; 2] {
        let dt = self.dt;
        [x[0] + dt * x[1] + dt * dt * u, x[1] + dt * u]
    }

    pub fn cost(&self, x: [f64; 2], u: f64) -> f64 {
        self.q[0] * x[0] * x[0] + self.q[1] * x[1] * x[1] + self.r * u * u
    }
}

pub struct Lqr {
    cfg: LqrConfig,
    x: [f64; 2],
    t: usize,
}

impl Lqr {
    pub fn new(cfg: LqrConfig) -> Self {
        Lqr {
            cfg,
            x: [0.0; 2],
            t: 0,
        }
    }

    pub fn set_state(&mut self, x: [f64; 2]) {
        self.x = x;
        self.t = 0;
    }
}

impl Env for Lqr {
    fn name(&self) -> &str {
        "lqr"
    }
    fn state_label(&self, i: usize) -> String {
        match i {
            0 => "position p".into(),
            1 => "velocity v".into(),
            _ => format!("state[{i}]"),
        }
    }
    fn action_label(&self, i: usize) -> String {
        match i {
            0 => "force u (normalised)".into(),
            _ => format!("action[{i}]"),
        }
    }
    fn obs_dim(&self) -> usize {
        2
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn max_steps(&self) -> usize {
        self.cfg.max_steps
    }

    fn reset(&mut self, rng: &mut ChaCha12Rng) -> Vec<f64> {
        for i in 0..2 {
            let (lo, hi) = (self.cfg.init_low[i], self.cfg.init_high[i]);
            self.x[i] = if lo == hi {
                lo
            } else {
                Uniform::new(lo, hi).expect("lo < hi").sample(rng)
            };
        }
        self.t = 0;
        self.x.to_vec()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        let a = action[0];
        if !a.is_finite() {
            return Err(Error::Physics {
                env: "lqr".into(),
                msg: format!("non-finite action {a}"),
            });
        }
        let u = a.clamp(-1.0, 1.0) * self.cfg.u_max;
        let mut reward = -self.cfg.cost(self.x, u);
        self.x = self.cfg.dynamics(self.x, u);
        self.t += 1;
        let b = self.cfg.state_bound;
        let terminated = self.x.iter().any(|v| v.abs() > b);
        if terminated {
            reward = self.cfg.out_of_bounds_reward;
        }
        Ok(Step {
            obs: self.x.to_vec(),
            reward,
            terminated,
            truncated: !terminated && self.t >= self.cfg.max_steps,
            fault: false,
        })
    }

    fn true_state(&self) -> Vec<f64> {
        self.x.to_vec()
    }
    fn snapshot(&self) -> Vec<f64> {
        vec![self.x[0], self.x[1], self.t as f64]
    }
    fn restore(&mut self, snap: &[f64]) -> Result<()> {
        if snap.len() != 3 {
            return Err(bad_snapshot("lqr", 3, snap.len()));
        }
        self.x = [snap[0], snap[1]];
        self.t = snap[2] as usize;
        Ok(())
    }
}

/// The same dynamics on batched candle tensors, differentiable in state and action.
pub struct LqrModel {
    cfg: LqrConfig,
}

impl LqrModel {
    pub fn new(cfg: LqrConfig) -> Self {
        LqrModel { cfg }
    }
}

impl Model for LqrModel {
    fn state_dim(&self) -> usize {
        2
    }
    fn act_dim(&self) -> usize {
        1
    }

    fn step(&self, state: &Tensor, action: &Tensor) -> candle_core::Result<ModelStep> {
        let c = &self.cfg;
        let p = state.narrow(1, 0, 1)?;
        let v = state.narrow(1, 1, 1)?;
        let u = (action.clamp(-1.0, 1.0)? * c.u_max)?;
        let cost = ((p.sqr()? * c.q[0])? + (v.sqr()? * c.q[1])? + (u.sqr()? * c.r)?)?;
        let p2 = ((&p + (&v * c.dt)?)? + (&u * (c.dt * c.dt))?)?;
        let v2 = (&v + (&u * c.dt)?)?;
        let next = Tensor::cat(&[&p2, &v2], 1)?;
        let done = next
            .abs()?
            .gt(c.state_bound)?
            .max_keepdim(1)?
            .to_dtype(state.dtype())?;
        // The out-of-bounds step earns −100 instead of the quadratic cost, as in the env.
        let not_done = (1.0 - &done)?;
        let reward = ((cost.neg()? * &not_done)? + (&done * c.out_of_bounds_reward)?)?;
        Ok(ModelStep {
            state: next,
            reward: reward.squeeze(1)?,
            done: done.squeeze(1)?,
        })
    }

    fn observe(&self, state: &Tensor) -> candle_core::Result<Tensor> {
        Ok(state.clone())
    }
}
