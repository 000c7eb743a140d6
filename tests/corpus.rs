//! The bad-input corpus (issue 9): every subcommand and the global flags, fed malformed,
//! truncated, mistyped, out-of-range, missing, misplaced or corrupted input. Each case must end
//! with exit status 2, exactly one line on stderr that names the problem, no panic, and no file
//! created, removed or changed under the working directory (so a rejected `train` makes no run
//! directory, and a rejected `eval` writes no half of its results).
//!
//! Every case runs in a fresh copy of one fixture tree: a tiny trained LQR run (`runs/lqr`) and a
//! valid walker2d replay input (`state.json`, `actions.csv`), which the case's setup then breaks.
//! One test runs the whole table and reports every failing case at once.

mod common;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use common::{copy_tree, tree_diff, tree_snapshot};

/// A case that is accepted by mistake may start a long training run: stop it and report.
const CASE_TIMEOUT: Duration = Duration::from_secs(90);

struct Run {
    code: Option<i32>,
    stderr: String,
    timed_out: bool,
}

fn smode(args: &[&str], cwd: &Path) -> Run {
    smode_as(Mode::Normal, args, cwd)
}

/// How a case runs the binary.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    Normal,
    /// As the unprivileged user `nobody` (via util-linux `setpriv`), for the permission cases
    /// when the tests themselves run as root.
    Nobody,
}

const NOBODY: [&str; 3] = ["--reuid=65534", "--regid=65534", "--clear-groups"];

fn smode_as(mode: Mode, args: &[&str], cwd: &Path) -> Run {
    let bin = env!("CARGO_BIN_EXE_smode");
    let mut cmd = match mode {
        Mode::Normal => Command::new(bin),
        Mode::Nobody => {
            let mut c = Command::new("setpriv");
            c.args(NOBODY).arg(bin);
            c
        }
    };
    let mut child = cmd
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start smode");
    // Drain both pipes on their own threads so a chatty child never blocks on a full pipe.
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = out.read_to_end(&mut s);
    });
    let t_err = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = err.read_to_end(&mut s);
        s
    });
    let start = Instant::now();
    let mut timed_out = false;
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait for smode") {
            break st;
        }
        if start.elapsed() > CASE_TIMEOUT {
            timed_out = true;
            let _ = child.kill();
            break child.wait().expect("wait for smode");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let _ = t_out.join();
    let stderr = String::from_utf8_lossy(&t_err.join().unwrap_or_default()).to_string();
    Run {
        code: status.code(),
        stderr,
        timed_out,
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The template every case starts from, built once per test binary.
fn fixture() -> &'static Path {
    static FIX: OnceLock<tempfile::TempDir> = OnceLock::new();
    FIX.get_or_init(|| {
        let t = tempfile::tempdir().unwrap();
        let r = smode(
            &[
                "train",
                "--env",
                "lqr",
                "--net",
                "mlp",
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
                "--quiet",
                "--out",
                "runs",
                "--name",
                "lqr",
            ],
            t.path(),
        );
        assert_eq!(r.code, Some(0), "fixture training failed: {}", r.stderr);
        // A valid walker2d start (nq = nv = 9: standing, at rest) and 50 zero actions.
        std::fs::write(
            t.path().join("state.json"),
            r#"{"qpos": [0, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0]}"#,
        )
        .unwrap();
        std::fs::write(t.path().join("actions.csv"), "0,0,0,0,0,0\n".repeat(50)).unwrap();
        t
    })
    .path()
}

const LAST: &str = "runs/lqr/checkpoints/last.safetensors";
const BEST: &str = "runs/lqr/checkpoints/best.safetensors";
const CONFIG: &str = "runs/lqr/config.yaml";

fn write(w: &Path, rel: &str, text: &str) {
    let p = w.join(rel);
    if let Some(d) = p.parent() {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::write(p, text).unwrap();
}

fn edit(w: &Path, rel: &str, f: impl Fn(Vec<u8>) -> Vec<u8>) {
    let p = w.join(rel);
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, f(bytes)).unwrap();
}

fn replace_in(w: &Path, rel: &str, from: &str, to: &str) {
    edit(w, rel, |b| {
        let s = String::from_utf8(b).unwrap();
        assert!(s.contains(from), "{rel} lacks {from:?}");
        s.replacen(from, to, 1).into_bytes()
    });
}

/// Flip one bit in the tensor data (the end of the file): every value stays finite, so only
/// the checksum can tell.
fn flip_bit(w: &Path, rel: &str) {
    edit(w, rel, |mut b| {
        let i = b.len() - 13;
        b[i] ^= 0x01;
        b
    });
}

/// The cut built-in LQR scenario: a crash in the middle of a flow sequence.
fn truncated_scenario() -> String {
    let text = std::fs::read_to_string(root().join("scenarios/lqr-infadp.yaml")).unwrap();
    let cut = text.find("init_low: [-1.0, -1").expect("scenario layout") + 18;
    text[..cut].to_string()
}

/// Put the LQR run's initial-state box at [lo, hi]² in its config.yaml.
fn set_init_box(w: &Path, lo: &str, hi: &str) {
    replace_in(
        w,
        CONFIG,
        "init_low:\n  - -1.0\n  - -1.0",
        &format!("init_low:\n  - {lo}\n  - {lo}"),
    );
    replace_in(
        w,
        CONFIG,
        "init_high:\n  - 1.0\n  - 1.0",
        &format!("init_high:\n  - {hi}\n  - {hi}"),
    );
}

/// A copy of the trained run at `ro/`, made read-only.
fn read_only_run(w: &Path) {
    copy_tree(&w.join("runs/lqr"), &w.join("ro"));
    set_mode(&w.join("ro"), 0o555);
}

fn read_only_dir(w: &Path) {
    let d = w.join("ro");
    std::fs::create_dir(&d).unwrap();
    set_mode(&d, 0o555);
}

#[cfg(unix)]
fn set_mode(p: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).unwrap();
}

#[cfg(not(unix))]
fn set_mode(p: &Path, mode: u32) {
    let mut perm = std::fs::metadata(p).unwrap().permissions();
    perm.set_readonly(mode & 0o200 == 0);
    std::fs::set_permissions(p, perm).unwrap();
}

/// Root (and CAP_DAC_OVERRIDE) writes into a 0555 directory regardless. Then the case runs as
/// `nobody` where `setpriv` can drop to it, and is skipped (with the reason) where it cannot.
fn read_only_access(w: &Path) -> Result<Mode, String> {
    let probe = w.join("ro/probe");
    if std::fs::write(&probe, "x").is_err() {
        return Ok(Mode::Normal);
    }
    let _ = std::fs::remove_file(&probe);
    let can_drop = Command::new("setpriv")
        .args(NOBODY)
        .arg("true")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !can_drop {
        return Err(
            "a 0555 directory is writable here (root) and setpriv cannot drop to nobody".into(),
        );
    }
    // nobody must reach the work dir (a 0700 temp dir) to run in it.
    set_mode(w, 0o755);
    Ok(Mode::Nobody)
}

struct Case {
    name: &'static str,
    args: &'static [&'static str],
    /// Every one of these must appear in the stderr line.
    expect: &'static [&'static str],
    setup: fn(&Path),
    /// How to run the case in the prepared dir, or why it cannot be run here.
    access: fn(&Path) -> Result<Mode, String>,
}

fn nothing(_: &Path) {}
fn normal(_: &Path) -> Result<Mode, String> {
    Ok(Mode::Normal)
}

const fn case(
    name: &'static str,
    args: &'static [&'static str],
    expect: &'static [&'static str],
) -> Case {
    Case {
        name,
        args,
        expect,
        setup: nothing,
        access: normal,
    }
}

const fn with(mut c: Case, setup: fn(&Path)) -> Case {
    c.setup = setup;
    c
}

fn cases() -> Vec<Case> {
    vec![
        // ---- global flags and the command line itself
        case(
            "threads-zero",
            &["--threads", "0", "train"],
            &["--threads", "between 1 and 1024"],
        ),
        case(
            "threads-absurd",
            &["--threads", "100000", "eval"],
            &["--threads", "100000"],
        ),
        case(
            "threads-not-a-number",
            &["--threads", "abc", "train"],
            &["'abc'", "--threads"],
        ),
        case("seed-negative", &["--seed", "-1", "train"], &["'-1'"]),
        case(
            "seed-not-a-number",
            &["--seed", "1.5", "train"],
            &["'1.5'", "--seed"],
        ),
        case("no-command", &[], &["a command is required"]),
        case(
            "unknown-command",
            &["frob"],
            &["unrecognized subcommand 'frob'"],
        ),
        case(
            "unknown-global-flag",
            &["--verbose", "train"],
            &["'--verbose'"],
        ),
        // ---- train: scenario files
        with(
            case(
                "train-malformed-yaml",
                &["train", "--scenario", "bad.yaml"],
                &["bad.yaml", "malformed YAML"],
            ),
            |w| write(w, "bad.yaml", "env: lqr\nnet: [mlp\n"),
        ),
        with(
            case(
                "train-truncated-yaml",
                &["train", "--scenario", "cut.yaml"],
                &["cut.yaml", "malformed YAML"],
            ),
            |w| write(w, "cut.yaml", &truncated_scenario()),
        ),
        with(
            case(
                "train-wrong-type",
                &["train", "--scenario", "type.yaml"],
                &["type.yaml", "steps", "invalid type"],
            ),
            |w| write(w, "type.yaml", "steps: many\n"),
        ),
        with(
            case(
                "train-wrong-nested-type",
                &["train", "--scenario", "type.yaml"],
                &["nets.mlp.hidden"],
            ),
            |w| write(w, "type.yaml", "nets:\n  mlp:\n    hidden: 64\n"),
        ),
        with(
            case(
                "train-unknown-key",
                &["train", "--scenario", "unknown.yaml"],
                &["unknown.yaml", "unknown field `gama`"],
            ),
            |w| write(w, "unknown.yaml", "infadp:\n  gamma: 0.9\n  gama: 0.9\n"),
        ),
        with(
            case(
                "train-not-a-mapping",
                &["train", "--scenario", "list.yaml"],
                &["list.yaml", "mapping"],
            ),
            |w| write(w, "list.yaml", "- env\n- lqr\n"),
        ),
        with(
            case(
                "train-nan-in-yaml",
                &["train", "--scenario", "nan.yaml"],
                &["nan.yaml", "infadp.actor_lr", "NaN"],
            ),
            |w| write(w, "nan.yaml", "infadp:\n  actor_lr: .nan\n"),
        ),
        case(
            "train-scenario-missing",
            &["train", "--scenario", "missing.yaml"],
            &["cannot read missing.yaml"],
        ),
        case(
            "train-scenario-is-a-directory",
            &["train", "--scenario", "runs"],
            &["cannot read runs"],
        ),
        // ---- train: flags and --set
        case(
            "train-unknown-set-key",
            &["train", "--set", "infadp.gama=0.9"],
            &["unknown field `gama`"],
        ),
        case(
            "train-set-without-equals",
            &["train", "--set", "noequals"],
            &["--set noequals", "KEY=VALUE"],
        ),
        case(
            "train-negative-noise",
            &["train", "--noise=-0.1"],
            &["noise level must be a finite number >= 0"],
        ),
        case(
            "train-nan-noise",
            &["train", "--noise", "NaN"],
            &["noise level"],
        ),
        case(
            "train-zero-steps",
            &["train", "--steps", "0"],
            &["steps must be at least 1"],
        ),
        case(
            "train-negative-steps",
            &["train", "--steps", "-5"],
            &["'-5'", "cannot be negative"],
        ),
        case(
            "train-zero-layer",
            &["train", "--set", "nets.mlp.hidden=[0,64]"],
            &["nets.mlp.hidden"],
        ),
        case(
            "train-absurd-layer",
            &["train", "--set", "nets.mlp.hidden=[100000000,100000000]"],
            &["nets.mlp.hidden", "100000000"],
        ),
        case(
            "train-zero-batch",
            &["train", "--set", "infadp.batch_size=0"],
            &["infadp.batch_size"],
        ),
        case(
            "train-absurd-buffer",
            &["train", "--set", "infadp.buffer_size=100000000000"],
            &["infadp.buffer_size"],
        ),
        case(
            "train-absurd-eval-episodes",
            &["train", "--set", "eval.episodes=1000000000000"],
            &["eval.episodes", "1000000000000"],
        ),
        case(
            "train-gamma-above-one",
            &["train", "--set", "infadp.gamma=2"],
            &["infadp.gamma"],
        ),
        case(
            "train-nan-init-box",
            &["train", "--set", "env_config.init_low=[.nan,0]"],
            &["init_low"],
        ),
        case(
            "train-infinite-init-box",
            &[
                "train",
                "--set",
                "env_config.init_low=[-1e308,-1e308]",
                "--set",
                "env_config.init_high=[1e308,1e308]",
            ],
            &["init_low and init_high", "finite width"],
        ),
        case(
            "train-unknown-env",
            &["train", "--env", "cartpole"],
            &["unknown env 'cartpole'; valid: lqr"],
        ),
        case(
            "train-unknown-net",
            &["train", "--net", "transformer"],
            &["unknown net 'transformer'"],
        ),
        case(
            "train-algo-needs-model",
            &["train", "--env", "walker2d", "--algo", "infadp"],
            &["infadp needs a differentiable model"],
        ),
        case(
            "train-name-with-slash",
            &["train", "--name", "../escape"],
            &["--name '../escape'"],
        ),
        with(
            case(
                "train-out-is-a-file",
                &["train", "--steps", "10", "--out", "afile/runs"],
                &["afile/runs", "--out"],
            ),
            |w| write(w, "afile", "x"),
        ),
        Case {
            access: read_only_access,
            ..with(
                case(
                    "train-out-read-only",
                    &["train", "--steps", "10", "--out", "ro/runs"],
                    &["ro/runs", "--out"],
                ),
                read_only_dir,
            )
        },
        // ---- eval
        case(
            "eval-run-missing",
            &["eval", "--run", "runs/nope"],
            &["runs/nope does not exist"],
        ),
        case(
            "eval-run-is-a-file",
            &["eval", "--run", CONFIG],
            &["is not a directory"],
        ),
        case(
            "eval-not-a-run-dir",
            &["eval", "--run", "runs"],
            &["not an smode run directory"],
        ),
        with(
            case(
                "eval-no-run-under-out",
                &["eval", "--out", "empty"],
                &["no finished run under empty"],
            ),
            |w| std::fs::create_dir(w.join("empty")).unwrap(),
        ),
        with(
            // No --run: the newest run is picked, and its failure is still the only line.
            case(
                "eval-newest-run-corrupted",
                &["eval"],
                &["the newest run under runs", "checksum mismatch"],
            ),
            |w| flip_bit(w, LAST),
        ),
        case(
            "eval-zero-episodes",
            &["eval", "--run", "runs/lqr", "--episodes", "0"],
            &["--episodes"],
        ),
        case(
            "eval-bad-checkpoint-name",
            &["eval", "--run", "runs/lqr", "--checkpoint", "middle"],
            &["use last or best"],
        ),
        case(
            "eval-stateless-mlp",
            &["eval", "--run", "runs/lqr", "--stateless"],
            &["--stateless", "mlp run", "drop --stateless"],
        ),
        case(
            "eval-negative-noise",
            &["eval", "--run", "runs/lqr", "--noise=-1"],
            &["noise level"],
        ),
        case(
            "train-lqr-setting-on-vehicle",
            &[
                "train",
                "--env",
                "vehicle-dlc",
                "--set",
                "env_config.init_low=[0.5,0.5]",
            ],
            &["env_config.init_low", "vehicle-dlc does not use"],
        ),
        case(
            "train-vehicle-setting-on-lqr",
            &[
                "train",
                "--env",
                "lqr",
                "--set",
                "env_config.vehicle.mass=1500",
            ],
            &["env_config.vehicle", "lqr does not use"],
        ),
        case(
            // The newest run under --out: the "evaluating the newest run" note must not come
            // before the error (one stderr line).
            "eval-newest-negative-noise",
            &["eval", "--out", "runs", "--noise=-1"],
            &["noise level"],
        ),
        case(
            "eval-unknown-noise-kind",
            &["eval", "--run", "runs/lqr", "--noise-kind", "pink"],
            &["unknown noise kind 'pink'"],
        ),
        case(
            "eval-unknown-controller",
            &["eval", "--controller", "pid"],
            &["unknown controller 'pid'"],
        ),
        case(
            "eval-mpc-without-env",
            &["eval", "--controller", "mpc"],
            &["needs --env"],
        ),
        with(
            case(
                "eval-truncated-checkpoint",
                &["eval", "--run", "runs/lqr"],
                &[
                    "last.safetensors",
                    "truncated or corrupted",
                    "best.safetensors",
                ],
            ),
            |w| edit(w, LAST, |b| b[..b.len() / 2].to_vec()),
        ),
        with(
            case(
                "eval-empty-checkpoint",
                &["eval", "--run", "runs/lqr"],
                &["last.safetensors", "truncated or corrupted"],
            ),
            |w| write(w, LAST, ""),
        ),
        with(
            case(
                "eval-garbage-checkpoint",
                &["eval", "--run", "runs/lqr"],
                &["truncated or corrupted"],
            ),
            |w| write(w, LAST, "hello world, not tensors"),
        ),
        with(
            case(
                "eval-bit-flipped-checkpoint",
                &["eval", "--run", "runs/lqr"],
                &[
                    "last.safetensors is corrupted (checksum mismatch)",
                    "use best.safetensors",
                ],
            ),
            |w| flip_bit(w, LAST),
        ),
        with(
            case(
                "eval-bit-flipped-best",
                &["eval", "--run", "runs/lqr", "--checkpoint", "best"],
                &[
                    "best.safetensors is corrupted (checksum mismatch)",
                    "use last.safetensors",
                ],
            ),
            |w| flip_bit(w, BEST),
        ),
        with(
            // Same length, so the file still parses: only the checksum notices the edit.
            case(
                "eval-edited-checkpoint-header",
                &["eval", "--run", "runs/lqr"],
                &["checksum mismatch"],
            ),
            |w| {
                edit(w, LAST, |b| {
                    let (from, to) = (b"\"env\":\"lqr\"", b"\"env\":\"lqx\"");
                    let i = b
                        .windows(from.len())
                        .position(|x| x == from)
                        .expect("env in header");
                    let mut b = b;
                    b[i..i + to.len()].copy_from_slice(to);
                    b
                })
            },
        ),
        with(
            case(
                "eval-checkpoint-is-a-directory",
                &["eval", "--run", "runs/lqr"],
                &["is a directory, not a checkpoint"],
            ),
            |w| {
                std::fs::remove_file(w.join(LAST)).unwrap();
                std::fs::create_dir(w.join(LAST)).unwrap();
            },
        ),
        with(
            case(
                "eval-checkpoint-missing",
                &["eval", "--run", "runs/lqr"],
                &["last.safetensors is missing"],
            ),
            |w| std::fs::remove_file(w.join(LAST)).unwrap(),
        ),
        with(
            case(
                "eval-checkpoint-of-another-net",
                &["eval", "--run", "runs/lqr"],
                &["was made for net = mlp", "net = smode"],
            ),
            |w| replace_in(w, CONFIG, "net: mlp", "net: smode"),
        ),
        with(
            case(
                "eval-checkpoint-of-another-env",
                &["eval", "--run", "runs/lqr"],
                &["was made for env = lqr", "env = vehicle-dlc"],
            ),
            |w| replace_in(w, CONFIG, "env: lqr", "env: vehicle-dlc"),
        ),
        with(
            case(
                "eval-checkpoint-of-another-shape",
                &["eval", "--run", "runs/lqr"],
                &["has shape [64] in the checkpoint but [32] in the network"],
            ),
            |w| {
                replace_in(
                    w,
                    CONFIG,
                    "hidden:\n    - 64\n    - 64",
                    "hidden:\n    - 32\n    - 64",
                )
            },
        ),
        with(
            case(
                "eval-config-infinite-init-box",
                &["eval", "--run", "runs/lqr"],
                &["config.yaml", "init_low and init_high"],
            ),
            |w| set_init_box(w, "-1.0e308", "1.0e308"),
        ),
        with(
            // A finite but huge start: the state overflows, the observations and then the
            // policy's action turn NaN on the first step.
            case(
                "eval-nan-observations",
                &["eval", "--run", "runs/lqr"],
                &["physics fault in lqr", "non-finite action"],
            ),
            |w| set_init_box(w, "1.0e200", "1.0e200"),
        ),
        with(
            case(
                "eval-malformed-config",
                &["eval", "--run", "runs/lqr"],
                &["config.yaml", "malformed YAML"],
            ),
            |w| edit(w, CONFIG, |b| [&b[..], b"\nnets: [\n"].concat()),
        ),
        Case {
            access: read_only_access,
            ..with(
                case(
                    "eval-run-dir-read-only",
                    &["eval", "--run", "ro"],
                    &["cannot create ro/eval", "writable"],
                ),
                read_only_run,
            )
        },
        Case {
            access: read_only_access,
            ..with(
                case(
                    "fluctuation-run-dir-read-only",
                    &["fluctuation", "--run", "ro"],
                    &["cannot create ro/fluctuation"],
                ),
                read_only_run,
            )
        },
        // ---- ablate (each rejected before any run trains)
        case(
            "ablate-unknown-what",
            &["ablate", "--what", "everything"],
            &["unknown ablation 'everything'"],
        ),
        case(
            "ablate-no-grid-for-env",
            &["ablate", "--env", "walker2d"],
            &["no built-in ablation grid for walker2d"],
        ),
        case(
            "ablate-unknown-env",
            &["ablate", "--env", "cartpole"],
            &["unknown env 'cartpole'"],
        ),
        case(
            "ablate-config-missing",
            &["ablate", "--config", "missing.yaml"],
            &["cannot read missing.yaml"],
        ),
        case(
            "ablate-config-is-a-directory",
            &["ablate", "--config", "runs"],
            &["cannot read runs"],
        ),
        with(
            case(
                "ablate-config-unknown-key",
                &["ablate", "--config", "grid.yaml"],
                &["grid.yaml", "unknown field `seed`"],
            ),
            |w| write(w, "grid.yaml", "seed: 3\n"),
        ),
        with(
            case(
                "ablate-config-truncated",
                &["ablate", "--config", "grid.yaml"],
                &["grid.yaml"],
            ),
            |w| write(w, "grid.yaml", "noise_kind: uniform\nlevels: [0.0, 0."),
        ),
        with(
            case(
                "ablate-config-bad-set",
                &["ablate", "--config", "grid.yaml", "--jobs", "1"],
                &["grid.yaml: set: infadp.gamma"],
            ),
            |w| {
                write(
                    w,
                    "grid.yaml",
                    "levels: [0.0]\nseeds: 1\nsteps: 100\nset:\n  infadp.gamma: 2\n",
                )
            },
        ),
        case(
            "ablate-negative-level",
            &["ablate", "--levels=-0.1"],
            &["levels must be a non-empty list of numbers >= 0"],
        ),
        case(
            "ablate-nan-level",
            &["ablate", "--levels", "0,nan"],
            &["command line: levels"],
        ),
        case(
            "ablate-zero-seeds",
            &["ablate", "--seeds", "0"],
            &["seeds must be between 1 and 1000"],
        ),
        case(
            "ablate-zero-jobs",
            &["ablate", "--jobs", "0"],
            &["--jobs must be between 1 and 1024"],
        ),
        case(
            "ablate-zero-steps",
            &["ablate", "--steps", "0"],
            &["steps must be at least 1"],
        ),
        case(
            "ablate-absurd-eval-episodes",
            &["ablate", "--eval-episodes", "1000000000000"],
            &["eval_episodes", "1000000000000"],
        ),
        with(
            case(
                "ablate-out-is-a-file",
                &[
                    "ablate", "--out", "afile", "--seeds", "1", "--levels", "0", "--steps", "10",
                ],
                &["afile"],
            ),
            |w| write(w, "afile", "x"),
        ),
        // ---- fluctuation
        case(
            "fluctuation-run-missing",
            &["fluctuation", "--run", "runs/nope"],
            &["runs/nope does not exist"],
        ),
        case(
            "fluctuation-second-run-missing",
            &["fluctuation", "--run", "runs/lqr", "--run", "runs/nope"],
            &["runs/nope does not exist"],
        ),
        case(
            "fluctuation-cutoff-above-nyquist",
            &["fluctuation", "--run", "runs/lqr", "--cutoff", "0.7"],
            &["--cutoff"],
        ),
        case(
            "fluctuation-nan-cutoff",
            &["fluctuation", "--run", "runs/lqr", "--cutoff", "NaN"],
            &["--cutoff"],
        ),
        case(
            "fluctuation-zero-episodes",
            &["fluctuation", "--run", "runs/lqr", "--episodes", "0"],
            &["--episodes"],
        ),
        case(
            "fluctuation-state-index",
            &["fluctuation", "--run", "runs/lqr", "--state-index", "99"],
            &["--state-index 99"],
        ),
        case(
            "fluctuation-negative-noise",
            &["fluctuation", "--run", "runs/lqr", "--noise=-0.5"],
            &["noise level"],
        ),
        case(
            "fluctuation-figure-dir-missing",
            &[
                "fluctuation",
                "--run",
                "runs/lqr",
                "--figure",
                "nowhere/f.png",
            ],
            &["nowhere"],
        ),
        case(
            "fluctuation-figure-is-a-directory",
            &["fluctuation", "--run", "runs/lqr", "--figure", "runs"],
            &["--figure runs"],
        ),
        with(
            case(
                "fluctuation-corrupted-checkpoint",
                &["fluctuation", "--run", "runs/lqr"],
                &["checksum mismatch"],
            ),
            |w| flip_bit(w, LAST),
        ),
        // ---- rollout
        case(
            "rollout-unknown-env",
            &[
                "rollout",
                "--env",
                "cartpole",
                "--init-state",
                "state.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["unknown MuJoCo env 'cartpole'"],
        ),
        case(
            "rollout-not-a-mujoco-env",
            &[
                "rollout",
                "--env",
                "lqr",
                "--init-state",
                "state.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["unknown MuJoCo env 'lqr'"],
        ),
        case(
            "rollout-missing-flag",
            &["rollout", "--env", "walker2d", "--out", "t.csv"],
            &["--init-state", "--actions"],
        ),
        case(
            "rollout-no-out",
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "state.json",
                "--actions",
                "actions.csv",
            ],
            &["--out"],
        ),
        case(
            "rollout-init-state-missing",
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "nope.json",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["init state nope.json", "cannot read"],
        ),
        case(
            "rollout-init-state-is-a-directory",
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "runs",
                "--actions",
                "actions.csv",
                "--out",
                "t.csv",
            ],
            &["init state runs", "cannot read"],
        ),
        with(
            case(
                "rollout-init-state-truncated",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "s.json",
                    "--actions",
                    "actions.csv",
                    "--out",
                    "t.csv",
                ],
                &["init state s.json", "EOF"],
            ),
            |w| {
                write(
                    w,
                    "s.json",
                    r#"{"qpos": [0, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [0, 0, 0"#,
                )
            },
        ),
        with(
            case(
                "rollout-init-state-wrong-length",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "s.json",
                    "--actions",
                    "actions.csv",
                    "--out",
                    "t.csv",
                ],
                &["'qpos' has 3 values, walker2d needs 9"],
            ),
            |w| {
                write(
                    w,
                    "s.json",
                    r#"{"qpos": [0, 1.25, 0], "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0]}"#,
                )
            },
        ),
        with(
            case(
                "rollout-init-state-nan",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "s.json",
                    "--actions",
                    "actions.csv",
                    "--out",
                    "t.csv",
                ],
                &["init state s.json", "JSON has no NaN"],
            ),
            |w| {
                write(
                    w,
                    "s.json",
                    r#"{"qpos": [NaN, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0]}"#,
                )
            },
        ),
        with(
            case(
                "rollout-init-state-wrong-type",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "s.json",
                    "--actions",
                    "actions.csv",
                    "--out",
                    "t.csv",
                ],
                &["init state s.json", "invalid type"],
            ),
            |w| {
                write(
                    w,
                    "s.json",
                    r#"{"qpos": "standing", "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0]}"#,
                )
            },
        ),
        with(
            case(
                "rollout-init-state-unknown-key",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "s.json",
                    "--actions",
                    "actions.csv",
                    "--out",
                    "t.csv",
                ],
                &["unknown field `qacc`"],
            ),
            |w| {
                write(
                    w,
                    "s.json",
                    r#"{"qpos": [0, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [0, 0, 0, 0, 0, 0, 0, 0, 0], "qacc": []}"#,
                )
            },
        ),
        with(
            // The physics blows up on the first step: NaN observations, no trace.
            case(
                "rollout-physics-blows-up",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "s.json",
                    "--actions",
                    "actions.csv",
                    "--out",
                    "t.csv",
                ],
                &["physics fault in walker2d", "unstable", "row 1"],
            ),
            |w| {
                write(
                    w,
                    "s.json",
                    r#"{"qpos": [0, 1.25, 0, 0, 0, 0, 0, 0, 0], "qvel": [1e300, 1e300, 1e300, 1e300, 1e300, 1e300, 1e300, 1e300, 1e300]}"#,
                )
            },
        ),
        with(
            case(
                "rollout-actions-wrong-columns",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "state.json",
                    "--actions",
                    "a.csv",
                    "--out",
                    "t.csv",
                ],
                &["actions CSV a.csv: row 2: has 2 columns, expected 6"],
            ),
            |w| write(w, "a.csv", "0,0,0,0,0,0\n0,0\n"),
        ),
        with(
            case(
                "rollout-actions-not-numbers",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "state.json",
                    "--actions",
                    "a.csv",
                    "--out",
                    "t.csv",
                ],
                &["row 1: column 3: 'x' is not a number"],
            ),
            |w| write(w, "a.csv", "0,0,x,0,0,0\n"),
        ),
        with(
            case(
                "rollout-actions-nan",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "state.json",
                    "--actions",
                    "a.csv",
                    "--out",
                    "t.csv",
                ],
                &["row 2: column 1: 'NaN' is not finite"],
            ),
            |w| write(w, "a.csv", "0,0,0,0,0,0\nNaN,0,0,0,0,0\n"),
        ),
        with(
            case(
                "rollout-actions-empty",
                &[
                    "rollout",
                    "--env",
                    "walker2d",
                    "--init-state",
                    "state.json",
                    "--actions",
                    "a.csv",
                    "--out",
                    "t.csv",
                ],
                &["no action rows"],
            ),
            |w| write(w, "a.csv", ""),
        ),
        case(
            "rollout-out-is-a-directory",
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "state.json",
                "--actions",
                "actions.csv",
                "--out",
                "runs",
            ],
            &["cannot write runs"],
        ),
        case(
            "rollout-out-dir-missing",
            &[
                "rollout",
                "--env",
                "walker2d",
                "--init-state",
                "state.json",
                "--actions",
                "actions.csv",
                "--out",
                "nowhere/t.csv",
            ],
            &["cannot write nowhere/t.csv"],
        ),
        Case {
            access: read_only_access,
            ..with(
                case(
                    "rollout-out-read-only",
                    &[
                        "rollout",
                        "--env",
                        "walker2d",
                        "--init-state",
                        "state.json",
                        "--actions",
                        "actions.csv",
                        "--out",
                        "ro/t.csv",
                    ],
                    &["cannot write ro/t.csv"],
                ),
                read_only_dir,
            )
        },
    ]
}

/// Check one case; `Err` says everything that is wrong with it.
fn check(c: &Case) -> Result<Option<String>, String> {
    let work = tempfile::tempdir().unwrap();
    copy_tree(fixture(), work.path());
    (c.setup)(work.path());
    let result = match (c.access)(work.path()) {
        Err(why) => Ok(Some(why)),
        Ok(mode) => {
            if mode == Mode::Nobody {
                println!("{}: runs as nobody (the tests run as root)", c.name);
            }
            let before = tree_snapshot(work.path());
            let r = smode_as(mode, c.args, work.path());
            let after = tree_snapshot(work.path());
            let mut bad = Vec::new();
            if r.timed_out {
                bad.push(format!(
                    "still running after {CASE_TIMEOUT:?} (the input was accepted?)"
                ));
            }
            if r.code != Some(2) {
                bad.push(format!("exit status {:?}, expected 2", r.code));
            }
            for p in [
                "panicked",
                "RUST_BACKTRACE",
                "stack backtrace",
                "memory allocation",
            ] {
                if r.stderr.contains(p) {
                    bad.push(format!("stderr shows a crash ('{p}')"));
                }
            }
            let err = r.stderr.trim();
            let lines: Vec<&str> = err.lines().collect();
            if lines.len() != 1 {
                bad.push(format!("{} lines on stderr, expected 1", lines.len()));
            } else if !lines[0].starts_with("smode: error: ") {
                bad.push("the line does not start with 'smode: error: '".into());
            }
            for e in c.expect {
                if !err.contains(e) {
                    bad.push(format!("stderr does not mention {e:?}"));
                }
            }
            let diff = tree_diff(&before, &after);
            if !diff.is_empty() {
                bad.push(format!("files changed: {}", diff.join(", ")));
            }
            // Visible with --nocapture: the whole corpus's messages, for review.
            println!("{:<36} {err}", c.name);
            if bad.is_empty() {
                Ok(None)
            } else {
                Err(format!(
                    "{}: {}\n    args: {:?}\n    stderr: {}",
                    c.name,
                    bad.join("; "),
                    c.args,
                    err.replace('\n', "\n            ")
                ))
            }
        }
    };
    // Let the temp dir be removed even where the permissions would stop it.
    if work.path().join("ro").is_dir() {
        set_mode(&work.path().join("ro"), 0o755);
    }
    result
}

#[test]
fn every_bad_input_fails_with_one_clear_line_and_changes_nothing() {
    let cases = cases();
    let mut names = std::collections::HashSet::new();
    for c in &cases {
        assert!(names.insert(c.name), "duplicate case name {}", c.name);
    }
    assert!(cases.len() >= 30, "the corpus holds {} cases", cases.len());
    let mut failures = Vec::new();
    for c in &cases {
        match check(c) {
            Ok(None) => {}
            Ok(Some(why)) => println!("skipped {}: {why}", c.name),
            Err(e) => failures.push(e),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} corpus cases fail:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// The checksum is an addition: a checkpoint written before it existed (no `checksum` entry in
/// its header) still loads, and an intact one with it loads too.
#[test]
fn checkpoints_without_a_checksum_still_load() {
    let work = tempfile::tempdir().unwrap();
    copy_tree(fixture(), work.path());
    let path = work.path().join(LAST);
    let meta = smode::checkpoint::verify(&path).expect("an intact checkpoint verifies");
    assert!(meta.contains_key(smode::checkpoint::CHECKSUM_KEY));

    // Rewrite the header without the checksum: 8-byte little-endian length, JSON, data.
    let bytes = std::fs::read(&path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    header["__metadata__"]
        .as_object_mut()
        .unwrap()
        .remove(smode::checkpoint::CHECKSUM_KEY)
        .expect("checksum entry");
    let mut json = serde_json::to_vec(&header).unwrap();
    // safetensors pads the header with spaces to keep the data 8-byte aligned.
    while json.len() % 8 != 0 {
        json.push(b' ');
    }
    let mut old = (json.len() as u64).to_le_bytes().to_vec();
    old.extend_from_slice(&json);
    old.extend_from_slice(&bytes[8 + n..]);
    std::fs::write(&path, old).unwrap();

    let loaded = smode::checkpoint::load(&path).expect("a checkpoint without checksum loads");
    assert!(!loaded.meta.contains_key(smode::checkpoint::CHECKSUM_KEY));
    let r = smode(
        &["eval", "--run", "runs/lqr", "--episodes", "1"],
        work.path(),
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
}
