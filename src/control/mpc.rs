//! Receding-horizon model predictive control on a task's differentiable [`Model`], the paper's
//! noise-free MPC baseline (§4.2, Fig. 2, Table 1): at every step the controller reads the true
//! state, plans H normalised actions, applies the first and shifts the plan (warm start).
//!
//! **Problem** — minimise over z = (a_0, …, a_{H−1}) ∈ [−1, 1]^{H×act_dim}
//!   J(z) = −Σ_{k<H} γ^k r_k,   (s_{k+1}, r_k, d_{k+1}) = Model::step(s_k, a_k),
//! no terminal value. By default (`mask_done: false`) the rollout does not stop at a terminal
//! step: a plan that leaves the track keeps paying its growing tracking cost (which has a
//! gradient) and the terminal penalty at every step it is off. Masking rewards after the done, as
//! INFADP's rollout does (`mask_done: true`), makes "leave the track early" a local minimum: the
//! penalty is a constant without gradient and any delay of the exit adds cost, so from a bad
//! start the optimiser drives off (measured on vehicle-sine with H = 30).
//!
//! **Solver** — projected damped Newton (Bertsekas' projected Newton with Levenberg damping):
//! 1. One batched reverse-mode pass gives ∇J at z and at z ± ε e_j for every coordinate j
//!    (2n + 1 plans, n = H·act_dim, in one batch); the Hessian is the central difference of those
//!    gradients, symmetrised.
//! 2. Coordinates at a bound whose gradient points outwards are held (the active set); for the
//!    others the step solves (H_FF + μI) d = −∇J_F by Cholesky for several damping levels
//!    μ ∈ `damping` × mean|diag H|; each candidate is clipped to the box.
//! 3. All candidates are scored in one batched forward pass; the best replaces z if it lowers J,
//!    otherwise (or when the decrease is below `tol`) the iteration stops.
//!
//! Plans stay `margin` inside ±1 so that z ± ε never reaches the model's action clip (whose
//! gradient is zero outside the box). The rollouts run in f64.
//!
//! Measured with the defaults (H = 20, 3 iterations per step, 20 at an episode's start), 10
//! evaluation episodes of seed 0, noise-free, one thread: vehicle-dlc TAR −0.904 ± 0.440,
//! fluctuation 0.0129, vehicle-sine TAR −0.871 ± 0.403, no episode terminated, about 1–2 s of
//! CPU per 200-step episode (`cargo test --test vehicle measure_mpc -- --ignored --nocapture`).

use candle_core::{DType, Device, IndexOp, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use serde::{Deserialize, Serialize};

use crate::envs::{Env, Model};
use crate::envs::{EnvConfig, EnvKind};
use crate::metrics::Evaluation;
use crate::{Error, Result};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MpcConfig {
    /// Planning horizon H in model steps (20 = 2 s on the vehicle task).
    pub horizon: usize,
    /// Newton iterations per control step (from the shifted plan).
    pub iterations: usize,
    /// Newton iterations at the first step of an episode (from zero actions).
    pub first_iterations: usize,
    /// Discount of the planning cost (1: the undiscounted return the TAR measures).
    pub gamma: f64,
    /// Finite-difference step for the Hessian, in normalised action units.
    pub fd_step: f64,
    /// Plans stay this far inside [−1, 1].
    pub margin: f64,
    /// Damping levels tried at every iteration, relative to mean|diag H|.
    pub damping: Vec<f64>,
    /// Stop iterating when J falls by less than this.
    pub tol: f64,
    /// Zero the rewards after a terminal step inside the plan (see the module documentation).
    pub mask_done: bool,
}

impl Default for MpcConfig {
    fn default() -> Self {
        MpcConfig {
            horizon: 20,
            iterations: 3,
            first_iterations: 20,
            gamma: 1.0,
            fd_step: 1e-4,
            margin: 1e-3,
            damping: vec![1e-4, 1e-2, 1e-1, 1.0, 10.0],
            tol: 1e-9,
            mask_done: false,
        }
    }
}

impl MpcConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.horizon == 0 || self.horizon > 200 {
            return Err(format!(
                "mpc.horizon must be between 1 and 200 (got {})",
                self.horizon
            ));
        }
        if !(self.gamma.is_finite() && self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(format!("mpc.gamma must be in (0, 1] (got {})", self.gamma));
        }
        if !(self.fd_step > 0.0 && self.margin > self.fd_step && self.margin < 0.5) {
            return Err("mpc: need 0 < fd_step < margin < 0.5".into());
        }
        if self.damping.is_empty() || self.damping.iter().any(|d| !(d.is_finite() && *d >= 0.0)) {
            return Err("mpc.damping must be a non-empty list of numbers >= 0".into());
        }
        Ok(())
    }
}

/// Something that acts on an env from its true state (and, if it likes, the observation).
pub trait Controller {
    /// Episode start.
    fn reset(&mut self);
    /// Normalised action in [−1, 1]^act_dim.
    fn act(&mut self, true_state: &[f64], obs: &[f64]) -> Result<Vec<f64>>;
}

/// The receding-horizon controller.
pub struct Mpc<'a> {
    model: &'a dyn Model,
    cfg: MpcConfig,
    /// The current plan, H × act_dim, row-major.
    plan: Vec<f64>,
    fresh: bool,
}

impl<'a> Mpc<'a> {
    pub fn new(model: &'a dyn Model, cfg: MpcConfig) -> Result<Self> {
        cfg.validate().map_err(Error::config)?;
        let n = cfg.horizon * model.act_dim();
        Ok(Mpc {
            model,
            cfg,
            plan: vec![0.0; n],
            fresh: true,
        })
    }

    /// The plan after the last `act` (H × act_dim).
    pub fn plan(&self) -> &[f64] {
        &self.plan
    }

    /// Planning cost J of each of `plans` ([m, n]) from `s0` ([1, state_dim]) → [m].
    fn cost(&self, s0: &Tensor, plans: &Tensor) -> candle_core::Result<Tensor> {
        let m = plans.dim(0)?;
        let a_dim = self.model.act_dim();
        let z = plans.reshape((m, self.cfg.horizon, a_dim))?;
        let mut state = s0.broadcast_as((m, s0.dim(1)?))?.contiguous()?;
        let mut alive = Tensor::ones(m, DType::F64, &Device::Cpu)?;
        let mut cost = Tensor::zeros(m, DType::F64, &Device::Cpu)?;
        let mut disc = 1.0;
        for k in 0..self.cfg.horizon {
            let a = z.i((.., k, ..))?.contiguous()?;
            let st = self.model.step(&state, &a)?;
            cost = (cost - ((st.reward * &alive)? * disc)?)?;
            if self.cfg.mask_done {
                alive = (&alive * (1.0 - st.done)?)?;
            }
            state = st.state;
            disc *= self.cfg.gamma;
        }
        Ok(cost)
    }

    /// Cost J(z), gradient g = ∇J and a symmetrised finite-difference Hessian H of the plan
    /// `z`, from the exact gradients at z and z ± ε e_j evaluated in one batch.
    fn grad_hessian(&self, s0: &Tensor, z: &[f64]) -> Result<(f64, Vec<f64>, Vec<f64>)> {
        let n = z.len();
        let eps = self.cfg.fd_step;
        let mut rows = Vec::with_capacity((2 * n + 1) * n);
        rows.extend_from_slice(z);
        for j in 0..n {
            for sign in [1.0, -1.0] {
                let mut r = z.to_vec();
                r[j] += sign * eps;
                rows.extend(r);
            }
        }
        let var = Var::from_tensor(&Tensor::from_vec(rows, (2 * n + 1, n), &Device::Cpu)?)?;
        let costs = self.cost(s0, var.as_tensor())?;
        let grads = costs.sum_all()?.backward()?;
        let g_all = grads
            .get(var.as_tensor())
            .ok_or_else(|| Error::config("mpc: the model gives no gradient for the action"))?
            .to_vec2::<f64>()?;
        let j0 = costs.i(0)?.to_scalar::<f64>()?;
        let mut h = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                h[i * n + j] = (g_all[1 + 2 * j][i] - g_all[2 + 2 * j][i]) / (2.0 * eps);
            }
        }
        for i in 0..n {
            for j in 0..i {
                let s = 0.5 * (h[i * n + j] + h[j * n + i]);
                h[i * n + j] = s;
                h[j * n + i] = s;
            }
        }
        Ok((j0, g_all[0].clone(), h))
    }

    /// Damped Newton steps on the free coordinates, one per damping level whose system is
    /// positive definite, clipped to the box; a projected gradient step when none is. Returns
    /// the candidate plans back to back and their count.
    fn candidates(&self, z: &[f64], g: &[f64], h: &[f64], free: &[usize]) -> (Vec<f64>, usize) {
        let (n, nf) = (z.len(), free.len());
        let lim = 1.0 - self.cfg.margin;
        let scale = free.iter().map(|&i| h[i * n + i].abs()).sum::<f64>() / nf as f64 + 1e-12;
        let mut cands: Vec<f64> = Vec::new();
        let mut count = 0;
        for mu in &self.cfg.damping {
            let mut a = vec![0.0; nf * nf];
            for (p, &i) in free.iter().enumerate() {
                for (q, &j) in free.iter().enumerate() {
                    a[p * nf + q] = h[i * n + j];
                }
                a[p * nf + p] += mu * scale;
            }
            let rhs: Vec<f64> = free.iter().map(|&i| -g[i]).collect();
            if let Some(d) = cholesky_solve(&mut a, &rhs, nf) {
                let mut c = z.to_vec();
                for (p, &i) in free.iter().enumerate() {
                    c[i] = (c[i] + d[p]).clamp(-lim, lim);
                }
                cands.extend(c);
                count += 1;
            }
        }
        if count == 0 {
            let mut c = z.to_vec();
            for &i in free {
                c[i] = (c[i] - g[i] / scale).clamp(-lim, lim);
            }
            cands.extend(c);
            count = 1;
        }
        (cands, count)
    }

    fn newton(&mut self, s0: &Tensor, iters: usize) -> Result<()> {
        let n = self.plan.len();
        let lim = 1.0 - self.cfg.margin;
        for _ in 0..iters {
            // 1. Cost, gradient and Hessian at the current plan.
            let z = self.plan.clone();
            let (j0, g, h) = self.grad_hessian(s0, &z)?;
            // 2. Active set (coordinates at a bound pushed outwards stay there) and candidates.
            let free: Vec<usize> = (0..n)
                .filter(|&i| {
                    !((z[i] >= lim - 1e-12 && g[i] < 0.0) || (z[i] <= -lim + 1e-12 && g[i] > 0.0))
                })
                .collect();
            if free.is_empty() {
                break;
            }
            let (cands, count) = self.candidates(&z, &g, &h, &free);
            // 3. Score all candidates at once; keep the best if it improves.
            let ct = Tensor::from_vec(cands.clone(), (count, n), &Device::Cpu)?;
            let jc = self.cost(s0, &ct)?.to_vec1::<f64>()?;
            let (best, jb) = jc
                .iter()
                .copied()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .fold((usize::MAX, f64::INFINITY), |acc, (i, v)| {
                    if v < acc.1 { (i, v) } else { acc }
                });
            if best == usize::MAX || jb >= j0 {
                break;
            }
            self.plan.copy_from_slice(&cands[best * n..(best + 1) * n]);
            if j0 - jb < self.cfg.tol {
                break;
            }
        }
        Ok(())
    }
}

impl Controller for Mpc<'_> {
    fn reset(&mut self) {
        self.plan.iter_mut().for_each(|v| *v = 0.0);
        self.fresh = true;
    }

    fn act(&mut self, true_state: &[f64], _obs: &[f64]) -> Result<Vec<f64>> {
        let a = self.model.act_dim();
        let s0 = Tensor::from_vec(true_state.to_vec(), (1, true_state.len()), &Device::Cpu)?;
        let iters = if self.fresh {
            self.cfg.first_iterations
        } else {
            // Warm start: shift the previous plan by one step, repeating its last action.
            let n = self.plan.len();
            self.plan.copy_within(a.., 0);
            let last = self.plan[n - 2 * a..n - a].to_vec();
            self.plan[n - a..].copy_from_slice(&last);
            self.cfg.iterations
        };
        self.fresh = false;
        self.newton(&s0, iters)?;
        Ok(self.plan[..a].to_vec())
    }
}

/// Solve A x = b for symmetric A (n × n, row-major, overwritten by its Cholesky factor);
/// `None` when A is not positive definite.
fn cholesky_solve(a: &mut [f64], b: &[f64], n: usize) -> Option<Vec<f64>> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        // A NaN pivot is not finite, so it is refused too.
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    let mut y = b.to_vec();
    for i in 0..n {
        for k in 0..i {
            y[i] -= a[i * n + k] * y[k];
        }
        y[i] /= a[i * n + i];
    }
    for i in (0..n).rev() {
        for k in i + 1..n {
            y[i] -= a[k * n + i] * y[k];
        }
        y[i] /= a[i * n + i];
    }
    Some(y)
}

/// Roll `ctrl` for `n` episodes on `env` (noise-free), with the same per-episode record and
/// summary as [`crate::metrics::evaluate`].
pub fn evaluate_controller(
    env: &mut dyn Env,
    ctrl: &mut dyn Controller,
    n: usize,
    rng: &mut ChaCha12Rng,
) -> Result<Evaluation> {
    crate::metrics::run_episodes(env, n, rng, &mut |obs, true_state, start| {
        if start {
            ctrl.reset();
        }
        ctrl.act(true_state, obs)
    })
}

/// MPC on `env_name` for `episodes` episodes without observation noise. Initial states come
/// from the same stream as `smode eval` with this seed (`sub_seed(seed, SEED_EVAL_ENV)`), so a
/// policy and MPC evaluated with one seed start from the same states.
pub fn evaluate_mpc(
    env_name: EnvKind,
    env_cfg: &EnvConfig,
    episodes: usize,
    seed: u64,
    cfg: &MpcConfig,
) -> Result<Evaluation> {
    let mut env = crate::envs::make_env(env_name, env_cfg)?;
    let model = crate::envs::make_model(env_name, env_cfg)?.ok_or_else(|| {
        let with: Vec<&str> = <EnvKind as crate::kind::Kind>::all()
            .iter()
            .filter(|k| k.has_model())
            .map(|&k| crate::kind::Kind::name(k))
            .collect();
        Error::config(format!(
            "MPC needs a differentiable model; {env_name} has none (these do: {})",
            with.join(", ")
        ))
    })?;
    let mut mpc = Mpc::new(model.as_ref(), cfg.clone())?;
    let mut rng =
        ChaCha12Rng::seed_from_u64(crate::params::sub_seed(seed, crate::params::SEED_EVAL_ENV));
    evaluate_controller(env.as_mut(), &mut mpc, episodes, &mut rng)
}
