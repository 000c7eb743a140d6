//! `smode::envs::mujoco::rollout::rollout`: open-loop replay from a state file and an actions
//! CSV, and its typed, one-line errors for bad inputs.

use std::path::{Path, PathBuf};

use smode::Error;
use smode::envs::mujoco::rollout::rollout;
use smode::envs::mujoco::{MjEnv, Task};

/// Keep MuJoCo's default log handler from writing MUJOCO_LOG.TXT into the checkout. Every test
/// calls this before touching MuJoCo, so the global is set while no other thread uses MuJoCo.
fn quiet_mujoco() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        use mujoco_rs::prelude::{log_config, set_log_config};
        // SAFETY: `call_once` blocks every other test until this returns, and each test calls it
        // before any other MuJoCo call.
        unsafe { set_log_config(log_config().with_logto_file(false)) };
    });
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn init_json(qpos: &[f64], qvel: &[f64]) -> String {
    serde_json::json!({ "qpos": qpos, "qvel": qvel }).to_string()
}

fn config_err(r: smode::Result<usize>) -> String {
    match r {
        Err(Error::Config(msg)) => {
            assert!(!msg.contains('\n'), "one line: {msg}");
            msg
        }
        other => panic!("expected Error::Config, got {other:?}"),
    }
}

#[test]
fn replays_and_stops_after_termination() {
    quiet_mujoco();
    let dir = tempfile::tempdir().unwrap();
    let env = MjEnv::new(Task::Hopper).unwrap();
    let (qpos, qvel) = (env.qpos().to_vec(), env.qvel().to_vec());
    let init = write(dir.path(), "init.json", &init_json(&qpos, &qvel));
    // Full thrust on every joint: the hopper falls well within 200 steps.
    let rows: String = (0..200).map(|_| "1.0, -1.0, 1.0\n").collect();
    let actions = write(dir.path(), "actions.csv", &rows);
    let out = dir.path().join("out.csv");
    let n = rollout(Task::Hopper, &init, &actions, &out).unwrap();
    assert!(n > 0 && n < 200, "terminated early, got {n} rows");

    // Same thing through the env directly.
    let mut env = MjEnv::new(Task::Hopper).unwrap();
    env.set_state(&qpos, &qvel).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let want: Vec<String> = ["step", "reward", "terminated", "truncated"]
        .into_iter()
        .map(String::from)
        .chain((0..11).map(|k| format!("obs_{k}")))
        .collect();
    assert_eq!(header, want.join(","));
    let body: Vec<&str> = lines.collect();
    assert_eq!(body.len(), n);
    for (i, line) in body.iter().enumerate() {
        let s = env.step_raw(&[1.0, -1.0, 1.0]).unwrap();
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 4 + 11);
        assert_eq!(f[0], i.to_string());
        assert_eq!(f[1].parse::<f64>().unwrap(), s.reward);
        assert_eq!(f[2], if s.terminated { "1" } else { "0" });
        assert_eq!(f[3], "0");
        for (k, o) in s.obs.iter().enumerate() {
            assert_eq!(f[4 + k].parse::<f64>().unwrap(), *o);
        }
        assert_eq!(s.terminated, i + 1 == n);
    }
}

#[test]
fn bad_inputs_give_one_line_config_errors() {
    quiet_mujoco();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out.csv");
    let good_init = write(d, "init.json", &init_json(&[0.0; 3], &[0.0; 3]));
    let good_actions = write(d, "a.csv", "0.1\n-0.2\n");
    let env = Task::InvertedDoublePendulum;

    // Works with good files.
    assert_eq!(rollout(env, &good_init, &good_actions, &out).unwrap(), 2);

    let missing = d.join("nope.json");
    let m = config_err(rollout(env, &missing, &good_actions, &out));
    assert!(m.contains("nope.json") && m.contains("cannot read"), "{m}");

    let m = config_err(rollout(env, &good_init, &d.join("nope.csv"), &out));
    assert!(m.contains("nope.csv") && m.contains("cannot read"), "{m}");

    let short = write(d, "short.json", &init_json(&[0.0; 2], &[0.0; 3]));
    let m = config_err(rollout(env, &short, &good_actions, &out));
    assert!(
        m.contains("short.json") && m.contains("'qpos' has 2 values") && m.contains("3"),
        "{m}"
    );

    let longv = write(d, "longv.json", &init_json(&[0.0; 3], &[0.0; 4]));
    let m = config_err(rollout(env, &longv, &good_actions, &out));
    assert!(
        m.contains("longv.json") && m.contains("'qvel' has 4 values"),
        "{m}"
    );

    let nan_json = write(d, "nan.json", r#"{"qpos": [0, NaN, 0], "qvel": [0, 0, 0]}"#);
    let m = config_err(rollout(env, &nan_json, &good_actions, &out));
    assert!(m.contains("nan.json"), "{m}");

    let text_json = write(
        d,
        "text.json",
        r#"{"qpos": [0, "a", 0], "qvel": [0, 0, 0]}"#,
    );
    let m = config_err(rollout(env, &text_json, &good_actions, &out));
    assert!(m.contains("text.json"), "{m}");

    let wrong_cols = write(d, "cols.csv", "0.1\n0.2,0.3\n");
    let m = config_err(rollout(env, &good_init, &wrong_cols, &out));
    assert!(
        m.contains("cols.csv") && m.contains("row 2") && m.contains("2 columns"),
        "{m}"
    );

    let nan_csv = write(d, "nan.csv", "0.1\n0.0\nNaN\n");
    let m = config_err(rollout(env, &good_init, &nan_csv, &out));
    assert!(
        m.contains("nan.csv") && m.contains("row 3") && m.contains("not finite"),
        "{m}"
    );

    let word_csv = write(d, "word.csv", "0.1\nabc\n");
    let m = config_err(rollout(env, &good_init, &word_csv, &out));
    assert!(
        m.contains("word.csv") && m.contains("row 2") && m.contains("'abc' is not a number"),
        "{m}"
    );

    let empty_csv = write(d, "empty.csv", "");
    let m = config_err(rollout(env, &good_init, &empty_csv, &out));
    assert!(
        m.contains("empty.csv") && m.contains("no action rows"),
        "{m}"
    );
}
