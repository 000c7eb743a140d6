//! Open-loop replay of an action sequence on a MuJoCo task (the `smode rollout` command).
//!
//! Inputs:
//! * init state JSON `{"qpos": [...], "qvel": [...]}` with the model's nq / nv values; the env
//!   starts from it exactly as Gymnasium's reset does (`mj_resetData`, write state, `mj_forward`);
//! * actions CSV, no header, one row per step, act_dim columns in the task's own units
//!   (ctrlrange, as Gymnasium's `step` takes them).
//!
//! Output CSV: header `step,reward,terminated,truncated,obs_0,...,obs_{n-1}`, one row per applied
//! action; `step` is the 0-based index of the action row, the flags are 0/1, floats are written in
//! shortest round-trip form. The replay stops after the first step with `terminated = 1`
//! (`truncated` only reports that the Gymnasium time limit has been reached).

use std::fmt::Write as _;
use std::path::Path;

use serde::Deserialize;

use super::{MjEnv, Task};
use crate::{Error, Result};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InitState {
    qpos: Vec<f64>,
    qvel: Vec<f64>,
}

fn read_text(path: &Path, what: &str) -> Result<String> {
    std::fs::read_to_string(path)
        .map_err(|e| Error::config(format!("{what} {}: cannot read: {e}", path.display())))
}

fn check_vec(path: &Path, field: &str, v: &[f64], want: usize, env: &str) -> Result<()> {
    if v.len() != want {
        return Err(Error::config(format!(
            "init state {}: '{field}' has {} values, {env} needs {want}",
            path.display(),
            v.len()
        )));
    }
    Ok(())
}

/// Read the actions CSV: every row must hold exactly `act_dim` finite numbers.
fn read_actions(path: &Path, act_dim: usize) -> Result<Vec<Vec<f64>>> {
    let text = read_text(path, "actions CSV")?;
    let bad = |row: usize, msg: String| {
        Error::config(format!("actions CSV {}: row {row}: {msg}", path.display()))
    };
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut actions = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let row = i + 1;
        let rec = rec.map_err(|e| bad(row, format!("not valid CSV: {e}")))?;
        if rec.len() != act_dim {
            return Err(bad(
                row,
                format!("has {} columns, expected {act_dim}", rec.len()),
            ));
        }
        let mut a = Vec::with_capacity(act_dim);
        for (j, field) in rec.iter().enumerate() {
            let col = j + 1;
            let v: f64 = field
                .parse()
                .map_err(|_| bad(row, format!("column {col}: '{field}' is not a number")))?;
            if !v.is_finite() {
                return Err(bad(row, format!("column {col}: '{field}' is not finite")));
            }
            a.push(v);
        }
        actions.push(a);
    }
    if actions.is_empty() {
        return Err(Error::config(format!(
            "actions CSV {}: no action rows",
            path.display()
        )));
    }
    Ok(actions)
}

/// The first columns of a trace's header: an existing file that starts otherwise is not a
/// trace, and `smode rollout` refuses to replace it.
pub const TRACE_HEADER: &str = "step,reward,terminated,truncated";

/// Replay `actions_csv` from `init_state_json` on `task` and write `out_csv`.
/// Returns the number of steps written.
pub fn rollout(
    task: Task,
    init_state_json: &Path,
    actions_csv: &Path,
    out_csv: &Path,
) -> Result<usize> {
    let mut env = MjEnv::new(task)?;
    let name = task.name();

    let text = read_text(init_state_json, "init state")?;
    let init: InitState = serde_json::from_str(&text).map_err(|e| {
        // JSON has no NaN or Infinity: serde_json only says "expected value" at the token.
        let hint = if ["NaN", "Infinity", "nan", "inf"].iter().any(|t| text.contains(t)) {
            " (JSON has no NaN or Infinity; every value must be a finite number)"
        } else {
            ""
        };
        Error::config(format!(
            "init state {}: expected {{\"qpos\": [...], \"qvel\": [...]}} with finite numbers: {e}{hint}",
            init_state_json.display()
        ))
    })?;
    check_vec(init_state_json, "qpos", &init.qpos, env.nq(), name)?;
    check_vec(init_state_json, "qvel", &init.qvel, env.nv(), name)?;
    for (field, v) in [("qpos", &init.qpos), ("qvel", &init.qvel)] {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::config(format!(
                "init state {}: {field}[{i}] is not finite",
                init_state_json.display()
            )));
        }
    }
    let act_dim = env.ctrl_range().0.len();
    let actions = read_actions(actions_csv, act_dim)?;

    env.set_state(&init.qpos, &init.qvel)?;
    let obs_dim = crate::envs::env::Env::obs_dim(&env);
    let mut out = String::from(TRACE_HEADER);
    for k in 0..obs_dim {
        let _ = write!(out, ",obs_{k}");
    }
    out.push('\n');
    let mut n = 0;
    for (i, a) in actions.iter().enumerate() {
        let faults = env.faults();
        let s = env.step_raw(a)?;
        // MjEnv ends a faulted episode with zeroed observations, which suits training; a replay
        // meant to match Gymnasium step for step would write a trace that no simulator produced.
        if env.faults() != faults {
            return Err(Error::Physics {
                env: name.to_string(),
                msg: format!(
                    "the simulation went unstable at actions CSV {} row {} (NaN, inf or huge \
                     values in the state, or a MuJoCo warning); no trace written: check the \
                     init state and the actions",
                    actions_csv.display(),
                    i + 1
                ),
            });
        }
        let _ = write!(
            out,
            "{i},{},{},{}",
            s.reward,
            u8::from(s.terminated),
            u8::from(s.truncated)
        );
        for o in &s.obs {
            let _ = write!(out, ",{o}");
        }
        out.push('\n');
        n += 1;
        if s.terminated {
            break;
        }
    }
    crate::rundir::write_atomic(out_csv, out.as_bytes())?;
    Ok(n)
}
