//! Per-task semantics of Gymnasium 1.4.0's v5 MuJoCo environments (default constructor
//! arguments), ported from these files of `gymnasium/envs/mujoco/`:
//!
//! | task | Gymnasium file | XML |
//! |---|---|---|
//! | walker2d | `walker2d_v5.py` | `walker2d_v5.xml` |
//! | hopper | `hopper_v5.py` | `hopper.xml` |
//! | half-cheetah | `half_cheetah_v5.py` | `half_cheetah.xml` |
//! | swimmer | `swimmer_v5.py` | `swimmer.xml` |
//! | ant | `ant_v5.py` | `ant.xml` |
//! | humanoid | `humanoid_v5.py` | `humanoid.xml` |
//! | inverted-pendulum | `inverted_pendulum_v5.py` | `inverted_pendulum.xml` |
//! | inverted-double-pendulum | `inverted_double_pendulum_v5.py` | `inverted_double_pendulum.xml` |
//! | reacher | `reacher_v5.py` | `reacher.xml` |
//! | pusher | `pusher_v5.py` | `pusher_v5.xml` |
//!
//! `get_body_com(name)` in Gymnasium is the body frame position `xpos`, used as such here.

use mujoco_rs::prelude::{MjData, MjModel};
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal, Uniform};
use std::sync::Arc;

use crate::Result;
use crate::kind::Kind;

type Data = MjData<Arc<MjModel>>;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Task {
    Walker2d,
    Hopper,
    HalfCheetah,
    Swimmer,
    Ant,
    Humanoid,
    InvertedPendulum,
    InvertedDoublePendulum,
    Reacher,
    Pusher,
}

impl Task {
    pub const ALL: [Task; 10] = [
        Task::Walker2d,
        Task::Hopper,
        Task::HalfCheetah,
        Task::Swimmer,
        Task::Ant,
        Task::Humanoid,
        Task::InvertedPendulum,
        Task::InvertedDoublePendulum,
        Task::Reacher,
        Task::Pusher,
    ];

    /// smode's name (`--env`).
    pub fn name(self) -> &'static str {
        match self {
            Task::Walker2d => "walker2d",
            Task::Hopper => "hopper",
            Task::HalfCheetah => "half-cheetah",
            Task::Swimmer => "swimmer",
            Task::Ant => "ant",
            Task::Humanoid => "humanoid",
            Task::InvertedPendulum => "inverted-pendulum",
            Task::InvertedDoublePendulum => "inverted-double-pendulum",
            Task::Reacher => "reacher",
            Task::Pusher => "pusher",
        }
    }

    /// Gymnasium's id.
    pub fn gym_id(self) -> &'static str {
        self.gym_aliases()[0]
    }

    /// The Gymnasium id as a one-entry alias list (`EnvKind`'s aliases).
    pub fn gym_aliases(self) -> &'static [&'static str] {
        match self {
            Task::Walker2d => &["Walker2d-v5"],
            Task::Hopper => &["Hopper-v5"],
            Task::HalfCheetah => &["HalfCheetah-v5"],
            Task::Swimmer => &["Swimmer-v5"],
            Task::Ant => &["Ant-v5"],
            Task::Humanoid => &["Humanoid-v5"],
            Task::InvertedPendulum => &["InvertedPendulum-v5"],
            Task::InvertedDoublePendulum => &["InvertedDoublePendulum-v5"],
            Task::Reacher => &["Reacher-v5"],
            Task::Pusher => &["Pusher-v5"],
        }
    }

    /// Accepts smode names and Gymnasium ids ("Walker2d-v5", "walker2d-v5"), case-insensitive.
    pub fn from_name(name: &str) -> Option<Task> {
        <Task as Kind>::parse(name).ok()
    }

    pub fn xml(self) -> &'static str {
        match self {
            Task::Walker2d => "walker2d_v5.xml",
            Task::Hopper => "hopper.xml",
            Task::HalfCheetah => "half_cheetah.xml",
            Task::Swimmer => "swimmer.xml",
            Task::Ant => "ant.xml",
            Task::Humanoid => "humanoid.xml",
            Task::InvertedPendulum => "inverted_pendulum.xml",
            Task::InvertedDoublePendulum => "inverted_double_pendulum.xml",
            Task::Reacher => "reacher.xml",
            Task::Pusher => "pusher_v5.xml",
        }
    }

    pub fn frame_skip(self) -> usize {
        match self {
            Task::Walker2d | Task::Hopper | Task::Swimmer => 4,
            Task::HalfCheetah
            | Task::Ant
            | Task::Humanoid
            | Task::InvertedDoublePendulum
            | Task::Pusher => 5,
            Task::InvertedPendulum | Task::Reacher => 2,
        }
    }

    /// `max_episode_steps` of the Gymnasium registration.
    pub fn max_steps(self) -> usize {
        match self {
            Task::Reacher => 50,
            Task::Pusher => 100,
            _ => 1000,
        }
    }

    /// Default Gaussian observation-noise levels `[level1, level2]` (standard deviations).
    ///
    /// The paper's Table 2 (its per-task levels) did not survive extraction; its text gives 0.05
    /// and 0.1 for Walker2d and Ant (Table 7), kept exactly. The others are Walker2d's levels
    /// scaled by scale(task) / scale(walker2d), rounded to two significant digits, where scale is
    /// the median over the observation dimensions that vary (std > 1e-6) of each dimension's
    /// standard deviation over 20,000 uniformly random agent steps (seed 0, reset at episode
    /// ends). `cargo test --test noise_levels -- --ignored --nocapture` prints that derivation;
    /// `tests/noise_levels.rs` checks these constants against a quick re-measurement. Ant's
    /// measured ratio is 0.39 (it would get 0.019 / 0.039), but the paper states its levels.
    pub fn noise_levels(self) -> [f64; 2] {
        match self {
            Task::Walker2d | Task::Ant => [0.05, 0.1],
            Task::Hopper => [0.026, 0.052],
            Task::HalfCheetah => [0.068, 0.14],
            Task::Swimmer => [0.09, 0.18],
            Task::Humanoid => [0.063, 0.13],
            Task::InvertedPendulum => [0.042, 0.085],
            Task::InvertedDoublePendulum => [0.037, 0.073],
            Task::Reacher => [0.057, 0.11],
            Task::Pusher => [0.035, 0.07],
        }
    }
}

/// Body ids a task reads, resolved once at construction.
#[derive(Debug, Clone, Copy, Default)]
pub struct Ids {
    a: usize,
    b: usize,
    c: usize,
}

impl Ids {
    pub fn resolve(task: Task, body: &dyn Fn(&str) -> Result<usize>) -> Result<Ids> {
        Ok(match task {
            // Ant-v5: main_body = 1 (the torso).
            Task::Ant => Ids {
                a: 1,
                ..Ids::default()
            },
            Task::Reacher => Ids {
                a: body("fingertip")?,
                b: body("target")?,
                c: 0,
            },
            Task::Pusher => Ids {
                a: body("tips_arm")?,
                b: body("object")?,
                c: body("goal")?,
            },
            _ => Ids::default(),
        })
    }
}

pub fn obs_dim(task: Task, nq: usize, nv: usize, nbody: usize) -> usize {
    match task {
        Task::Walker2d | Task::Hopper | Task::HalfCheetah => nq - 1 + nv,
        Task::Swimmer => nq - 2 + nv,
        Task::Ant => nq - 2 + nv + 6 * (nbody - 1),
        Task::Humanoid => nq - 2 + nv + 16 * (nbody - 1) + (nv - 6) + 6 * (nbody - 1),
        Task::InvertedPendulum => nq + nv,
        Task::InvertedDoublePendulum => 9,
        Task::Reacher => 10,
        Task::Pusher => 23,
    }
}

fn clip(v: f64, lo: f64, hi: f64) -> f64 {
    // np.clip semantics (max then min); NaN propagates.
    v.max(lo).min(hi)
}

fn sum_sq(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum()
}

fn norm3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Humanoid-v5 `mass_center`: Σ mass_b · xipos_b / Σ mass_b (x, y), world body included.
fn mass_center(model: &MjModel, data: &Data) -> [f64; 2] {
    let mass = model.body_mass();
    let xipos = data.xipos();
    let mut num = [0.0; 2];
    for (m, p) in mass.iter().zip(xipos) {
        num[0] += m * p[0];
        num[1] += m * p[1];
    }
    let denom: f64 = mass.iter().sum();
    [num[0] / denom, num[1] / denom]
}

/// The (x, y) whose change over a step gives the task's forward velocity.
pub fn position(task: Task, ids: &Ids, model: &MjModel, data: &Data) -> [f64; 2] {
    match task {
        Task::Walker2d | Task::Hopper | Task::HalfCheetah => [data.qpos()[0], 0.0],
        Task::Swimmer => [data.qpos()[0], data.qpos()[1]],
        Task::Ant => {
            let p = data.xpos()[ids.a];
            [p[0], p[1]]
        }
        Task::Humanoid => mass_center(model, data),
        _ => [0.0, 0.0],
    }
}

pub fn observe(task: Task, ids: &Ids, _model: &MjModel, data: &Data) -> Vec<f64> {
    let qpos = data.qpos();
    let qvel = data.qvel();
    let mut o = Vec::new();
    match task {
        Task::Walker2d | Task::Hopper => {
            o.extend_from_slice(&qpos[1..]);
            o.extend(qvel.iter().map(|&v| clip(v, -10.0, 10.0)));
        }
        Task::HalfCheetah => {
            o.extend_from_slice(&qpos[1..]);
            o.extend_from_slice(qvel);
        }
        Task::Swimmer => {
            o.extend_from_slice(&qpos[2..]);
            o.extend_from_slice(qvel);
        }
        Task::Ant => {
            o.extend_from_slice(&qpos[2..]);
            o.extend_from_slice(qvel);
            for f in &data.cfrc_ext()[1..] {
                o.extend(f.iter().map(|&v| clip(v, -1.0, 1.0)));
            }
        }
        Task::Humanoid => {
            o.extend_from_slice(&qpos[2..]);
            o.extend_from_slice(qvel);
            data.cinert()[1..]
                .iter()
                .for_each(|c| o.extend_from_slice(c));
            data.cvel()[1..].iter().for_each(|c| o.extend_from_slice(c));
            o.extend_from_slice(&data.qfrc_actuator()[6..]);
            data.cfrc_ext()[1..]
                .iter()
                .for_each(|c| o.extend_from_slice(c));
        }
        Task::InvertedPendulum => {
            o.extend_from_slice(qpos);
            o.extend_from_slice(qvel);
        }
        Task::InvertedDoublePendulum => {
            o.push(qpos[0]);
            o.extend(qpos[1..].iter().map(|v| v.sin()));
            o.extend(qpos[1..].iter().map(|v| v.cos()));
            o.extend(qvel.iter().map(|&v| clip(v, -10.0, 10.0)));
            o.push(clip(data.qfrc_constraint()[0], -10.0, 10.0));
        }
        Task::Reacher => {
            o.extend(qpos[..2].iter().map(|v| v.cos()));
            o.extend(qpos[..2].iter().map(|v| v.sin()));
            o.extend_from_slice(&qpos[2..]);
            o.extend_from_slice(&qvel[..2]);
            let (f, t) = (data.xpos()[ids.a], data.xpos()[ids.b]);
            o.push(f[0] - t[0]);
            o.push(f[1] - t[1]);
        }
        Task::Pusher => {
            o.extend_from_slice(&qpos[..7]);
            o.extend_from_slice(&qvel[..7]);
            for id in [ids.a, ids.b, ids.c] {
                o.extend_from_slice(&data.xpos()[id]);
            }
        }
    }
    o
}

/// Walker2d-v5 / Hopper-v5 `is_healthy` (strict inequalities, as in the Python source).
fn healthy(task: Task, qpos: &[f64], qvel: &[f64]) -> bool {
    let (z, angle) = (qpos[1], qpos[2]);
    match task {
        Task::Walker2d => 0.8 < z && z < 2.0 && -1.0 < angle && angle < 1.0,
        Task::Hopper => {
            let state_ok = qpos[2..]
                .iter()
                .chain(qvel)
                .all(|&s| -100.0 < s && s < 100.0);
            state_ok && 0.7 < z && z < f64::INFINITY && -0.2 < angle && angle < 0.2
        }
        _ => true,
    }
}

/// Reward and `terminated` of one step, after the physics. `velocity` is the change of
/// [`position`] over the step divided by dt; `action` is the action as passed to `step_raw`.
pub fn reward(
    task: Task,
    ids: &Ids,
    _model: &MjModel,
    data: &Data,
    obs: &[f64],
    velocity: [f64; 2],
    action: &[f64],
) -> (f64, bool) {
    let qpos = data.qpos();
    let qvel = data.qvel();
    match task {
        Task::Walker2d | Task::Hopper => {
            let ok = healthy(task, qpos, qvel);
            let forward = velocity[0];
            let healthy_reward = if ok { 1.0 } else { 0.0 };
            let ctrl_cost = 1e-3 * sum_sq(action);
            ((forward + healthy_reward) - ctrl_cost, !ok)
        }
        Task::HalfCheetah => (velocity[0] - 0.1 * sum_sq(action), false),
        Task::Swimmer => (velocity[0] - 1e-4 * sum_sq(action), false),
        Task::Ant => {
            let z = qpos[2];
            let ok = qpos.iter().chain(qvel).all(|v| v.is_finite()) && (0.2..=1.0).contains(&z);
            let healthy_reward = if ok { 1.0 } else { 0.0 };
            let ctrl_cost = 0.5 * sum_sq(action);
            let contact: f64 = data
                .cfrc_ext()
                .iter()
                .flatten()
                .map(|&v| {
                    let c = clip(v, -1.0, 1.0);
                    c * c
                })
                .sum();
            let contact_cost = 5e-4 * contact;
            (
                (velocity[0] + healthy_reward) - (ctrl_cost + contact_cost),
                !ok,
            )
        }
        Task::Humanoid => {
            let z = qpos[2];
            let ok = 1.0 < z && z < 2.0;
            let forward = 1.25 * velocity[0];
            let healthy_reward = if ok { 5.0 } else { 0.0 };
            // Humanoid-v5 charges data.ctrl (the action as written, before MuJoCo's clamping).
            let ctrl_cost = 0.1 * sum_sq(data.ctrl());
            let raw: f64 = data.cfrc_ext().iter().flatten().map(|v| v * v).sum();
            let contact_cost = (5e-7 * raw).min(10.0);
            ((forward + healthy_reward) - (ctrl_cost + contact_cost), !ok)
        }
        Task::InvertedPendulum => {
            let terminated = !obs.iter().all(|v| v.is_finite()) || obs[1].abs() > 0.2;
            (if terminated { 0.0 } else { 1.0 }, terminated)
        }
        Task::InvertedDoublePendulum => {
            let tip = data.site_xpos()[0];
            let (x, y) = (tip[0], tip[2]);
            let terminated = y <= 1.0;
            let (v1, v2) = (qvel[1], qvel[2]);
            let dist_penalty = 0.01 * x * x + (y - 2.0) * (y - 2.0);
            let vel_penalty = 1e-3 * v1 * v1 + 5e-3 * v2 * v2;
            let alive = if terminated { 0.0 } else { 10.0 };
            (alive - dist_penalty - vel_penalty, terminated)
        }
        Task::Reacher => {
            let d = norm3(&data.xpos()[ids.a], &data.xpos()[ids.b]);
            (-d + -sum_sq(action), false)
        }
        Task::Pusher => {
            let (tips, object, goal) = (data.xpos()[ids.a], data.xpos()[ids.b], data.xpos()[ids.c]);
            let near = -norm3(&object, &tips) * 0.5;
            let dist = -norm3(&object, &goal);
            let ctrl = -sum_sq(action) * 0.1;
            (dist + ctrl + near, false)
        }
    }
}

fn uniform(rng: &mut ChaCha12Rng, lo: f64, hi: f64) -> f64 {
    Uniform::new(lo, hi).expect("lo < hi").sample(rng)
}

fn normal(rng: &mut ChaCha12Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// The task's `reset_model` noise around Gymnasium's `init_qpos` / `init_qvel`.
pub fn reset_state(
    task: Task,
    init_qpos: &[f64],
    init_qvel: &[f64],
    rng: &mut ChaCha12Rng,
) -> (Vec<f64>, Vec<f64>) {
    let mut qpos = init_qpos.to_vec();
    let mut qvel = init_qvel.to_vec();
    let add_uniform = |v: &mut [f64], s: f64, rng: &mut ChaCha12Rng| {
        v.iter_mut().for_each(|x| *x += uniform(rng, -s, s))
    };
    let add_normal = |v: &mut [f64], s: f64, rng: &mut ChaCha12Rng| {
        v.iter_mut().for_each(|x| *x += s * normal(rng))
    };
    match task {
        Task::Walker2d | Task::Hopper => {
            add_uniform(&mut qpos, 5e-3, rng);
            add_uniform(&mut qvel, 5e-3, rng);
        }
        Task::Swimmer => {
            add_uniform(&mut qpos, 0.1, rng);
            add_uniform(&mut qvel, 0.1, rng);
        }
        Task::Humanoid => {
            add_uniform(&mut qpos, 0.01, rng);
            add_uniform(&mut qvel, 0.01, rng);
        }
        Task::InvertedPendulum => {
            add_uniform(&mut qpos, 0.01, rng);
            add_uniform(&mut qvel, 0.01, rng);
        }
        Task::HalfCheetah | Task::Ant | Task::InvertedDoublePendulum => {
            add_uniform(&mut qpos, 0.1, rng);
            add_normal(&mut qvel, 0.1, rng);
        }
        Task::Reacher => {
            add_uniform(&mut qpos, 0.1, rng);
            let goal = loop {
                let g = [uniform(rng, -0.2, 0.2), uniform(rng, -0.2, 0.2)];
                if (g[0] * g[0] + g[1] * g[1]).sqrt() < 0.2 {
                    break g;
                }
            };
            let n = qpos.len();
            qpos[n - 2..].copy_from_slice(&goal);
            add_uniform(&mut qvel, 0.005, rng);
            let m = qvel.len();
            qvel[m - 2..].fill(0.0);
        }
        Task::Pusher => {
            let cylinder = loop {
                let c = [uniform(rng, -0.3, 0.0), uniform(rng, -0.2, 0.2)];
                if (c[0] * c[0] + c[1] * c[1]).sqrt() > 0.17 {
                    break c;
                }
            };
            let n = qpos.len();
            qpos[n - 4..n - 2].copy_from_slice(&cylinder);
            qpos[n - 2..].fill(0.0);
            add_uniform(&mut qvel, 0.005, rng);
            let m = qvel.len();
            qvel[m - 4..].fill(0.0);
        }
    }
    (qpos, qvel)
}

/// `smode rollout --env` takes a MuJoCo task only: its own name list and error line.
impl Kind for Task {
    const WHAT: &'static str = "MuJoCo env";

    fn all() -> &'static [Task] {
        // No wildcard: a new variant fails to compile here until `Task::ALL` lists it too.
        match Task::Walker2d {
            Task::Walker2d | Task::Hopper | Task::HalfCheetah | Task::Swimmer | Task::Ant => {}
            Task::Humanoid | Task::InvertedPendulum | Task::InvertedDoublePendulum => {}
            Task::Reacher | Task::Pusher => {}
        }
        &Task::ALL
    }

    fn name(self) -> &'static str {
        Task::name(self)
    }

    fn aliases(self) -> &'static [&'static str] {
        self.gym_aliases()
    }
}

crate::impl_kind!(Task);
