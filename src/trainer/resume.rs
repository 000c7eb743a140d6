//! The loop's resume state: what `last.safetensors` holds beside the agent's tensors (metadata
//! key `resume`, JSON), how it is read back and checked, and the replay-buffer files that go
//! with it (`checkpoints/replay-<step>.safetensors`, with `--save-buffer`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::algos::replay::ReplayMeta;
use crate::algos::saved::RngState;
use crate::checkpoint::{self, Header, KERNELS_KEY, THREADS_KEY};
use crate::rundir::CHECKPOINT_DIR;
use crate::{Error, Result};

/// The format of [`ResumeState`] this smode writes and reads.
pub const VERSION: u32 = 1;

/// The loop's exact state at a checkpoint. Every field is required (`null` where a value may
/// be absent): a checkpoint missing one, or holding one this smode does not know, fails with
/// one line naming it instead of resuming from a zero.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResumeState {
    /// [`VERSION`].
    pub version: u32,
    /// Environment steps and gradient updates done.
    pub step: u64,
    pub updates: u64,
    /// The run's wall-clock seconds so far (the resumed clock continues from here).
    pub wall_s: f64,
    /// Best evaluation TAR so far (null before the first evaluation).
    #[serde(deserialize_with = "Option::deserialize")]
    pub best_tar: Option<f64>,
    /// The latest value of each update metric in progress.csv's column order (null: none yet).
    pub last_metrics: Vec<Option<f64>>,
    pub explore_rng: RngState,
    pub replay_rng: RngState,
    /// The agent's own state ([`crate::algos::offpolicy::OffPolicyAgent::extra_state`]),
    /// checked when the agent reads it.
    pub agent: Value,
    /// The environments' state ([`crate::algos::collect::Envs::save`]), checked likewise.
    pub envs: Value,
    /// The buffer's counters when [`replay_file`] holds the buffer (null: not saved).
    #[serde(deserialize_with = "Option::deserialize")]
    pub replay: Option<ReplayMeta>,
}

/// An interrupted run's `last.safetensors`: every tensor and the loop's state.
pub struct ResumePoint {
    pub path: PathBuf,
    /// Its [`KERNELS_KEY`] and [`THREADS_KEY`] entries (`None`: written before smode recorded
    /// them).
    pub kernels: Option<String>,
    pub threads: Option<String>,
    pub tensors: HashMap<String, Tensor>,
    pub state: ResumeState,
}

/// Where an interrupted run stands: the step its last checkpoint holds, and the matrix-kernel
/// families and thread counts that trained it up to there (`None` for a checkpoint written
/// before smode recorded them).
#[derive(Debug, Clone, PartialEq)]
pub struct Continuation {
    pub step: u64,
    pub kernels: Option<String>,
    pub threads: Option<String>,
}

/// Where the run in `dir` continues from, checked without loading its tensors: its last
/// checkpoint exists, is intact, and is before the budget `steps`. `smode train --resume` asks
/// this before it rewrites the run's config; [`read`] asks it again.
pub fn continuable(dir: &Path, steps: u64) -> Result<Continuation> {
    let path = dir.join(CHECKPOINT_DIR).join("last.safetensors");
    if !path.is_file() {
        return Err(Error::config(format!(
            "{} is missing: the run stopped before its first checkpoint; start it again without --resume",
            path.display()
        )));
    }
    let meta = checkpoint::verify(&path)?;
    let at: u64 = meta.get("step").and_then(|s| s.parse().ok()).unwrap_or(0);
    if at >= steps {
        return Err(Error::config(format!(
            "the run already reached step {at} of {steps}; pass a larger --steps to train further"
        )));
    }
    Ok(Continuation {
        step: at,
        kernels: meta.get(KERNELS_KEY).cloned(),
        threads: meta.get(THREADS_KEY).cloned(),
    })
}

/// Read the resume point of the run in `dir`, checked against this run: the same task, net,
/// algorithm and sizes (`header`), and a step before the budget `steps` ([`continuable`]).
pub fn read(dir: &Path, header: &Header, steps: u64) -> Result<ResumePoint> {
    continuable(dir, steps)?;
    let path = dir.join(CHECKPOINT_DIR).join("last.safetensors");
    let loaded = checkpoint::load(&path)?;
    checkpoint::check_header(
        &path,
        &loaded.meta,
        &[
            ("env", header.env.clone()),
            ("net", header.net.clone()),
            ("algo", header.algo.clone()),
            ("obs_dim", header.obs_dim.to_string()),
            ("act_dim", header.act_dim.to_string()),
        ],
    )?;
    let bad = |msg: String| Error::Checkpoint {
        path: path.clone(),
        msg,
    };
    let text = loaded.meta.get("resume").ok_or_else(|| {
        bad("holds no resume state (written by an smode without resume); it can be evaluated but not continued".into())
    })?;
    let state = parse(text).map_err(bad)?;
    Ok(ResumePoint {
        path: path.clone(),
        kernels: loaded.meta.get(KERNELS_KEY).cloned(),
        threads: loaded.meta.get(THREADS_KEY).cloned(),
        tensors: loaded.tensors,
        state,
    })
}

/// The resume state from its JSON: the version first (another format is refused as such), then
/// every field, a missing or unknown one named.
fn parse(text: &str) -> std::result::Result<ResumeState, String> {
    let v: Value =
        serde_json::from_str(text).map_err(|e| format!("resume state is not valid JSON: {e}"))?;
    match v.get("version").and_then(Value::as_u64) {
        Some(n) if n == u64::from(VERSION) => {}
        Some(n) => {
            return Err(format!(
                "resume state has format version {n}; this smode reads version {VERSION}"
            ));
        }
        None => return Err("resume state lacks its format version".into()),
    }
    serde_path_to_error::deserialize(&v).map_err(|e| match e.path().to_string() {
        p if p == "." => format!("resume state: {}", e.inner()),
        p => format!("resume state: {p}: {}", e.inner()),
    })
}

/// The replay buffer saved with the checkpoint at `step`, in the checkpoint directory.
pub fn replay_file(step: u64) -> String {
    format!("replay-{step}.safetensors")
}

/// Delete replay files other than the one `last.safetensors` names (best effort: a leftover
/// file is only disk space).
pub fn remove_stale_replays(ckpt_dir: &Path, keep: Option<u64>) {
    let keep = keep.map(replay_file);
    let Ok(entries) = std::fs::read_dir(ckpt_dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("replay-")
            && name.ends_with(".safetensors")
            && Some(&name) != keep.as_ref()
        {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha12Rng;

    fn state() -> Value {
        let rng = serde_json::to_value(RngState::of(&ChaCha12Rng::seed_from_u64(1))).unwrap();
        serde_json::json!({
            "version": 1, "step": 10, "updates": 3, "wall_s": 1.5, "best_tar": null,
            "last_metrics": [1.0, null], "explore_rng": rng, "replay_rng": rng,
            "agent": {}, "envs": {}, "replay": null,
        })
    }

    /// A complete state parses; a missing or unknown field, or another version, fails with a
    /// line naming it.
    #[test]
    fn missing_and_unknown_fields_are_named() {
        let s = parse(&state().to_string()).unwrap();
        assert_eq!((s.step, s.updates, s.best_tar), (10, 3, None));
        let mut v = state();
        v.as_object_mut().unwrap().remove("updates");
        let e = parse(&v.to_string()).unwrap_err();
        assert!(e.contains("missing field `updates`"), "{e}");
        let mut v = state();
        v.as_object_mut().unwrap().remove("best_tar");
        let e = parse(&v.to_string()).unwrap_err();
        assert!(e.contains("missing field `best_tar`"), "{e}");
        let mut v = state();
        v["explore_rng"].as_object_mut().unwrap().remove("stream");
        let e = parse(&v.to_string()).unwrap_err();
        assert!(e.contains("explore_rng: missing field `stream`"), "{e}");
        let mut v = state();
        v["updatez"] = 3.into();
        let e = parse(&v.to_string()).unwrap_err();
        assert!(e.contains("unknown field `updatez`"), "{e}");
        let mut v = state();
        v["version"] = 7.into();
        let e = parse(&v.to_string()).unwrap_err();
        assert!(e.contains("format version 7"), "{e}");
    }
}
