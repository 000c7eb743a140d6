//! What every corpus case shares: the fixture (built once per test binary), running the binary
//! with a timeout (optionally as `nobody`), the helpers that break the fixture, and the checks.
#![allow(dead_code)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use crate::common::{copy_tree, tree_diff, tree_snapshot};

/// A case that is accepted by mistake may start a long training run: stop it and report.
pub const CASE_TIMEOUT: Duration = Duration::from_secs(90);

pub struct Run {
    pub code: Option<i32>,
    pub stderr: String,
    pub timed_out: bool,
}

pub fn smode(args: &[&str], cwd: &Path) -> Run {
    smode_as(Mode::Normal, args, cwd)
}

/// How a case runs the binary.
#[derive(Clone, Copy, PartialEq)]
pub enum Mode {
    Normal,
    /// As the unprivileged user `nobody` (via util-linux `setpriv`), for the permission cases
    /// when the tests themselves run as root.
    Nobody,
}

pub const NOBODY: [&str; 3] = ["--reuid=65534", "--regid=65534", "--clear-groups"];

pub fn smode_as(mode: Mode, args: &[&str], cwd: &Path) -> Run {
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

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The template every case starts from, built once per test binary.
pub fn fixture() -> &'static Path {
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

pub const LAST: &str = "runs/lqr/checkpoints/last.safetensors";
pub const BEST: &str = "runs/lqr/checkpoints/best.safetensors";
pub const CONFIG: &str = "runs/lqr/config.yaml";

pub fn write(w: &Path, rel: &str, text: &str) {
    let p = w.join(rel);
    if let Some(d) = p.parent() {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::write(p, text).unwrap();
}

pub fn edit(w: &Path, rel: &str, f: impl Fn(Vec<u8>) -> Vec<u8>) {
    let p = w.join(rel);
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, f(bytes)).unwrap();
}

pub fn replace_in(w: &Path, rel: &str, from: &str, to: &str) {
    edit(w, rel, |b| {
        let s = String::from_utf8(b).unwrap();
        assert!(s.contains(from), "{rel} lacks {from:?}");
        s.replacen(from, to, 1).into_bytes()
    });
}

/// Flip one bit in the tensor data (the end of the file): every value stays finite, so only
/// the checksum can tell.
pub fn flip_bit(w: &Path, rel: &str) {
    edit(w, rel, |mut b| {
        let i = b.len() - 13;
        b[i] ^= 0x01;
        b
    });
}

/// The cut built-in LQR scenario: a crash in the middle of a flow sequence.
pub fn truncated_scenario() -> String {
    let text = std::fs::read_to_string(root().join("scenarios/lqr-infadp.yaml")).unwrap();
    let cut = text.find("init_low: [-1.0, -1").expect("scenario layout") + 18;
    text[..cut].to_string()
}

/// Put the LQR run's initial-state box at [lo, hi]² in its config.yaml.
pub fn set_init_box(w: &Path, lo: &str, hi: &str) {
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
pub fn read_only_run(w: &Path) {
    copy_tree(&w.join("runs/lqr"), &w.join("ro"));
    set_mode(&w.join("ro"), 0o555);
}

pub fn read_only_dir(w: &Path) {
    let d = w.join("ro");
    std::fs::create_dir(&d).unwrap();
    set_mode(&d, 0o555);
}

#[cfg(unix)]
pub fn set_mode(p: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).unwrap();
}

#[cfg(not(unix))]
pub fn set_mode(p: &Path, mode: u32) {
    let mut perm = std::fs::metadata(p).unwrap().permissions();
    perm.set_readonly(mode & 0o200 == 0);
    std::fs::set_permissions(p, perm).unwrap();
}

/// Root (and CAP_DAC_OVERRIDE) writes into a 0555 directory regardless. Then the case runs as
/// `nobody` where `setpriv` can drop to it, and is skipped (with the reason) where it cannot.
pub fn read_only_access(w: &Path) -> Result<Mode, String> {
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

/// One bad input. Its name is the name of its test function (`eval_run_missing`), printed with
/// dashes (`eval-run-missing`).
pub struct Case {
    pub args: &'static [&'static str],
    /// Every one of these must appear in the stderr line.
    pub expect: &'static [&'static str],
    pub setup: fn(&Path),
    /// How to run the case in the prepared dir, or why it cannot be run here.
    pub access: fn(&Path) -> Result<Mode, String>,
}

pub fn nothing(_: &Path) {}
pub fn normal(_: &Path) -> Result<Mode, String> {
    Ok(Mode::Normal)
}

pub const fn case(args: &'static [&'static str], expect: &'static [&'static str]) -> Case {
    Case {
        args,
        expect,
        setup: nothing,
        access: normal,
    }
}

pub const fn with(mut c: Case, setup: fn(&Path)) -> Case {
    c.setup = setup;
    c
}

/// Check one case; `Err` says everything that is wrong with it.
fn check(name: &str, c: &Case) -> Result<Option<String>, String> {
    let work = tempfile::tempdir().unwrap();
    copy_tree(fixture(), work.path());
    (c.setup)(work.path());
    let result = match (c.access)(work.path()) {
        Err(why) => Ok(Some(why)),
        Ok(mode) => {
            if mode == Mode::Nobody {
                println!("{}: runs as nobody (the tests run as root)", name);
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
            println!("{:<36} {err}", name);
            if bad.is_empty() {
                Ok(None)
            } else {
                Err(format!(
                    "{}: {}\n    args: {:?}\n    stderr: {}",
                    name,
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

/// Run one case as its own test: panic with everything that is wrong with it, or print why it
/// was skipped. `ident` is the test function's name.
pub fn run(ident: &str, c: Case) {
    let name = ident.replace('_', "-");
    match check(&name, &c) {
        Ok(None) => {}
        Ok(Some(why)) => println!("skipped {name}: {why}"),
        Err(e) => panic!("corpus case fails: {e}"),
    }
}
