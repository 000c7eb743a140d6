//! 3-DOF vehicle trajectory tracking (paper §4.1 and Appendix B.1), as GOPS `pyth_veh3dofconti`
//! (facts from shared/notes/algorithms-and-envs.md §3.1; the paper's eq. 22 reward).
//! `vehicle-dlc` tracks the double lane change, `vehicle-sine` the sine curve.
//!
//! **Dynamics** — the "numerically stable" dynamic bicycle model of Ge et al. (2021), Δt = 0.1 s,
//! with backward Euler for the lateral/yaw subsystem. State (x, y, φ, u, v, ω) in the global frame
//! (position m, heading rad, longitudinal/lateral speed m/s, yaw rate rad/s), action (δ, a)
//! (front-wheel steer rad, longitudinal acceleration m/s²):
//!   x⁺ = x + Δt (u cos φ − v sin φ)          y⁺ = y + Δt (u sin φ + v cos φ)
//!   φ⁺ = wrap(φ + Δt ω)                       u⁺ = u + Δt a
//!   v⁺ = [m u v + Δt (l_f k_f − l_r k_r) ω − Δt k_f δ u − Δt m u² ω] / [m u − Δt (k_f + k_r)]
//!   ω⁺ = [I_z u ω + Δt (l_f k_f − l_r k_r) v − Δt l_f k_f δ u] / [I_z u − Δt (l_f² k_f + l_r² k_r)]
//! with wrap(z) = z − 2π·floor((z + π)/2π) ∈ [−π, π), k_f = −128915.5 N/rad, k_r = −85943.6 N/rad,
//! l_f = 1.06 m, l_r = 1.85 m, m = 1412 kg, I_z = 1536.7 kg·m² (GOPS `VehicleDynamicsData`).
//!
//! **Actions** — the agent acts in [−1, 1]²; values are clipped, then scaled:
//! δ = a₀·`max_steer` (π/6 as GOPS), a = a₁·`max_accel` (3 m/s²).
//!
//! **Reference** (functions of the reference time t, GOPS `MultiRefTrajData`):
//! speed u_r = 5 m/s (`speed: constant`, GOPS u_num 1) or u_r = 5 + sin(2πt/10) (`speed: sine`,
//! u_num 0), x_r = ∫₀ᵗ u_r; path y_r = 1.5 sin(2πt/10) (sine, path_num 0) or the double lane
//! change (path_num 1): 0 up to 5 s, linear to 3.5 m by 9 s, 3.5 m to 14 s, linear back to 0 by
//! 18 s, 0 after; φ_r(t) = atan2(y_r(t+h) − y_r(t), x_r(t+h) − x_r(t)) with h = 0.001 s.
//!
//! **Reward** (eq. 22, on the state the action was taken in and the applied physical action):
//!   r = −[0.04(x−x_r)² + 0.04(y−y_r)² + 0.02 wrap(φ−φ_r)² + 0.02(u−u_r)² + 0.01ω² + 0.01δ² + 0.01a²]
//!
//! **Termination** — after the step, |x − x_r| > 5 m or |y − y_r| > 2 m (global frame, reference at
//! the new time) ends the episode and that step's reward gets an extra −100. 200 steps (20 s),
//! then the episode is truncated.
//!
//! **Observation** (46 = 6 + 4·`pre_horizon`, pre_horizon 10): the reference points at times
//! t + iΔt, i = 0..=10, in the ego frame,
//!   Δx_i = (x_r,i − x) cos φ + (y_r,i − y) sin φ,   Δy_i = −(x_r,i − x) sin φ + (y_r,i − y) cos φ,
//!   Δφ_i = wrap(φ_r,i − φ),   Δu_i = u_r,i − u,
//! laid out as `[Δx₀, Δy₀, Δφ₀, Δu₀, v, ω, Δx₁, Δy₁, Δφ₁, Δu₁, …, Δx₁₀, Δy₁₀, Δφ₁₀, Δu₁₀]`.
//!
//! **Initial state** — reference time t₀ ~ U(`ref_time_low`, `ref_time_high`) = U(0, 20) s;
//! deviation d ~ U(−h, h), h = [2, 1, π/6, 2, 0.1, 0.1]; (x, y, φ, u) = (x_r, y_r, φ_r, u_r)(t₀) +
//! d[0..4], v = d[4], ω = d[5].
//!
//! **True state** (what the replay buffer stores and the model continues from):
//! `[x, y, φ, u, v, ω, t]`, t the reference time in seconds (t⁺ = t + Δt). The path and speed
//! profile are fixed per task, so the time is the whole reference phase.
//!
//! Choices where GOPS or the paper leave room (all fields of [`VehicleConfig`], settable under
//! `env_config.vehicle` in a scenario):
//! - `max_steer` = π/6 rad, GOPS' default. The paper's Table 8 lists an "action bound
//!   [−0.4, 0.4]" that GOPS does not show; set `max_steer: 0.4` to try that reading.
//! - `speed: constant` (5 m/s) for both tasks; the paper does not say which speed profile.
//! - The model ends episodes with the env's test (|x − x_r| > 5, |y − y_r| > 2, global frame, extra
//!   −100), not GOPS' looser model test (ego-frame |Δx| > 10, |Δy| > 10, no penalty), so the env and
//!   its model are the same maths.
//! - The heading test |wrap(φ − φ_r)| > π of GOPS can never fire after wrapping and is left out.
//! - The model computes the reference points on the host from the time column (candle has no
//!   atan2). No gradient flows into t, and none needs to: no action changes the time.

use std::f64::consts::PI;

use candle_core::{DType, Tensor};
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, Uniform};
use serde::{Deserialize, Serialize};

use super::env::{Env, Model, ModelStep, Step, bad_snapshot};
use crate::{Error, Result};

/// `[x, y, φ, u, v, ω, t]`.
pub const STATE_DIM: usize = 7;
pub const ACT_DIM: usize = 2;

/// Default Gaussian observation-noise levels `[level1, level2]` (`--noise level1|level2`): the two
/// levels the paper's text reports vehicle results at (Table 1 has four levels), 0.05 (Fig. 2's
/// traces) and 0.2 (the 81.7 % fluctuation reduction of the abstract). Both tracking tasks share
/// them: the observation is the same 46 ego-frame errors and speeds.
pub const NOISE_LEVELS: [f64; 2] = [0.05, 0.2];

/// Reference path (GOPS `path_num`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Hash, Default)]
#[serde(rename_all = "snake_case")]
pub enum RefPath {
    /// y_r = 1.5 sin(2πt/10) (path_num 0).
    Sine,
    /// Double lane change (path_num 1).
    #[default]
    DoubleLaneChange,
}

/// Reference speed profile (GOPS `u_num`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum SpeedProfile {
    /// u_r = 5 + sin(2πt/10) (u_num 0).
    Sine,
    /// u_r = 5 (u_num 1).
    #[default]
    Constant,
}

// Reference-curve constants (GOPS `MultiRefTrajData`).
const U0: f64 = 5.0;
const SPEED_AMP: f64 = 1.0;
const SPEED_OMEGA: f64 = 2.0 * PI / 10.0;
const SINE_AMP: f64 = 1.5;
const SINE_OMEGA: f64 = 2.0 * PI / 10.0;
const DLC_Y2: f64 = 3.5;
const DLC_T: [f64; 4] = [5.0, 9.0, 14.0, 18.0];

/// wrap(z) = z − 2π·floor((z + π)/2π), i.e. Python's ((z + π) mod 2π) − π.
pub fn wrap_angle(z: f64) -> f64 {
    z - 2.0 * PI * ((z + PI) / (2.0 * PI)).floor()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Set from the task name (`vehicle-dlc`, `vehicle-sine`), never from the scenario.
    #[serde(skip)]
    pub path: RefPath,
    pub speed: SpeedProfile,
    pub dt: f64,
    /// Front/rear axle cornering stiffness, N/rad (negative sign convention).
    pub k_f: f64,
    pub k_r: f64,
    /// C.G. to front/rear axle, m.
    pub l_f: f64,
    pub l_r: f64,
    pub mass: f64,
    pub i_z: f64,
    /// Steering bound, rad: δ = a₀·max_steer.
    pub max_steer: f64,
    /// Acceleration bound, m/s²: a = a₁·max_accel.
    pub max_accel: f64,
    /// Reference points ahead in the observation (besides the current one).
    pub pre_horizon: usize,
    /// eq. 22 weights on (x, y, φ, u, ω, δ, a).
    pub reward_weights: [f64; 7],
    /// Off-track bounds |x − x_r|, |y − y_r| (m).
    pub done_x: f64,
    pub done_y: f64,
    /// Extra reward of a terminating step.
    pub done_reward: f64,
    pub max_steps: usize,
    /// Initial reference time t₀ ~ U(ref_time_low, ref_time_high) s.
    pub ref_time_low: f64,
    pub ref_time_high: f64,
    /// Half-widths of the uniform initial deviation of (x, y, φ, u, v, ω).
    pub init_deviation: [f64; 6],
    /// Finite-difference step of φ_r, s.
    pub heading_h: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        VehicleConfig {
            path: RefPath::DoubleLaneChange,
            speed: SpeedProfile::Constant,
            dt: 0.1,
            k_f: -128915.5,
            k_r: -85943.6,
            l_f: 1.06,
            l_r: 1.85,
            mass: 1412.0,
            i_z: 1536.7,
            max_steer: PI / 6.0,
            max_accel: 3.0,
            pre_horizon: 10,
            reward_weights: [0.04, 0.04, 0.02, 0.02, 0.01, 0.01, 0.01],
            done_x: 5.0,
            done_y: 2.0,
            done_reward: -100.0,
            max_steps: 200,
            ref_time_low: 0.0,
            ref_time_high: 20.0,
            init_deviation: [2.0, 1.0, PI / 6.0, 2.0, 0.1, 0.1],
            heading_h: 0.001,
        }
    }
}

impl VehicleConfig {
    /// The task's config: `env_config.vehicle` (or the defaults) with the task's path.
    /// `overrides` (the scenario's `env_config.vehicle`) along `path`, validated.
    pub fn with_path(path: RefPath, overrides: VehicleConfig) -> Result<Self> {
        let c = VehicleConfig { path, ..overrides };
        c.validate().map_err(Error::config)?;
        Ok(c)
    }

    pub fn validate(&self) -> std::result::Result<(), String> {
        let pos = |n: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("env_config.vehicle.{n} must be > 0 (got {v})"))
            }
        };
        pos("dt", self.dt)?;
        pos("mass", self.mass)?;
        pos("i_z", self.i_z)?;
        pos("max_steer", self.max_steer)?;
        pos("max_accel", self.max_accel)?;
        pos("done_x", self.done_x)?;
        pos("done_y", self.done_y)?;
        pos("heading_h", self.heading_h)?;
        if self.max_steps == 0 {
            return Err("env_config.vehicle.max_steps must be at least 1".into());
        }
        if self.pre_horizon > 1000 {
            return Err("env_config.vehicle.pre_horizon must be at most 1000".into());
        }
        if !(self.ref_time_low.is_finite()
            && self.ref_time_high.is_finite()
            && self.ref_time_low <= self.ref_time_high)
        {
            return Err("env_config.vehicle.ref_time_low <= ref_time_high, both finite".into());
        }
        let finite = [self.k_f, self.k_r, self.l_f, self.l_r, self.done_reward]
            .iter()
            .chain(&self.reward_weights)
            .chain(&self.init_deviation)
            .all(|v| v.is_finite());
        if !finite || self.init_deviation.iter().any(|h| *h < 0.0) {
            return Err(
                "env_config.vehicle: parameters must be finite, init_deviation >= 0".into(),
            );
        }
        Ok(())
    }

    pub fn obs_dim(&self) -> usize {
        6 + 4 * self.pre_horizon
    }

    pub fn x_ref(&self, t: f64) -> f64 {
        match self.speed {
            SpeedProfile::Constant => U0 * t,
            SpeedProfile::Sine => {
                -(SPEED_AMP / SPEED_OMEGA) * (SPEED_OMEGA * t).cos()
                    + U0 * t
                    + SPEED_AMP / SPEED_OMEGA
            }
        }
    }

    pub fn u_ref(&self, t: f64) -> f64 {
        match self.speed {
            SpeedProfile::Constant => U0,
            SpeedProfile::Sine => SPEED_AMP * (SPEED_OMEGA * t).sin() + U0,
        }
    }

    pub fn y_ref(&self, t: f64) -> f64 {
        match self.path {
            RefPath::Sine => SINE_AMP * (SINE_OMEGA * t).sin(),
            RefPath::DoubleLaneChange => {
                let [t1, t2, t3, t4] = DLC_T;
                if t <= t1 {
                    0.0
                } else if t <= t2 {
                    DLC_Y2 * (t - t1) / (t2 - t1)
                } else if t <= t3 {
                    DLC_Y2
                } else if t <= t4 {
                    DLC_Y2 - DLC_Y2 * (t - t3) / (t4 - t3)
                } else {
                    0.0
                }
            }
        }
    }

    pub fn phi_ref(&self, t: f64) -> f64 {
        let h = self.heading_h;
        (self.y_ref(t + h) - self.y_ref(t)).atan2(self.x_ref(t + h) - self.x_ref(t))
    }

    /// (x_r, y_r, φ_r, u_r) at time t.
    pub fn reference(&self, t: f64) -> [f64; 4] {
        [self.x_ref(t), self.y_ref(t), self.phi_ref(t), self.u_ref(t)]
    }

    /// One step of the dynamics in physical action units (δ rad, a m/s²); t advances by Δt.
    pub fn dynamics(&self, s: [f64; STATE_DIM], steer: f64, accel: f64) -> [f64; STATE_DIM] {
        let [x, y, phi, u, v, w, t] = s;
        let dt = self.dt;
        let (kf, kr, lf, lr, m, iz) = (self.k_f, self.k_r, self.l_f, self.l_r, self.mass, self.i_z);
        let (sp, cp) = phi.sin_cos();
        [
            x + dt * (u * cp - v * sp),
            y + dt * (u * sp + v * cp),
            wrap_angle(phi + dt * w),
            u + dt * accel,
            (m * u * v + dt * (lf * kf - lr * kr) * w - dt * kf * steer * u - dt * m * u * u * w)
                / (m * u - dt * (kf + kr)),
            (iz * u * w + dt * (lf * kf - lr * kr) * v - dt * lf * kf * steer * u)
                / (iz * u - dt * (lf * lf * kf + lr * lr * kr)),
            t + dt,
        ]
    }

    /// eq. 22 on state `s` and the physical action.
    pub fn reward(&self, s: [f64; STATE_DIM], steer: f64, accel: f64) -> f64 {
        let [xr, yr, phir, ur] = self.reference(s[6]);
        let q = &self.reward_weights;
        -(q[0] * (s[0] - xr).powi(2)
            + q[1] * (s[1] - yr).powi(2)
            + q[2] * wrap_angle(s[2] - phir).powi(2)
            + q[3] * (s[3] - ur).powi(2)
            + q[4] * s[5] * s[5]
            + q[5] * steer * steer
            + q[6] * accel * accel)
    }

    /// The off-track test (on the state after a step, reference at its time).
    pub fn off_track(&self, s: [f64; STATE_DIM]) -> bool {
        let [xr, yr, _, _] = self.reference(s[6]);
        (s[0] - xr).abs() > self.done_x || (s[1] - yr).abs() > self.done_y
    }

    /// The observation of `s` (layout in the module documentation).
    pub fn observe(&self, s: [f64; STATE_DIM]) -> Vec<f64> {
        let [x, y, phi, u, v, w, t] = s;
        let (sp, cp) = phi.sin_cos();
        let mut obs = Vec::with_capacity(self.obs_dim());
        for i in 0..=self.pre_horizon {
            let [xr, yr, phir, ur] = self.reference(t + i as f64 * self.dt);
            let (dx, dy) = (xr - x, yr - y);
            obs.extend([
                dx * cp + dy * sp,
                -dx * sp + dy * cp,
                wrap_angle(phir - phi),
                ur - u,
            ]);
            if i == 0 {
                obs.extend([v, w]);
            }
        }
        obs
    }

    /// Normalised action → (δ, a), clipped to the bounds.
    pub fn scale_action(&self, a: &[f64]) -> (f64, f64) {
        (
            a[0].clamp(-1.0, 1.0) * self.max_steer,
            a[1].clamp(-1.0, 1.0) * self.max_accel,
        )
    }
}

pub struct Vehicle {
    cfg: VehicleConfig,
    name: &'static str,
    s: [f64; STATE_DIM],
    steps: usize,
}

impl Vehicle {
    pub fn new(cfg: VehicleConfig) -> Self {
        let name = match cfg.path {
            RefPath::DoubleLaneChange => "vehicle-dlc",
            RefPath::Sine => "vehicle-sine",
        };
        Vehicle {
            cfg,
            name,
            s: [0.0; STATE_DIM],
            steps: 0,
        }
    }

    pub fn config(&self) -> &VehicleConfig {
        &self.cfg
    }

    /// Start an episode from `s` (`[x, y, φ, u, v, ω, t]`); returns its observation.
    pub fn set_state(&mut self, s: [f64; STATE_DIM]) -> Vec<f64> {
        self.s = s;
        self.steps = 0;
        self.cfg.observe(s)
    }
}

impl Env for Vehicle {
    fn name(&self) -> &str {
        self.name
    }
    fn state_label(&self, i: usize) -> String {
        const NAMES: [&str; STATE_DIM] = [
            "x (m)",
            "y (m)",
            "heading φ (rad)",
            "longitudinal speed u (m/s)",
            "lateral velocity v (m/s)",
            "yaw rate ω (rad/s)",
            "reference time t (s)",
        ];
        NAMES
            .get(i)
            .map_or_else(|| format!("state[{i}]"), |n| n.to_string())
    }
    /// The lateral velocity, as in the paper's Fig. 2.
    fn plot_state_index(&self) -> usize {
        4
    }
    fn action_label(&self, i: usize) -> String {
        match i {
            0 => "steering δ (normalised)".into(),
            1 => "acceleration a (normalised)".into(),
            _ => format!("action[{i}]"),
        }
    }
    fn obs_dim(&self) -> usize {
        self.cfg.obs_dim()
    }
    fn act_dim(&self) -> usize {
        ACT_DIM
    }
    fn state_dim(&self) -> usize {
        STATE_DIM
    }
    fn max_steps(&self) -> usize {
        self.cfg.max_steps
    }

    fn reset(&mut self, rng: &mut ChaCha12Rng) -> Vec<f64> {
        let c = &self.cfg;
        let uni = |rng: &mut ChaCha12Rng, lo: f64, hi: f64| {
            if lo == hi {
                lo
            } else {
                Uniform::new(lo, hi).expect("lo < hi").sample(rng)
            }
        };
        let t0 = uni(rng, c.ref_time_low, c.ref_time_high);
        let mut d = [0.0; 6];
        for (di, h) in d.iter_mut().zip(c.init_deviation) {
            *di = uni(rng, -h, h);
        }
        let r = c.reference(t0);
        let s = [
            r[0] + d[0],
            r[1] + d[1],
            r[2] + d[2],
            r[3] + d[3],
            d[4],
            d[5],
            t0,
        ];
        self.set_state(s)
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        if action.len() != ACT_DIM || action.iter().any(|a| !a.is_finite()) {
            return Err(Error::Physics {
                env: self.name.into(),
                msg: format!("action must be 2 finite numbers (got {action:?})"),
            });
        }
        let (steer, accel) = self.cfg.scale_action(action);
        let mut reward = self.cfg.reward(self.s, steer, accel);
        let next = self.cfg.dynamics(self.s, steer, accel);
        if next.iter().any(|v| !v.is_finite()) {
            return Err(Error::Physics {
                env: self.name.into(),
                msg: format!("non-finite state {next:?} from {:?}", self.s),
            });
        }
        self.s = next;
        self.steps += 1;
        let terminated = self.cfg.off_track(next);
        if terminated {
            reward += self.cfg.done_reward;
        }
        Ok(Step {
            obs: self.cfg.observe(next),
            reward,
            terminated,
            truncated: !terminated && self.steps >= self.cfg.max_steps,
            fault: false,
        })
    }

    fn true_state(&self) -> Vec<f64> {
        self.s.to_vec()
    }
    fn snapshot(&self) -> Vec<f64> {
        let mut v = self.s.to_vec();
        v.push(self.steps as f64);
        v
    }
    fn restore(&mut self, snap: &[f64]) -> Result<()> {
        if snap.len() != STATE_DIM + 1 {
            return Err(bad_snapshot(self.name, STATE_DIM + 1, snap.len()));
        }
        self.s.copy_from_slice(&snap[..STATE_DIM]);
        self.steps = snap[STATE_DIM] as usize;
        Ok(())
    }
}

/// The same maths on batched candle tensors, differentiable in state and action (any float
/// dtype: f32 for training, f64 for exact comparisons with [`Vehicle`]).
pub struct VehicleModel {
    cfg: VehicleConfig,
}

impl VehicleModel {
    pub fn new(cfg: VehicleConfig) -> Self {
        VehicleModel { cfg }
    }

    pub fn config(&self) -> &VehicleConfig {
        &self.cfg
    }

    /// Reference points at t + iΔt, i = 0..n, from the time column `t` [B, 1]: four tensors
    /// (x_r, y_r, φ_r, u_r) of shape [B, n], no gradient (they depend on t only).
    fn references(&self, t: &Tensor, n: usize) -> candle_core::Result<[Tensor; 4]> {
        let ts = t.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?;
        let b = ts.len();
        let mut cols: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(b * n));
        for &t0 in &ts {
            for i in 0..n {
                let r = self.cfg.reference(t0 + i as f64 * self.cfg.dt);
                for k in 0..4 {
                    cols[k].push(r[k]);
                }
            }
        }
        let mk = |v: Vec<f64>| Tensor::from_vec(v, (b, n), t.device())?.to_dtype(t.dtype());
        let [a, bb, c, d] = cols;
        Ok([mk(a)?, mk(bb)?, mk(c)?, mk(d)?])
    }
}

/// wrap on tensors; the floor is detached (its gradient is zero almost everywhere).
fn wrap_t(z: &Tensor) -> candle_core::Result<Tensor> {
    let k = ((z + PI)? / (2.0 * PI))?.floor()?.detach();
    z - (k * (2.0 * PI))?
}

impl Model for VehicleModel {
    fn state_dim(&self) -> usize {
        STATE_DIM
    }
    fn act_dim(&self) -> usize {
        ACT_DIM
    }

    fn step(&self, state: &Tensor, action: &Tensor) -> candle_core::Result<ModelStep> {
        let c = &self.cfg;
        let col = |i: usize| state.narrow(1, i, 1);
        let (x, y, phi, u, v, w, t) = (
            col(0)?,
            col(1)?,
            col(2)?,
            col(3)?,
            col(4)?,
            col(5)?,
            col(6)?,
        );
        let a = action.clamp(-1.0, 1.0)?;
        let steer = (a.narrow(1, 0, 1)? * c.max_steer)?;
        let accel = (a.narrow(1, 1, 1)? * c.max_accel)?;
        let dt = c.dt;
        let (kf, kr, lf, lr, m, iz) = (c.k_f, c.k_r, c.l_f, c.l_r, c.mass, c.i_z);

        // eq. 22 on the current state and reference.
        let [xr, yr, phir, ur] = self.references(&t, 1)?;
        let q = &c.reward_weights;
        let cost = ((&x - &xr)?.sqr()? * q[0])?;
        let cost = (cost + ((&y - &yr)?.sqr()? * q[1])?)?;
        let cost = (cost + (wrap_t(&(&phi - &phir)?)?.sqr()? * q[2])?)?;
        let cost = (cost + ((&u - &ur)?.sqr()? * q[3])?)?;
        let cost = (cost + (w.sqr()? * q[4])?)?;
        let cost = (cost + (steer.sqr()? * q[5])?)?;
        let cost = (cost + (accel.sqr()? * q[6])?)?;

        // Dynamics (module documentation).
        let (sp, cp) = (phi.sin()?, phi.cos()?);
        let x2 = (&x + (((&u * &cp)? - (&v * &sp)?)? * dt)?)?;
        let y2 = (&y + (((&u * &sp)? + (&v * &cp)?)? * dt)?)?;
        let phi2 = wrap_t(&(&phi + (&w * dt)?)?)?;
        let u2 = (&u + (&accel * dt)?)?;
        let su = (&steer * &u)?;
        let v_num =
            ((((&u * &v)? * m)? + (&w * (dt * (lf * kf - lr * kr)))?)? - (&su * (dt * kf))?)?;
        let v_num = (v_num - ((u.sqr()? * &w)? * (dt * m))?)?;
        let v_den = ((&u * m)? - dt * (kf + kr))?;
        let v2 = (v_num / v_den)?;
        let w_num =
            ((((&u * &w)? * iz)? + (&v * (dt * (lf * kf - lr * kr)))?)? - (&su * (dt * lf * kf))?)?;
        let w_den = ((&u * iz)? - dt * (lf * lf * kf + lr * lr * kr))?;
        let w2 = (w_num / w_den)?;
        let t2 = (&t + dt)?;

        // Off-track test on the new state, reference at the new time.
        let [xr2, yr2, _, _] = self.references(&t2, 1)?;
        let off_x = (&x2 - &xr2)?.abs()?.gt(c.done_x)?;
        let off_y = (&y2 - &yr2)?.abs()?.gt(c.done_y)?;
        let done = off_x.maximum(&off_y)?.to_dtype(state.dtype())?.detach();
        let reward = ((cost.neg()? + (&done * c.done_reward)?)?).squeeze(1)?;
        let next = Tensor::cat(&[&x2, &y2, &phi2, &u2, &v2, &w2, &t2], 1)?;
        Ok(ModelStep {
            state: next,
            reward,
            done: done.squeeze(1)?,
        })
    }

    fn observe(&self, state: &Tensor) -> candle_core::Result<Tensor> {
        let b = state.dim(0)?;
        let n = self.cfg.pre_horizon + 1;
        let col = |i: usize| state.narrow(1, i, 1);
        let (x, y, phi, u, v, w, t) = (
            col(0)?,
            col(1)?,
            col(2)?,
            col(3)?,
            col(4)?,
            col(5)?,
            col(6)?,
        );
        let [xr, yr, phir, ur] = self.references(&t, n)?;
        let (sp, cp) = (phi.sin()?, phi.cos()?);
        let dx = xr.broadcast_sub(&x)?;
        let dy = yr.broadcast_sub(&y)?;
        let ex = (dx.broadcast_mul(&cp)? + dy.broadcast_mul(&sp)?)?;
        let ey = (dy.broadcast_mul(&cp)? - dx.broadcast_mul(&sp)?)?;
        let ephi = wrap_t(&phir.broadcast_sub(&phi)?)?;
        let eu = ur.broadcast_sub(&u)?;
        // [B, n, 4]: (Δx_i, Δy_i, Δφ_i, Δu_i) per preview point.
        let e = Tensor::stack(&[&ex, &ey, &ephi, &eu], 2)?;
        let first = e.narrow(1, 0, 1)?.reshape((b, 4))?;
        let mut parts = vec![first, v, w];
        if n > 1 {
            parts.push(e.narrow(1, 1, n - 1)?.reshape((b, 4 * (n - 1)))?);
        }
        Tensor::cat(&parts, 1)
    }
}
