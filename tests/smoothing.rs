//! The smoothing methods end to end: CAPS, Grad-CAPS, the training-mode action and
//! observation filters and LipsNet++ train and evaluate with `smode train` / `smode eval` on
//! LQR, vehicle-dlc and Walker2d under every algorithm that task runs, with their progress.csv
//! columns, and the deployment-only filters evaluate on each task; bad settings are one line,
//! exit 2, nothing written.

mod common;
use common::smode;

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn ok(o: &std::process::Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn header_and_last(path: &Path) -> (Vec<String>, Vec<String>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let last = lines
        .last()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    (header, last)
}

fn value(header: &[String], row: &[String], col: &str) -> f64 {
    let i = header
        .iter()
        .position(|h| h == col)
        .unwrap_or_else(|| panic!("no column {col} in {header:?}"));
    row[i].parse().unwrap()
}

const CAPS: [&str; 6] = [
    "--set",
    "caps.lambda_t=0.5",
    "--set",
    "caps.lambda_s=0.5",
    "--set",
    "caps.sigma=0.1",
];
const GRAD_CAPS: [&str; 4] = [
    "--set",
    "caps.lambda_t=1",
    "--set",
    "caps.temporal=grad_caps",
];
const FILTER: [&str; 4] = [
    "--set",
    "env_config.action_filter={beta: 0.6, in_obs: true}",
    "--set",
    "env_config.obs_filter={beta: 0.4}",
];

/// Per task: its short-run arguments and the algorithms to run it with.
fn tasks() -> Vec<(&'static str, Vec<String>, Vec<&'static str>)> {
    let small = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let infadp = small(&[
        "--steps",
        "400",
        "--set",
        "infadp.warmup_steps=100",
        "--set",
        "infadp.batch_size=16",
        "--set",
        "dsac.warmup_steps=100",
        "--set",
        "dsac.batch_size=16",
        "--set",
        "eval.interval=200",
        "--set",
        "eval.episodes=1",
    ]);
    let walker = root().join("scenarios/ci-smoke-walker2d.yaml");
    vec![
        ("lqr", infadp.clone(), vec!["infadp", "dsac"]),
        ("vehicle-dlc", infadp, vec!["infadp"]),
        (
            "walker2d",
            vec!["--scenario".into(), walker.to_str().unwrap().into()],
            vec!["dsac", "sac", "td3"],
        ),
    ]
}

#[test]
fn caps_and_the_training_filter_train_and_evaluate_on_every_task() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("runs");
    for (env, base, algos) in tasks() {
        for algo in algos {
            // Grad-CAPS on SmODE: s_{t−1} with its stored state, under every algorithm.
            for (method, extra, net) in [
                ("caps", &CAPS[..], "mlp"),
                ("gradcaps", &GRAD_CAPS[..], "smode"),
                ("afilter", &FILTER[..], "smode"),
                ("lipsnet-pp", &[][..], "lipsnet-pp"),
            ] {
                let name = format!("{env}-{algo}-{method}");
                let mut args: Vec<String> = ["train", "--env", env, "--algo", algo, "--net", net]
                    .iter()
                    .map(|s| s.to_string())
                    .collect();
                args.extend(base.iter().cloned());
                args.extend(extra.iter().map(|s| s.to_string()));
                args.extend(
                    ["--quiet", "--out", out.to_str().unwrap(), "--name", &name]
                        .iter()
                        .map(|s| s.to_string()),
                );
                let a: Vec<&str> = args.iter().map(String::as_str).collect();
                ok(&smode(&a, tmp.path()), &name);
                let dir = out.join(&name);
                let (h, last) = header_and_last(&dir.join("progress.csv"));
                assert!(value(&h, &last, "eval_tar").is_finite(), "{name}");
                let has_caps = h.iter().any(|c| c == "caps_temporal");
                assert_eq!(has_caps, method.contains("caps"), "{name}: {h:?}");
                if has_caps {
                    // The latest actor step's terms (every algorithm has run one by now).
                    assert!(value(&h, &last, "caps_temporal") >= 0.0, "{name}");
                    assert!(value(&h, &last, "caps_spatial") >= 0.0, "{name}");
                }
                // The run's config says what it trained with, and `smode eval` rebuilds it.
                let config = std::fs::read_to_string(dir.join("config.yaml")).unwrap();
                match method {
                    "caps" => assert!(
                        config.contains("lambda_t: 0.5") && !config.contains("temporal:"),
                        "{config}"
                    ),
                    "gradcaps" => assert!(config.contains("temporal: grad_caps"), "{config}"),
                    "lipsnet-pp" => assert!(config.contains("net: lipsnet-pp"), "{config}"),
                    _ => assert!(
                        config.contains("action_filter:") && config.contains("obs_filter:"),
                        "{config}"
                    ),
                }
                let run = dir.to_str().unwrap();
                let o = smode(
                    &["eval", "--run", run, "--episodes", "1", "--quiet"],
                    tmp.path(),
                );
                ok(&o, &format!("eval {name}"));
                if method == "caps" {
                    // The deployment-only filters, around the plain policy of each task.
                    for (flag, leaf) in
                        [("--action-filter", "afilter"), ("--obs-filter", "ofilter")]
                    {
                        let o = smode(
                            &[
                                "eval",
                                "--run",
                                run,
                                "--episodes",
                                "1",
                                flag,
                                "0.5",
                                "--quiet",
                            ],
                            tmp.path(),
                        );
                        ok(&o, &format!("eval {flag} {name}"));
                        let any = std::fs::read_dir(dir.join("eval"))
                            .unwrap()
                            .any(|e| e.unwrap().file_name().to_string_lossy().contains(leaf));
                        assert!(any, "{name}: no eval/*-{leaf}0.5 folder");
                    }
                }
            }
        }
    }
}

/// Run `args` and check the failure contract: one stderr line mentioning `expect`, a non-zero
/// exit, and no run directory written.
fn fails(args: &[&str], expect: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let o = smode(args, tmp.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{args:?}: {err}");
    assert!(lines[0].contains(expect), "{args:?}: {}", lines[0]);
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "{args:?} wrote files"
    );
}

#[test]
fn bad_smoothing_settings_are_one_line() {
    let train =
        |set: &str| ["train", "--env", "lqr", "--steps", "100", "--set", set].map(str::to_string);
    let cases = [
        ("caps.sigma=-0.1", "caps.sigma must be a finite number >= 0"),
        (
            "caps.lambda_t=-1",
            "caps.lambda_t must be a finite number >= 0",
        ),
        (
            "env_config.action_filter={beta: 1.0}",
            "env_config.action_filter.beta must be in [0, 1)",
        ),
        (
            "env_config.action_filter={beta: -0.2, in_obs: false}",
            "env_config.action_filter.beta must be in [0, 1)",
        ),
        (
            "env_config.obs_filter={beta: 1.5}",
            "env_config.obs_filter.beta must be in [0, 1)",
        ),
        (
            "caps.temporal=grad_caps",
            "caps.temporal: grad_caps needs caps.lambda_t > 0",
        ),
    ];
    for (set, expect) in cases {
        let a = train(set);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        fails(&a, expect);
    }
}
