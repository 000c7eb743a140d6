//! End-to-end tests of the `smode` binary: LQR training against the Riccati optimum, noise
//! raising the fluctuation ratio, seed reproducibility, and one-line errors for bad input.

mod common;
use common::smode;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read_csv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            h.iter()
                .zip(rec.unwrap().iter())
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

fn f(row: &BTreeMap<String, String>, k: &str) -> f64 {
    row[k]
        .parse()
        .unwrap_or_else(|_| panic!("column {k} = {:?}", row[k]))
}

/// The built-in LQR MLP training (160k steps, minutes), for the test that checks what it learns.
fn trained() -> &'static (tempfile::TempDir, PathBuf) {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    RUN.get_or_init(|| lqr_mlp_run(&[]))
}

/// The same run cut to 200 steps (under a second), for the tests that only need its files: the
/// network's shapes, config and checkpoint layout are those of the full run.
fn short_trained() -> &'static (tempfile::TempDir, PathBuf) {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    RUN.get_or_init(|| {
        lqr_mlp_run(&[
            "--steps",
            "200",
            "--set",
            "eval.interval=100",
            "--set",
            "eval.episodes=1",
            "--set",
            "infadp.warmup_steps=50",
            "--set",
            "infadp.batch_size=16",
        ])
    })
}

/// Train the built-in LQR scenario with an MLP (seed 0) plus `extra` arguments.
fn lqr_mlp_run(extra: &[&str]) -> (tempfile::TempDir, PathBuf) {
    lqr_run("mlp", extra)
}

/// Train the built-in LQR scenario with `net` (seed 0) plus `extra` arguments; the run is
/// `lqr-<net>` in the returned temporary directory.
fn lqr_run(net: &str, extra: &[&str]) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("runs");
    let scen = root().join("scenarios/lqr-infadp.yaml");
    let name = format!("lqr-{net}");
    let mut args = vec![
        "train",
        "--scenario",
        scen.to_str().unwrap(),
        "--env",
        "lqr",
        "--net",
        net,
        "--seed",
        "0",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--name",
        &name,
    ];
    args.extend_from_slice(extra);
    let o = smode(&args, tmp.path());
    assert!(
        o.status.success(),
        "training failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let dir = out.join(&name);
    (tmp, dir)
}

/// The optimal 200-step cost from x0 by the backward Riccati recursion, written here from the
/// task's definition (p' = p + dt v + dt² u, v' = v + dt u, cost 2p² + v² + u²), independently
/// of the training code and of smode::riccati.
fn riccati_optimal_return(x0: [f64; 2]) -> f64 {
    let dt = 0.05;
    let (a, b) = ([[1.0, dt], [0.0, 1.0]], [dt * dt, dt]);
    let mut p = [[0.0f64; 2]; 2];
    for _ in 0..200 {
        let pb = [
            p[0][0] * b[0] + p[0][1] * b[1],
            p[1][0] * b[0] + p[1][1] * b[1],
        ];
        let s = 1.0 + b[0] * pb[0] + b[1] * pb[1];
        let k = [
            (pb[0] * a[0][0] + pb[1] * a[1][0]) / s,
            (pb[0] * a[0][1] + pb[1] * a[1][1]) / s,
        ];
        // closed loop A − B K; P ← Q + Kᵀ R K + (A − BK)ᵀ P (A − BK)
        let c = [
            [a[0][0] - b[0] * k[0], a[0][1] - b[0] * k[1]],
            [a[1][0] - b[1] * k[0], a[1][1] - b[1] * k[1]],
        ];
        let mut np = [
            [2.0 + k[0] * k[0], k[0] * k[1]],
            [k[1] * k[0], 1.0 + k[1] * k[1]],
        ];
        for i in 0..2 {
            for j in 0..2 {
                for m in 0..2 {
                    for n in 0..2 {
                        np[i][j] += c[m][i] * p[m][n] * c[n][j];
                    }
                }
            }
        }
        p = np;
    }
    -(p[0][0] * x0[0] * x0[0] + 2.0 * p[0][1] * x0[0] * x0[1] + p[1][1] * x0[1] * x0[1])
}

#[test]
#[ignore = "slow tier: full built-in LQR training (160k steps) plus noisy evaluations, minutes"]
fn lqr_mlp_reaches_riccati_optimum_within_2_percent_and_noise_raises_fluctuation() {
    let (tmp, dir) = trained();
    let o = smode(
        &[
            "eval",
            "--run",
            dir.to_str().unwrap(),
            "--noise",
            "0",
            "--episodes",
            "50",
        ],
        tmp.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = read_csv(&dir.join("eval/gaussian-0/episodes.csv"));
    assert_eq!(rows.len(), 50);
    let (mut got, mut best) = (0.0, 0.0);
    for r in &rows {
        got += f(r, "return");
        best += riccati_optimal_return([f(r, "init_state_0"), f(r, "init_state_1")]);
        assert!(
            (f(r, "optimal_return")
                - riccati_optimal_return([f(r, "init_state_0"), f(r, "init_state_1")]))
            .abs()
                < 1e-9
        );
    }
    let ratio = got / best; // both negative: ratio ≥ 1 means worse than optimal
    assert!(
        ratio >= 1.0 - 1e-9,
        "a policy cannot beat the optimum: ratio {ratio}"
    );
    assert!(
        ratio <= 1.02,
        "TAR {got} is {:.2}% worse than the Riccati optimum {best}",
        (ratio - 1.0) * 100.0
    );

    // Observation noise raises the fluctuation ratio. One test with the check above: both write
    // the run's eval/gaussian-0/ files, so as two parallel tests they would race.
    let mut fl = Vec::new();
    for noise in ["0", "0.1"] {
        // No --run: the newest run under --out is evaluated, and the command says so.
        let o = smode(
            &[
                "eval",
                "--noise",
                noise,
                "--episodes",
                "10",
                "--out",
                dir.parent().unwrap().to_str().unwrap(),
            ],
            tmp.path(),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stderr).contains("newest run"));
        let rows = read_csv(&dir.join(format!("eval/gaussian-{noise}/eval.csv")));
        assert_eq!(rows[0]["noise_level"], noise);
        fl.push(f(&rows[0], "fluctuation_mean"));
    }
    assert!(
        fl[1] > fl[0],
        "fluctuation at noise 0.1 ({}) not above noise 0 ({})",
        fl[1],
        fl[0]
    );
}

#[test]
fn same_seed_gives_identical_progress() {
    let tmp = tempfile::tempdir().unwrap();
    let mut csvs = Vec::new();
    for name in ["a", "b"] {
        let o = smode(
            &[
                "train",
                "--env",
                "lqr",
                "--net",
                "smode",
                "--steps",
                "1600",
                "--seed",
                "7",
                "--quiet",
                "--out",
                "runs",
                "--name",
                name,
                "--set",
                "eval.interval=400",
                "--set",
                "infadp.warmup_steps=200",
                "--set",
                "eval.episodes=2",
            ],
            tmp.path(),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rows = read_csv(&tmp.path().join("runs").join(name).join("progress.csv"));
        assert_eq!(rows.len(), 4);
        csvs.push(
            rows.into_iter()
                .map(|mut r| {
                    r.remove("wall_s");
                    r
                })
                .collect::<Vec<_>>(),
        );
    }
    assert_eq!(csvs[0], csvs[1]);
    assert!(tmp.path().join("runs/a/config.yaml").is_file());
    assert!(
        tmp.path()
            .join("runs/a/checkpoints/last.safetensors")
            .is_file()
    );
}

// ---------------------------------------------------------------------------------------------
// Bad input: non-zero exit, one line on stderr naming the problem, no panic, nothing changed.

fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut m = BTreeMap::new();
    fn walk(d: &Path, m: &mut BTreeMap<PathBuf, Vec<u8>>) {
        let Ok(rd) = std::fs::read_dir(d) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                m.insert(p.clone(), vec![]);
                walk(&p, m);
            } else {
                m.insert(p.clone(), std::fs::read(&p).unwrap_or_default());
            }
        }
    }
    walk(dir, &mut m);
    m
}

/// Run `args` in `cwd` and check the failure contract; `expect` must appear in the message.
fn fails(args: &[&str], cwd: &Path, expect: &str) {
    let before = snapshot(cwd);
    let o = smode(args, cwd);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(
        lines.len(),
        1,
        "{args:?}: expected one line on stderr, got:\n{err}"
    );
    assert!(
        lines[0].contains(expect),
        "{args:?}: '{}' does not mention '{expect}'",
        lines[0]
    );
    assert_eq!(before, snapshot(cwd), "{args:?} changed files");
}

fn scratch() -> tempfile::TempDir {
    let t = tempfile::tempdir().unwrap();
    std::fs::create_dir(t.path().join("runs")).unwrap();
    t
}

#[test]
fn unknown_names_list_the_valid_ones() {
    let t = scratch();
    fails(
        &["train", "--env", "cartpole"],
        t.path(),
        "unknown env 'cartpole'; valid: lqr",
    );
    fails(
        &["train", "--net", "transformer"],
        t.path(),
        "unknown net 'transformer'; valid: mlp, lipsnet, lipsnet-pp, ltc, smode",
    );
    fails(
        &["train", "--algo", "ppo"],
        t.path(),
        "unknown algo 'ppo'; valid:",
    );
    fails(&["train", "--noise-kind", "pink"], t.path(), "noise");
}

#[test]
fn bad_scenarios_are_rejected() {
    let t = scratch();
    let p = |name: &str, text: &str| {
        let path = t.path().join(name);
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_string()
    };
    let malformed = p("malformed.yaml", "env: lqr\nnet: [mlp\n");
    let unknown = p(
        "unknown.yaml",
        "env: lqr\ninfadp:\n  gamma: 0.9\n  gama: 0.9\n",
    );
    let wrong_type = p("type.yaml", "steps: many\n");
    let list = p("list.yaml", "- a\n- b\n");
    let zero = p("zero.yaml", "nets:\n  mlp:\n    hidden: [0, 64]\n");
    fails(
        &["train", "--scenario", &malformed],
        t.path(),
        "malformed.yaml: malformed YAML",
    );
    fails(
        &["train", "--scenario", &unknown],
        t.path(),
        "unknown field `gama`",
    );
    fails(&["train", "--scenario", &unknown], t.path(), "unknown.yaml");
    fails(&["train", "--scenario", &wrong_type], t.path(), "steps");
    fails(&["train", "--scenario", &list], t.path(), "mapping");
    fails(&["train", "--scenario", &zero], t.path(), "nets.mlp.hidden");
    fails(
        &["train", "--scenario", "missing.yaml"],
        t.path(),
        "missing.yaml",
    );
    fails(&["train", "--scenario", "runs"], t.path(), "runs");
}

#[test]
fn impossible_values_are_rejected() {
    let t = scratch();
    fails(
        &["train", "--env", "walker2d", "--algo", "infadp"],
        t.path(),
        "infadp needs a differentiable model of the task and walker2d has none",
    );
    // The name is checked case-blind, so upper case must not skip the model check (it did,
    // and the error came only after the run directory existed).
    fails(
        &["train", "--env", "walker2d", "--algo", "INFADP"],
        t.path(),
        "infadp needs a differentiable model of the task and walker2d has none",
    );
    fails(
        &["train", "--set", "preset=paper"],
        t.path(),
        "preset must be default or literal (got paper)",
    );
    fails(
        &[
            "train",
            "--env",
            "hopper",
            "--set",
            "dsac.actor_state=zero",
            "--set",
            "dsac.burn_in=4",
        ],
        t.path(),
        "dsac.burn_in needs dsac.actor_state: stored",
    );
    fails(
        &["train", "--env", "hopper", "--set", "dsac.burn_in=5000"],
        t.path(),
        "dsac.burn_in must be at most 1000",
    );
    fails(
        &[
            "train",
            "--env",
            "hopper",
            "--set",
            "dsac.actor_state=fresh",
        ],
        t.path(),
        "dsac.actor_state",
    );
    fails(
        &["train", "--noise=-0.1"],
        t.path(),
        "noise level must be a finite number >= 0",
    );
    fails(&["train", "--noise", "NaN"], t.path(), "noise level");
    // Finite but beyond any observation's scale: every observation, then the action, overflows.
    fails(
        &["train", "--noise", "1e300"],
        t.path(),
        "noise level 1e300 is beyond any observation's scale (at most 1e6)",
    );
    fails(
        &["train", "--steps", "0"],
        t.path(),
        "steps must be at least 1",
    );
    fails(
        &["train", "--set", "infadp.gamma=2"],
        t.path(),
        "infadp.gamma",
    );
    fails(
        &["train", "--set", "infadp.batch_size=0"],
        t.path(),
        "infadp.batch_size",
    );
    fails(
        &[
            "train",
            "--env",
            "lqr",
            "--set",
            "infadp.value_input=obs_and_actor_state",
        ],
        t.path(),
        "set infadp.rollout_state: stored",
    );
    fails(
        &[
            "train",
            "--env",
            "lqr",
            "--noise",
            "0",
            "--set",
            "infadp.loop_noise_penalty=1",
        ],
        t.path(),
        "set noise.level > 0",
    );
    fails(
        &["train", "--set", "infadp.loop_noise_penalty=-1"],
        t.path(),
        "infadp.loop_noise_penalty must be",
    );
    fails(
        &["train", "--set", "nets.smode.unfolds=0"],
        t.path(),
        "unfolds",
    );
    fails(&["train", "--set", "noequals"], t.path(), "KEY=VALUE");
    // An empty value would reset the whole section; nan is read as the number, and then the
    // setting's own range check speaks.
    fails(
        &["train", "--env", "lqr", "--set", "infadp="],
        t.path(),
        "--set infadp= has no value",
    );
    fails(
        &["train", "--env", "lqr", "--set", "infadp.actor_lr=nan"],
        t.path(),
        "infadp.actor_lr must be in (0, 1) (got NaN)",
    );
    fails(&["train", "--threads", "0"], t.path(), "--threads");
    // Flags that would do nothing are refused, not ignored.
    fails(
        &["--seed", "3", "ablate"],
        t.path(),
        "--seed does not apply to ablate",
    );
    fails(
        &["--seed", "3", "plot", "--run", "runs/x"],
        t.path(),
        "--seed does not apply to plot",
    );
    fails(
        &[
            "rollout",
            "--seed",
            "3",
            "--env",
            "walker2d",
            "--init-state",
            "s.json",
            "--actions",
            "a.csv",
            "--out",
            "t.csv",
        ],
        t.path(),
        "--seed does not apply to rollout",
    );
    fails(
        &["fluctuation", "--run", "runs/x", "--out", "elsewhere"],
        t.path(),
        "--out elsewhere does not apply to fluctuation",
    );
    fails(
        &["eval", "--run", "runs/x", "--out", "runs"],
        t.path(),
        "--out runs names where to look for the newest run, and --run runs/x names the run; drop one",
    );
    fails(
        &["ablate", "--slurm-warning", "30"],
        t.path(),
        "--slurm-warning applies to the Slurm launcher only",
    );
    fails(
        &["ablate", "--levels", "0,0.1,0.10"],
        t.path(),
        "levels: 0.1 is given twice (entry 3)",
    );
    fails(
        &["ablate", "--levels", "1e300"],
        t.path(),
        "levels: 1e300 is beyond",
    );
    fails(
        &["eval", "--controller", "mpc", "--env", "lqr", "--stateless"],
        t.path(),
        "--stateless is about a trained run",
    );
    fails(
        &[
            "eval",
            "--controller",
            "mpc",
            "--env",
            "lqr",
            "--checkpoint",
            "middle",
        ],
        t.path(),
        "--checkpoint is about a trained run",
    );
    fails(
        &["eval", "--run", "runs/x", "--env", "hopper"],
        t.path(),
        "--env hopper names the task of --controller",
    );
    fails(
        &["eval", "--run", "runs", "--episodes", "0"],
        t.path(),
        "--episodes",
    );
    // Paths that would bury or overwrite what exists: a run made inside a run's directory, a
    // trace written over its own input.
    std::fs::create_dir_all(t.path().join("runs/r")).unwrap();
    std::fs::write(t.path().join("runs/r/config.yaml"), "env: lqr\n").unwrap();
    fails(
        &["--out", "runs/r", "train", "--env", "lqr", "--steps", "10"],
        t.path(),
        "--out runs/r is a run's directory",
    );
    fails(
        &["--out", "runs/r", "ablate", "--steps", "10"],
        t.path(),
        "--out runs/r is a run's directory",
    );
    std::fs::write(t.path().join("a.csv"), "0,0,0,0,0,0\n").unwrap();
    fails(
        &[
            "--out",
            "a.csv",
            "rollout",
            "--env",
            "walker2d",
            "--init-state",
            "a.csv",
            "--actions",
            "a.csv",
        ],
        t.path(),
        "--out a.csv is the --init-state file",
    );
}

/// `rollout --out` replaces an earlier trace (the same replay written again), and nothing else.
#[test]
fn rollout_replaces_an_earlier_trace() {
    let t = scratch();
    let state = r#"{"qpos": [0, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0]}"#;
    std::fs::write(t.path().join("s.json"), state).unwrap();
    std::fs::write(t.path().join("a.csv"), "0.1,0,0,0,0,0\n".repeat(3)).unwrap();
    let args = [
        "--out",
        "t.csv",
        "rollout",
        "--env",
        "walker2d",
        "--init-state",
        "s.json",
        "--actions",
        "a.csv",
    ];
    for _ in 0..2 {
        let o = smode(&args, t.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let trace = std::fs::read_to_string(t.path().join("t.csv")).unwrap();
    assert!(
        trace.starts_with("step,reward,terminated,truncated,obs_0"),
        "{trace}"
    );
    assert_eq!(trace.lines().count(), 4, "{trace}");
}

#[test]
fn unwritable_out_directory_is_reported() {
    let t = scratch();
    std::fs::write(t.path().join("afile"), "x").unwrap();
    fails(
        &["train", "--steps", "10", "--out", "afile/runs"],
        t.path(),
        "--out",
    );
}

#[test]
fn missing_runs_and_checkpoints_are_reported() {
    let (_tmp, trained_dir) = short_trained();
    let t = scratch();
    fails(&["eval", "--run", "runs/nope"], t.path(), "does not exist");
    fails(&["eval"], t.path(), "no finished run under runs");
    std::fs::create_dir_all(t.path().join("runs/half/checkpoints")).unwrap();
    std::fs::copy(
        trained_dir.join("config.yaml"),
        t.path().join("runs/half/config.yaml"),
    )
    .unwrap();
    fails(
        &["eval", "--run", "runs/half"],
        t.path(),
        "last.safetensors is missing",
    );
    fails(
        &["eval", "--run", "runs/half", "--checkpoint", "middle"],
        t.path(),
        "use last or best",
    );
    fails(
        &["eval", "--run", "runs"],
        t.path(),
        "not an smode run directory",
    );
}

/// `smode eval --action-filter/--obs-filter`: a β outside [0, 1) is one line and nothing is
/// written; a valid one writes its own results folder beside the plain evaluation's.
#[test]
fn deployment_filters_are_checked_and_get_their_own_folder() {
    let (_tmp, trained_dir) = short_trained();
    // A copy of the run, so the unchanged-files check sees no other test's writes.
    let t = scratch();
    let dir = t.path().join("runs/filtered");
    std::fs::create_dir_all(dir.join("checkpoints")).unwrap();
    for f in [
        "config.yaml",
        "checkpoints/last.safetensors",
        "checkpoints/best.safetensors",
    ] {
        std::fs::copy(trained_dir.join(f), dir.join(f)).unwrap();
    }
    let d = "runs/filtered";
    for (flag, beta) in [
        ("--action-filter", "1"),
        ("--obs-filter", "-0.2"),
        ("--action-filter", "nan"),
    ] {
        fails(
            &["eval", "--run", d, "--episodes", "2", flag, beta],
            t.path(),
            &format!("{flag} must be in [0, 1)"),
        );
    }
    fails(
        &[
            "fluctuation",
            "--run",
            d,
            "--episodes",
            "1",
            "--obs-filter",
            "1.5",
        ],
        t.path(),
        "--obs-filter must be in [0, 1)",
    );
    // `smode fluctuation` traces the run as trained and through the filter.
    let args = [
        "fluctuation",
        "--run",
        d,
        "--episodes",
        "1",
        "--action-filter",
        "0.5",
    ];
    let o = smode(&args, t.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for leaf in ["gaussian-0", "gaussian-0-afilter0.5"] {
        let trace = dir.join("fluctuation").join(leaf).join("trace.csv");
        assert!(trace.is_file(), "{}", trace.display());
    }
    // The best checkpoint's traces go in their own folder, as eval's results do.
    let args = [
        "fluctuation",
        "--run",
        d,
        "--episodes",
        "1",
        "--checkpoint",
        "best",
    ];
    let o = smode(&args, t.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let best = dir.join("fluctuation/gaussian-0-best/trace.csv");
    assert!(best.is_file(), "{}", best.display());
    let args = [
        "eval",
        "--run",
        d,
        "--episodes",
        "2",
        "--action-filter",
        "0.5",
    ];
    let o = smode(&args, t.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = read_csv(&dir.join("eval/gaussian-0-afilter0.5/eval.csv"));
    assert!(f(&rows[0], "fluctuation_mean").is_finite());
    assert_eq!(f(&rows[0], "action_filter_beta"), 0.5);
    assert_eq!(rows[0]["obs_filter_beta"], "");
    // Another seed than the run's goes beside the run's own evaluation, not over it; the run's
    // own seed given explicitly is the default folder.
    let plain = ["eval", "--run", d, "--episodes", "2"];
    let o = smode(&plain, t.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let own = std::fs::read(dir.join("eval/gaussian-0/eval.csv")).unwrap();
    for seed in ["5", "0"] {
        let args: Vec<&str> = ["--seed", seed].iter().chain(&plain).copied().collect();
        let o = smode(&args, t.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert!(dir.join("eval/gaussian-0-seed5/eval.csv").is_file());
    assert!(!dir.join("eval/gaussian-0-seed0").exists());
    assert_eq!(
        std::fs::read(dir.join("eval/gaussian-0/eval.csv")).unwrap(),
        own
    );
    let args = ["--seed", "5", "fluctuation", "--run", d, "--episodes", "1"];
    let o = smode(&args, t.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("fluctuation/gaussian-0-seed5/trace.csv").is_file());
}

/// `smode fluctuation --response-lags K`: a K out of range or longer than the episodes is one
/// line; a valid one writes the noise response beside each trace, and an action filter of β
/// turns the MLP's jitter factor of 1 into the first-order filter's (1 − β)²/(1 + β).
#[test]
fn noise_response_is_checked_and_written_beside_the_trace() {
    let (_tmp, trained_dir) = short_trained();
    let t = scratch();
    let dir = t.path().join("runs/response");
    std::fs::create_dir_all(dir.join("checkpoints")).unwrap();
    for f in ["config.yaml", "checkpoints/last.safetensors"] {
        std::fs::copy(trained_dir.join(f), dir.join(f)).unwrap();
    }
    let d = "runs/response";
    let base = [
        "fluctuation",
        "--run",
        d,
        "--episodes",
        "2",
        "--response-lags",
    ];
    for k in ["0", "1001"] {
        let args: Vec<&str> = base.iter().copied().chain([k]).collect();
        fails(
            &args,
            t.path(),
            "--response-lags must be between 1 and 1000",
        );
    }
    let args: Vec<&str> = base.iter().copied().chain(["1000"]).collect();
    fails(&args, t.path(), "give a smaller K");
    let args: Vec<&str> = base
        .iter()
        .copied()
        .chain(["30", "--action-filter", "0.5"])
        .collect();
    let o = smode(&args, t.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let factor = |leaf: &str| {
        let folder = dir.join("fluctuation").join(leaf);
        let lags = read_csv(&folder.join("noise-response.csv"));
        assert_eq!(lags.len(), 31, "{leaf}: lags 0..=30");
        let rows = read_csv(&folder.join("noise-response-summary.csv"));
        assert!(f(&rows[0], "samples") > 0.0);
        f(&rows[0], "jitter_factor")
    };
    assert!((factor("gaussian-0") - 1.0).abs() < 1e-9);
    let want = 0.25 / 1.5;
    let got = factor("gaussian-0-afilter0.5");
    assert!((got - want).abs() < 1e-3, "{got} vs {want}");
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("noise response: gain"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // The closed loop needs the lags, and with them writes its own two files: on LQR the
    // plant feeds each action back, so the memoryless MLP answers after the step as well.
    fails(
        &["fluctuation", "--run", d, "--closed-loop"],
        t.path(),
        "--response-lags",
    );
    let args: Vec<&str> = base
        .iter()
        .copied()
        .chain(["10", "--closed-loop", "--noise", "0.1"])
        .collect();
    let o = smode(&args, t.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let folder = dir.join("fluctuation").join("gaussian-0.1");
    let open = read_csv(&folder.join("noise-response.csv"));
    let closed = read_csv(&folder.join("closed-loop-response.csv"));
    assert_eq!(closed.len(), 11, "lags 0..=10");
    assert_eq!(
        f(&open[1], "energy"),
        0.0,
        "open loop: nothing after the step"
    );
    assert!(
        f(&closed[1], "energy") > 0.0,
        "closed loop: the plant answers"
    );
    assert!((f(&open[0], "energy") - f(&closed[0], "energy")).abs() < 1e-12);
    let rows = read_csv(&folder.join("closed-loop-response-summary.csv"));
    assert!(f(&rows[0], "samples") > 0.0);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("closed-loop response: gain"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn mismatched_or_damaged_checkpoints_are_reported() {
    let (_tmp, trained_dir) = short_trained();
    let t = scratch();
    let copy = |name: &str| {
        let d = t.path().join("runs").join(name);
        std::fs::create_dir_all(d.join("checkpoints")).unwrap();
        std::fs::copy(trained_dir.join("config.yaml"), d.join("config.yaml")).unwrap();
        std::fs::copy(
            trained_dir.join("checkpoints/last.safetensors"),
            d.join("checkpoints/last.safetensors"),
        )
        .unwrap();
        d
    };
    // Another network shape than the checkpoint was made for.
    let d = copy("shape");
    let cfg = std::fs::read_to_string(d.join("config.yaml")).unwrap();
    let cfg = cfg.replacen(
        "hidden:\n    - 64\n    - 64",
        "hidden:\n    - 32\n    - 64",
        1,
    );
    std::fs::write(d.join("config.yaml"), cfg).unwrap();
    fails(
        &["eval", "--run", "runs/shape"],
        t.path(),
        "tensor actor.trunk.0.bias has shape [64] in the checkpoint but [32] in the network",
    );
    // Another net.
    let d = copy("net");
    let cfg = std::fs::read_to_string(d.join("config.yaml"))
        .unwrap()
        .replacen("net: mlp", "net: smode", 1);
    std::fs::write(d.join("config.yaml"), cfg).unwrap();
    fails(
        &["eval", "--run", "runs/net"],
        t.path(),
        "was made for net = mlp",
    );
    // A config.yaml cut short: every missing key would take the task's default.
    let d = copy("cut");
    let cfg = std::fs::read_to_string(d.join("config.yaml")).unwrap();
    let at = cfg.find("\ndsac:").unwrap();
    std::fs::write(d.join("config.yaml"), &cfg[..at + 1]).unwrap();
    fails(
        &["eval", "--run", "runs/cut"],
        t.path(),
        "config.yaml lacks `dsac`: it is cut short or was not written by smode train",
    );
    let at = cfg.find("  episodes:").unwrap();
    std::fs::write(d.join("config.yaml"), &cfg[..at]).unwrap();
    fails(
        &["eval", "--run", "runs/cut"],
        t.path(),
        "config.yaml lacks `eval.episodes`",
    );
    fails(
        &["train", "--resume", "runs/cut", "--steps", "4000"],
        t.path(),
        "config.yaml lacks `eval.episodes`",
    );
    // A run saved before `eval.stateless` and `preset` existed ends at `eval.episodes`: it
    // still loads (the older runs of docs/results/mujoco/runs.csv are such runs).
    let d = copy("old");
    let old: String = cfg
        .lines()
        .filter(|l| !l.starts_with("  stateless:") && !l.starts_with("preset:"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(old.len() < cfg.len() && !old.contains("preset:"), "{old}");
    std::fs::write(d.join("config.yaml"), old).unwrap();
    let o = smode(&["eval", "--run", "runs/old", "--episodes", "1"], t.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A directory where the file belongs.
    let d = copy("dir");
    std::fs::remove_file(d.join("config.yaml")).unwrap();
    std::fs::create_dir(d.join("config.yaml")).unwrap();
    fails(
        &["eval", "--run", "runs/dir"],
        t.path(),
        "config.yaml is not a file (a directory?)",
    );
    // Truncated file.
    let d = copy("trunc");
    let bytes = std::fs::read(d.join("checkpoints/last.safetensors")).unwrap();
    std::fs::write(
        d.join("checkpoints/last.safetensors"),
        &bytes[..bytes.len() / 2],
    )
    .unwrap();
    fails(
        &["eval", "--run", "runs/trunc"],
        t.path(),
        "truncated or corrupted",
    );
    // Not a checkpoint at all.
    let d = copy("garbage");
    std::fs::write(
        d.join("checkpoints/last.safetensors"),
        b"hello world, not tensors",
    )
    .unwrap();
    fails(
        &["eval", "--run", "runs/garbage"],
        t.path(),
        "truncated or corrupted",
    );
}

/// INFADP's `rollout_state: stored` starts the rollout from the acting policy's stored state; an
/// MLP has none, so its run is the `carry` run, row for row (all but the wall clock).
#[test]
fn stored_rollout_state_leaves_a_stateless_net_unchanged() {
    let short = [
        "--steps",
        "400",
        "--set",
        "eval.interval=200",
        "--set",
        "eval.episodes=1",
        "--set",
        "infadp.warmup_steps=50",
        "--set",
        "infadp.batch_size=16",
    ];
    let (_a, carry) = lqr_mlp_run(&short);
    let mut args = short.to_vec();
    args.extend_from_slice(&["--set", "infadp.rollout_state=stored"]);
    let (_b, stored) = lqr_mlp_run(&args);
    let rows = |d: &Path| {
        let mut r = read_csv(&d.join("progress.csv"));
        r.iter_mut().for_each(|row| {
            row.remove("wall_s");
        });
        r
    };
    let (c, s) = (rows(&carry), rows(&stored));
    assert!(c.len() >= 2, "{c:?}");
    assert_eq!(c, s);
    let cfg = std::fs::read_to_string(stored.join("config.yaml")).unwrap();
    assert!(cfg.contains("rollout_state: stored"), "{cfg}");
}

/// SmODE trains with the critic reading its state (V(o, h) from the stored states), and the
/// run's config records it.
/// The closed-loop noise penalty trains a recurrent net, is written to config.yaml and logs
/// its unweighted value; a run without it keeps its config and columns.
#[test]
fn the_loop_noise_penalty_trains_and_logs_its_value() {
    let short = [
        "--steps",
        "300",
        "--noise",
        "0.1",
        "--set",
        "eval.interval=300",
        "--set",
        "eval.episodes=1",
        "--set",
        "infadp.warmup_steps=50",
        "--set",
        "infadp.batch_size=16",
    ];
    let mut with = short.to_vec();
    with.extend(["--set", "infadp.loop_noise_penalty=1"]);
    let (_tmp, dir) = lqr_run("smode", &with);
    let cfg = std::fs::read_to_string(dir.join("config.yaml")).unwrap();
    assert!(cfg.contains("loop_noise_penalty: 1"), "{cfg}");
    let rows = read_csv(&dir.join("progress.csv"));
    let last = rows.last().expect("a progress row");
    assert!(f(last, "updates") > 0.0, "{last:?}");
    assert!(
        rows.iter().any(|r| f(r, "loop_noise") > 0.0),
        "no positive loop_noise in {rows:?}"
    );
    let (_tmp2, plain) = lqr_run("smode", &short);
    let cfg = std::fs::read_to_string(plain.join("config.yaml")).unwrap();
    assert!(!cfg.contains("loop_noise_penalty"), "{cfg}");
    let rows = read_csv(&plain.join("progress.csv"));
    assert!(!rows[0].contains_key("loop_noise"), "{:?}", rows[0]);
    assert!(!cfg.contains("loop_motion_penalty"), "{cfg}");
    assert!(!rows[0].contains_key("loop_motion"), "{:?}", rows[0]);
    // The motion penalty alone, without noise: its own key and column, not the noise one's.
    let mut motion: Vec<&str> = short.iter().copied().filter(|a| *a != "0.1").collect();
    motion.retain(|a| *a != "--noise");
    motion.extend(["--set", "infadp.loop_motion_penalty=1"]);
    let (_tmp3, dir) = lqr_run("smode", &motion);
    let cfg = std::fs::read_to_string(dir.join("config.yaml")).unwrap();
    assert!(cfg.contains("loop_motion_penalty: 1"), "{cfg}");
    assert!(!cfg.contains("loop_noise_penalty"), "{cfg}");
    let rows = read_csv(&dir.join("progress.csv"));
    assert!(
        rows.iter().any(|r| f(r, "loop_motion") > 0.0),
        "no positive loop_motion in {rows:?}"
    );
    assert!(!rows[0].contains_key("loop_noise"), "{:?}", rows[0]);
}

/// The motion charge alone under noise gets a warning line (its policies needed noise to steer);
/// beside the noise charge, or without noise, it does not.
#[test]
fn the_motion_charge_alone_under_noise_is_warned_about() {
    let tmp = tempfile::tempdir().unwrap();
    let scen = root().join("scenarios/lqr-infadp.yaml");
    let warned = |extra: &[&str]| {
        let mut args = vec![
            "train",
            "--scenario",
            scen.to_str().unwrap(),
            "--steps",
            "200",
            "--set",
            "eval.interval=200",
            "--set",
            "eval.episodes=1",
            "--set",
            "infadp.warmup_steps=50",
            "--set",
            "infadp.loop_motion_penalty=1",
        ];
        args.extend_from_slice(extra);
        let o = smode(&args, tmp.path());
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{err}");
        err.contains("warning: infadp.loop_motion_penalty without infadp.loop_noise_penalty")
    };
    assert!(warned(&["--name", "alone", "--noise", "0.1"]));
    assert!(!warned(&[
        "--name",
        "pair",
        "--noise",
        "0.1",
        "--set",
        "infadp.loop_noise_penalty=1"
    ]));
    assert!(!warned(&["--name", "clean", "--noise", "0"]));
}

#[test]
fn a_state_reading_critic_trains_a_recurrent_net() {
    let (_tmp, dir) = lqr_run(
        "smode",
        &[
            "--steps",
            "300",
            "--set",
            "eval.interval=300",
            "--set",
            "eval.episodes=1",
            "--set",
            "infadp.warmup_steps=50",
            "--set",
            "infadp.batch_size=16",
            "--set",
            "infadp.rollout_state=stored",
            "--set",
            "infadp.value_input=obs_and_actor_state",
        ],
    );
    let cfg = std::fs::read_to_string(dir.join("config.yaml")).unwrap();
    assert!(cfg.contains("value_input: obs_and_actor_state"), "{cfg}");
    let rows = read_csv(&dir.join("progress.csv"));
    let last = rows.last().expect("a progress row");
    assert!(f(last, "updates") > 0.0, "{last:?}");
    assert!(
        f(last, "critic_loss").is_finite() && f(last, "actor_loss").is_finite(),
        "{last:?}"
    );
}
