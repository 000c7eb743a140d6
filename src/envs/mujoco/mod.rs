//! MuJoCo tasks through mujoco-rs, step for step the same as Gymnasium 1.4.0's v5 environments.
//!
//! Ground truth: Gymnasium 1.4.0 `gymnasium/envs/mujoco/mujoco_env.py` (the shared core: frame
//! skip, `mj_rnePostConstraint` after the frame loop, `set_state` = write qpos/qvel + `mj_forward`,
//! `reset` = `mj_resetData` + the task's `reset_model`) and one `*_v5.py` file per task (see
//! [`tasks`]). Episode limits are the `max_episode_steps` of `gymnasium/envs/__init__.py`; as with
//! Gymnasium's `TimeLimit` wrapper, `truncated` is set on the step that reaches the limit.
//!
//! Actions: [`Env::step`] takes the agent's action in [-1, 1]^act_dim, clips it and maps it
//! affinely onto the actuators' `ctrlrange`; [`MjEnv::step_raw`] takes an action in the task's own
//! units, exactly as Gymnasium's `step` does (MuJoCo clamps the control to `ctrlrange`, the
//! control cost uses the action as given).
//!
//! Physics faults (NaN/inf in qpos, qvel or the observation, or any MuJoCo warning raised during
//! the step, e.g. the "bad QACC" auto-reset) end the episode: the step returns `terminated = true`,
//! non-finite observation entries and rewards are replaced by 0, and [`MjEnv::faults`] counts it.

pub mod rollout;
pub mod tasks;

use std::path::PathBuf;
use std::sync::Arc;

use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};
use rand_chacha::ChaCha12Rng;

use super::env::{Env, Step, bad_snapshot};
use crate::{Error, Result};

pub use tasks::Task;

/// Directory with Gymnasium's model XMLs: `$SMODE_ASSETS_DIR` at run time if set, else the
/// directory `tools/setup.sh` provisions (baked in at build time).
pub fn assets_dir() -> PathBuf {
    match std::env::var_os("SMODE_ASSETS_DIR") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(env!("SMODE_ASSETS_DIR")),
    }
}

/// A Gymnasium v5 MuJoCo task.
pub struct MjEnv {
    task: Task,
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    ids: tasks::Ids,
    nq: usize,
    nv: usize,
    nu: usize,
    ctrl_low: Vec<f64>,
    ctrl_high: Vec<f64>,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    dt: f64,
    t: usize,
    faults: u64,
    /// The task's position (x, y) as `step` last left the data: the next step's "before".
    /// Gymnasium reads it from the data at the start of each step; caching it is the same value
    /// (nothing touches the data between steps) and lets a restored snapshot reproduce it
    /// without the previous step's stale kinematics.
    position: [f64; 2],
}

impl MjEnv {
    /// Load the task's XML from [`assets_dir`].
    pub fn new(task: Task) -> Result<Self> {
        Self::with_model(task, Self::load_model(task)?)
    }

    /// The task's compiled model, to share between several environments (each then has only
    /// its own `MjData`: `--num-envs`).
    pub fn load_model(task: Task) -> Result<Arc<MjModel>> {
        let dir = assets_dir();
        let path = dir.join(task.xml());
        if !path.is_file() {
            return Err(Error::config(format!(
                "MuJoCo model {} not found (assets dir {}); run tools/setup.sh or set SMODE_ASSETS_DIR",
                path.display(),
                dir.display()
            )));
        }
        let model = MjModel::from_xml(&path).map_err(|e| {
            Error::config(format!(
                "cannot load MuJoCo model {}: {e:?}",
                path.display()
            ))
        })?;
        Ok(Arc::new(model))
    }

    /// An environment on an already loaded model of `task`.
    pub fn with_model(task: Task, model: Arc<MjModel>) -> Result<Self> {
        let path = assets_dir().join(task.xml());
        let nq = model.nq() as usize;
        let nv = model.nv() as usize;
        let nu = model.nu() as usize;
        let (ctrl_low, ctrl_high): (Vec<f64>, Vec<f64>) = model
            .actuator_ctrlrange()
            .iter()
            .map(|r| (r[0], r[1]))
            .unzip();
        let ids = tasks::Ids::resolve(task, &|name| {
            model
                .name_to_id(MjtObjBase::mjOBJ_BODY, name)
                .ok_or_else(|| {
                    Error::config(format!(
                        "MuJoCo model {} has no body '{name}'",
                        path.display()
                    ))
                })
        })?;
        let dt = model.opt().timestep * task.frame_skip() as f64;
        let mut data = MjData::new(model.clone());
        // Gymnasium's init_qpos / init_qvel: the data right after mj_makeData (qpos0, zeros).
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        data.forward();
        Ok(MjEnv {
            task,
            model,
            data,
            ids,
            nq,
            nv,
            nu,
            ctrl_low,
            ctrl_high,
            init_qpos,
            init_qvel,
            dt,
            t: 0,
            faults: 0,
            position: [0.0; 2],
        })
    }

    pub fn task(&self) -> Task {
        self.task
    }

    pub fn nq(&self) -> usize {
        self.nq
    }

    pub fn nv(&self) -> usize {
        self.nv
    }

    /// Control period: timestep × frame_skip.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The actuators' ctrlrange (the units of [`MjEnv::step_raw`]).
    pub fn ctrl_range(&self) -> (&[f64], &[f64]) {
        (&self.ctrl_low, &self.ctrl_high)
    }

    /// Number of steps that ended in a physics fault since construction.
    pub fn faults(&self) -> u64 {
        self.faults
    }

    pub fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }

    pub fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    /// The observation of the current state (what reset / step return).
    pub fn observe(&self) -> Vec<f64> {
        tasks::observe(self.task, &self.ids, &self.model, &self.data)
    }

    /// Gymnasium's reset from a given state: `mj_resetData`, write qpos/qvel, `mj_forward`, and
    /// restart the episode clock. Lengths must match nq / nv; values must be finite.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<()> {
        let name = self.task.name();
        if qpos.len() != self.nq || qvel.len() != self.nv {
            return Err(Error::config(format!(
                "{name}: state needs {} qpos and {} qvel values, got {} and {}",
                self.nq,
                self.nv,
                qpos.len(),
                qvel.len()
            )));
        }
        if let Some(i) = qpos.iter().position(|v| !v.is_finite()) {
            return Err(Error::config(format!(
                "{name}: qpos[{i}] is not finite ({})",
                qpos[i]
            )));
        }
        if let Some(i) = qvel.iter().position(|v| !v.is_finite()) {
            return Err(Error::config(format!(
                "{name}: qvel[{i}] is not finite ({})",
                qvel[i]
            )));
        }
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        self.t = 0;
        self.position = tasks::position(self.task, &self.ids, &self.model, &self.data);
        Ok(())
    }

    /// One Gymnasium `step` with the action in the task's own units (ctrlrange).
    pub fn step_raw(&mut self, ctrl: &[f64]) -> Result<Step> {
        if ctrl.len() != self.nu {
            return Err(Error::config(format!(
                "{}: action needs {} values, got {}",
                self.task.name(),
                self.nu,
                ctrl.len()
            )));
        }
        if let Some(i) = ctrl.iter().position(|v| !v.is_finite()) {
            return Err(Error::Physics {
                env: self.task.name().into(),
                msg: format!("non-finite action[{i}] = {}", ctrl[i]),
            });
        }
        let before = self.position;
        let warnings_before = self.warning_counts();
        let time_before = self.data.time();

        self.data.ctrl_mut().copy_from_slice(ctrl);
        for _ in 0..self.task.frame_skip() {
            self.data.step();
        }
        self.data.rne_post_constraint();
        self.t += 1;

        let after = tasks::position(self.task, &self.ids, &self.model, &self.data);
        self.position = after;
        let velocity = [
            (after[0] - before[0]) / self.dt,
            (after[1] - before[1]) / self.dt,
        ];
        let mut obs = self.observe();
        let (mut reward, mut terminated) = tasks::reward(
            self.task,
            &self.ids,
            &self.model,
            &self.data,
            &obs,
            velocity,
            ctrl,
        );
        let fault = self.warning_counts() != warnings_before
            || self.data.time() < time_before
            || self.data.qpos().iter().any(|v| !v.is_finite())
            || self.data.qvel().iter().any(|v| !v.is_finite())
            || obs.iter().any(|v| !v.is_finite())
            || !reward.is_finite();
        if fault {
            self.faults += 1;
            terminated = true;
            obs.iter_mut()
                .filter(|v| !v.is_finite())
                .for_each(|v| *v = 0.0);
            if !reward.is_finite() {
                reward = 0.0;
            }
        }
        Ok(Step {
            obs,
            reward,
            terminated,
            truncated: self.t >= self.task.max_steps(),
            fault,
        })
    }

    fn warning_counts(&self) -> Vec<i32> {
        self.data.warning().iter().map(|w| w.number).collect()
    }

    /// Map an agent action in [-1, 1] (clipped) onto the ctrlrange.
    pub fn scale_action(&self, action: &[f64]) -> Vec<f64> {
        action
            .iter()
            .zip(self.ctrl_low.iter().zip(&self.ctrl_high))
            .map(|(&a, (&lo, &hi))| lo + (a.clamp(-1.0, 1.0) + 1.0) * 0.5 * (hi - lo))
            .collect()
    }
}

impl Env for MjEnv {
    fn name(&self) -> &str {
        self.task.name()
    }
    fn obs_dim(&self) -> usize {
        tasks::obs_dim(self.task, self.nq, self.nv, self.model.nbody() as usize)
    }
    fn act_dim(&self) -> usize {
        self.nu
    }
    fn state_dim(&self) -> usize {
        self.nq + self.nv
    }
    fn max_steps(&self) -> usize {
        self.task.max_steps()
    }

    fn reset(&mut self, rng: &mut ChaCha12Rng) -> Vec<f64> {
        let (qpos, qvel) = tasks::reset_state(self.task, &self.init_qpos, &self.init_qvel, rng);
        // Lengths come from the model and the noise is finite, so this cannot fail.
        if let Err(e) = self.set_state(&qpos, &qvel) {
            unreachable!("reset state is valid by construction: {e}");
        }
        self.observe()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        if action.len() != self.nu {
            return Err(Error::config(format!(
                "{}: action needs {} values, got {}",
                self.task.name(),
                self.nu,
                action.len()
            )));
        }
        if let Some(i) = action.iter().position(|v| !v.is_finite()) {
            return Err(Error::Physics {
                env: self.task.name().into(),
                msg: format!("non-finite action[{i}] = {}", action[i]),
            });
        }
        let ctrl = self.scale_action(action);
        self.step_raw(&ctrl)
    }

    fn true_state(&self) -> Vec<f64> {
        let mut s = self.data.qpos().to_vec();
        s.extend_from_slice(self.data.qvel());
        s
    }

    /// qpos, qvel, act, qacc_warmstart (the constraint solver starts from it, so it must come
    /// back for bit-identical steps), ctrl, time, the episode clock and the cached position.
    fn snapshot(&self) -> Vec<f64> {
        let d = &self.data;
        let mut s = Vec::new();
        for part in [d.qpos(), d.qvel(), d.act(), d.qacc_warmstart(), d.ctrl()] {
            s.extend_from_slice(part);
        }
        s.extend_from_slice(&[d.time(), self.t as f64, self.position[0], self.position[1]]);
        s
    }

    fn restore(&mut self, snap: &[f64]) -> Result<()> {
        let na = self.data.act().len();
        let want = self.nq + 2 * self.nv + na + self.nu + 4;
        if snap.len() != want {
            return Err(bad_snapshot(self.task.name(), want, snap.len()));
        }
        if let Some(i) = snap.iter().position(|v| !v.is_finite()) {
            return Err(Error::config(format!(
                "resume state: {} snapshot value {i} is not finite",
                self.task.name()
            )));
        }
        let (qpos, rest) = snap.split_at(self.nq);
        let (qvel, rest) = rest.split_at(self.nv);
        let (act, rest) = rest.split_at(na);
        let (warm, rest) = rest.split_at(self.nv);
        let (ctrl, rest) = rest.split_at(self.nu);
        self.data.reset();
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.act_mut().copy_from_slice(act);
        self.data.ctrl_mut().copy_from_slice(ctrl);
        // SAFETY: a plain field write on data this env owns exclusively.
        unsafe { self.data.ffi_mut().time = rest[0] };
        self.data.forward();
        // mj_forward leaves qacc_warmstart alone, but write it last so nothing can.
        self.data.qacc_warmstart_mut().copy_from_slice(warm);
        self.t = rest[1] as usize;
        self.position = [rest[2], rest[3]];
        Ok(())
    }
}
