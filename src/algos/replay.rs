//! A preallocated ring buffer of transitions in flat f32 columns (no per-transition tensors).

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use rand::Rng;
use rand_chacha::ChaCha12Rng;

pub struct Replay {
    cap: usize,
    len: usize,
    next: usize,
    obs_dim: usize,
    act_dim: usize,
    state_dim: usize,
    obs: Vec<f32>,
    state: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
}

pub struct Batch {
    pub obs: Tensor,
    /// True env state (model-based algorithms).
    pub state: Tensor,
    pub act: Tensor,
    pub rew: Tensor,
    pub next_obs: Tensor,
    /// 1.0 for a terminal transition (never for a time-limit truncation).
    pub done: Tensor,
}

impl Replay {
    pub fn new(cap: usize, obs_dim: usize, act_dim: usize, state_dim: usize) -> Self {
        Replay {
            cap,
            len: 0,
            next: 0,
            obs_dim,
            act_dim,
            state_dim,
            obs: vec![0.0; cap * obs_dim],
            state: vec![0.0; cap * state_dim],
            act: vec![0.0; cap * act_dim],
            rew: vec![0.0; cap],
            next_obs: vec![0.0; cap * obs_dim],
            done: vec![0.0; cap],
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn push(
        &mut self,
        obs: &[f64],
        state: &[f64],
        act: &[f64],
        rew: f64,
        next_obs: &[f64],
        done: bool,
    ) {
        let i = self.next;
        let put = |dst: &mut [f32], src: &[f64], d: usize| {
            for (k, v) in src.iter().enumerate() {
                dst[i * d + k] = *v as f32;
            }
        };
        put(&mut self.obs, obs, self.obs_dim);
        put(&mut self.state, state, self.state_dim);
        put(&mut self.act, act, self.act_dim);
        put(&mut self.next_obs, next_obs, self.obs_dim);
        self.rew[i] = rew as f32;
        self.done[i] = if done { 1.0 } else { 0.0 };
        self.next = (self.next + 1) % self.cap;
        self.len = (self.len + 1).min(self.cap);
    }

    /// Bytes a saved buffer takes when full (what `--save-buffer` writes at most).
    pub fn bytes_at_capacity(&self) -> u64 {
        (self.cap * (2 * self.obs_dim + self.state_dim + self.act_dim + 2) * 4) as u64
    }

    /// The filled part of every column, for a checkpoint; plus (len, next) for the metadata.
    pub fn to_tensors(&self) -> candle_core::Result<(HashMap<String, Tensor>, usize, usize)> {
        let n = self.len;
        let col = |src: &[f32], d: usize| Tensor::from_slice(&src[..n * d], (n, d), &Device::Cpu);
        let mut m = HashMap::new();
        m.insert("replay.obs".to_string(), col(&self.obs, self.obs_dim)?);
        m.insert(
            "replay.state".to_string(),
            col(&self.state, self.state_dim)?,
        );
        m.insert("replay.act".to_string(), col(&self.act, self.act_dim)?);
        m.insert("replay.rew".to_string(), col(&self.rew, 1)?);
        m.insert(
            "replay.next_obs".to_string(),
            col(&self.next_obs, self.obs_dim)?,
        );
        m.insert("replay.done".to_string(), col(&self.done, 1)?);
        Ok((m, self.len, self.next))
    }

    /// Inverse of [`Replay::to_tensors`] into a buffer of the same capacity and sizes.
    pub fn restore(
        &mut self,
        t: &HashMap<String, Tensor>,
        len: usize,
        next: usize,
    ) -> std::result::Result<(), String> {
        if len > self.cap || next >= self.cap.max(1) || (len < self.cap && next != len) {
            return Err(format!(
                "saved replay buffer has len {len}, next {next}; this run's capacity is {}",
                self.cap
            ));
        }
        let cols: [(&str, usize, &mut Vec<f32>); 6] = [
            ("replay.obs", self.obs_dim, &mut self.obs),
            ("replay.state", self.state_dim, &mut self.state),
            ("replay.act", self.act_dim, &mut self.act),
            ("replay.rew", 1, &mut self.rew),
            ("replay.next_obs", self.obs_dim, &mut self.next_obs),
            ("replay.done", 1, &mut self.done),
        ];
        for (name, d, dst) in cols {
            let x = t
                .get(name)
                .ok_or_else(|| format!("saved replay buffer lacks {name}"))?;
            if x.dims() != [len, d] {
                return Err(format!(
                    "saved replay buffer {name} has shape {:?}, expected [{len}, {d}]",
                    x.dims()
                ));
            }
            let v = x
                .flatten_all()
                .and_then(|x| x.to_vec1::<f32>())
                .map_err(|e| e.to_string())?;
            dst[..len * d].copy_from_slice(&v);
        }
        self.len = len;
        self.next = next;
        Ok(())
    }

    pub fn sample(&self, n: usize, rng: &mut ChaCha12Rng) -> candle_core::Result<Batch> {
        let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..self.len)).collect();
        let gather = |src: &[f32], d: usize| -> candle_core::Result<Tensor> {
            let mut out = Vec::with_capacity(n * d);
            for &i in &idx {
                out.extend_from_slice(&src[i * d..(i + 1) * d]);
            }
            Tensor::from_vec(out, (n, d), &Device::Cpu)
        };
        Ok(Batch {
            obs: gather(&self.obs, self.obs_dim)?,
            state: gather(&self.state, self.state_dim)?,
            act: gather(&self.act, self.act_dim)?,
            rew: gather(&self.rew, 1)?.squeeze(1)?,
            next_obs: gather(&self.next_obs, self.obs_dim)?,
            done: gather(&self.done, 1)?.squeeze(1)?,
        })
    }
}
