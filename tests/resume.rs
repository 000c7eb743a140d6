//! Runs that survive: SIGKILL then `--resume` continues bit for bit, SIGINT writes a
//! checkpoint and says how to resume, resume refuses changed settings; and reproducibility:
//! the same seed gives the same progress.csv, also with several environments.

mod common;
use common::smode;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

fn spawn(args: &[&str], cwd: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_smode"))
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn smode")
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Every tensor's raw bytes (the metadata holds wall-clock times, so files differ as a whole).
fn tensors(path: &Path) -> HashMap<String, Vec<u8>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("valid safetensors");
    st.tensors()
        .into_iter()
        .map(|(n, v)| (n, v.data().to_vec()))
        .collect()
}

fn step_of(path: &Path) -> u64 {
    let bytes = std::fs::read(path).unwrap();
    let (_, md) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    md.metadata().as_ref().unwrap()["step"].parse().unwrap()
}

/// progress.csv without the wall-clock column.
fn progress(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(1);
            f.join(",")
        })
        .collect()
}

fn steps_column(dir: &Path) -> Vec<u64> {
    progress(dir)
        .iter()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

fn wait_for(path: &Path, child: &mut Child, limit: Duration) {
    let t0 = Instant::now();
    while !path.is_file() {
        if let Some(st) = child.try_wait().unwrap() {
            panic!("run ended ({st}) before {} appeared", path.display());
        }
        assert!(t0.elapsed() < limit, "{} never appeared", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A pseudo-random delay: the kill lands at a different step on every test run, as the issue
/// asks; the value is printed so a failure can be replayed.
fn random_delay(max_ms: u64) -> Duration {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as u64;
    let ms = (nanos.wrapping_mul(6364136223846793005) >> 33) % max_ms;
    eprintln!("kill delay {ms} ms after the first checkpoint");
    Duration::from_millis(ms)
}

fn with_name<'a>(args: &[&'a str], name: &'a str) -> Vec<&'a str> {
    let mut v = vec!["--out", "runs", "--quiet", "train"];
    v.extend_from_slice(args);
    v.extend_from_slice(&["--name", name]);
    v
}

/// Train `args` uninterrupted, and again killed with SIGKILL at a random moment after the first
/// checkpoint and resumed: the CSVs (but wall time) and every final tensor must be identical.
fn kill_and_resume(args: &[&str], max_delay_ms: u64) {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let mut full = with_name(args, "full");
    full.push("--save-buffer");
    ok(&smode(&full, cwd), "uninterrupted run");

    let mut part = with_name(args, "part");
    part.push("--save-buffer");
    let started = Instant::now();
    let mut child = spawn(&part, cwd);
    let run: PathBuf = cwd.join("runs/part");
    wait_for(
        &run.join("checkpoints/last.safetensors"),
        &mut child,
        Duration::from_secs(120),
    );
    // The first checkpoint comes a tenth or less into these runs: three times the time it took
    // keeps the kill inside the run however fast the machine is (a fast one finished a run
    // within a fixed 1.5 s).
    let to_first = started.elapsed().as_millis() as u64;
    std::thread::sleep(random_delay(max_delay_ms.min(3 * to_first).max(1)));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run finished before it could be killed; make it longer"
    );
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let killed_at = step_of(&run.join("checkpoints/last.safetensors"));
    eprintln!("killed; last checkpoint at step {killed_at}");

    let o = smode(
        &[
            "--out",
            "runs",
            "--quiet",
            "train",
            "--resume",
            "runs/part",
            "--save-buffer",
        ],
        cwd,
    );
    ok(&o, "resumed run");

    let full_dir = cwd.join("runs/full");
    let steps = steps_column(&run);
    let mut sorted = steps.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(steps, sorted, "steps duplicated or out of order: {steps:?}");
    assert_eq!(steps, steps_column(&full_dir), "steps missing");
    assert_eq!(
        progress(&run),
        progress(&full_dir),
        "progress.csv differs from the uninterrupted run"
    );
    let (a, b) = (
        tensors(&full_dir.join("checkpoints/last.safetensors")),
        tensors(&run.join("checkpoints/last.safetensors")),
    );
    assert_eq!(a.len(), b.len());
    let differ: Vec<&String> = a.keys().filter(|k| a.get(*k) != b.get(*k)).collect();
    assert!(differ.is_empty(), "tensors differ after resume: {differ:?}");
}

#[test]
#[ignore = "slow tier: two 6000-step SmODE INFADP trainings, ~40 s"]
fn sigkill_then_resume_is_bit_identical_lqr_infadp() {
    kill_and_resume(
        &[
            "--env",
            "lqr",
            "--net",
            "smode",
            "--steps",
            "6000",
            "--set",
            "eval.interval=500",
            "--set",
            "eval.episodes=2",
        ],
        1500,
    );
}

/// INFADP with the closed-loop noise penalty: its twin rollouts draw nothing, so a resumed run
/// continues exactly.
#[test]
#[ignore = "slow tier: two 6000-step SmODE INFADP trainings, ~40 s"]
fn sigkill_then_resume_is_bit_identical_lqr_infadp_loop_noise() {
    kill_and_resume(
        &[
            "--env",
            "lqr",
            "--net",
            "smode",
            "--noise",
            "0.1",
            "--steps",
            "6000",
            "--set",
            "eval.interval=500",
            "--set",
            "eval.episodes=2",
            "--set",
            "infadp.loop_noise_penalty=1",
        ],
        1500,
    );
}

/// INFADP's rollouts from the stored actor state: the buffer's stored states survive the kill.
#[test]
#[ignore = "slow tier: two 6000-step SmODE INFADP trainings, ~40 s"]
fn sigkill_then_resume_is_bit_identical_lqr_infadp_stored_state() {
    kill_and_resume(
        &[
            "--env",
            "lqr",
            "--net",
            "smode",
            "--steps",
            "6000",
            "--set",
            "eval.interval=500",
            "--set",
            "eval.episodes=2",
            "--set",
            "infadp.rollout_state=stored",
        ],
        1500,
    );
}

#[test]
fn sigkill_then_resume_is_bit_identical_hopper_dsac() {
    // MuJoCo mid-episode (simulator snapshot, warm start), DSAC-T's σ̄ and noise streams.
    kill_and_resume(
        &[
            "--env",
            "hopper",
            "--net",
            "mlp",
            "--algo",
            "dsac",
            "--steps",
            "6000",
            "--set",
            "eval.interval=500",
            "--set",
            "eval.episodes=1",
            "--set",
            "dsac.critic_hidden=[32,32]",
            "--set",
            "dsac.warmup_steps=300",
            "--set",
            "dsac.batch_size=32",
            "--set",
            "dsac.env_steps_per_update=2",
        ],
        1500,
    );
}

#[test]
fn sigkill_then_resume_is_bit_identical_with_stored_actor_state() {
    // DSAC-T with a SmODE actor under the stored-state protocol and a burn-in: the buffer's
    // stored states and episode links are part of what must come back exactly.
    kill_and_resume(
        &[
            "--env",
            "lqr",
            "--net",
            "smode",
            "--algo",
            "dsac",
            "--steps",
            "5000",
            "--set",
            "eval.interval=500",
            "--set",
            "eval.episodes=1",
            "--set",
            "dsac.critic_hidden=[32,32]",
            "--set",
            "dsac.warmup_steps=300",
            "--set",
            "dsac.batch_size=32",
            "--set",
            "dsac.env_steps_per_update=2",
            "--set",
            "dsac.actor_state=stored",
            "--set",
            "dsac.burn_in=4",
        ],
        1500,
    );
}

/// Start a long LQR run, send `signal` once it is training, return the run's step at the
/// checkpoint after checking the exit status and the one-line message.
fn stop_with(signal: &str, cwd: &Path) -> u64 {
    let args = with_name(
        &[
            "--env",
            "lqr",
            "--net",
            "mlp",
            "--steps",
            "200000",
            "--set",
            "eval.interval=100000",
        ],
        "r",
    );
    let mut child = spawn(&args, cwd);
    let run = cwd.join("runs/r");
    wait_for(
        &run.join("config.yaml"),
        &mut child,
        Duration::from_secs(60),
    );
    std::thread::sleep(Duration::from_millis(800));
    assert!(child.try_wait().unwrap().is_none(), "run ended early");
    let st = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "exit code after {signal}");
    let err = String::from_utf8_lossy(&out.stderr);
    let last = err.trim().lines().last().unwrap_or_default().to_string();
    assert!(
        last.contains("interrupted at step")
            && last.contains("smode train --resume runs/r")
            && !err.contains("panicked"),
        "message: {err}"
    );
    let step = step_of(&run.join("checkpoints/last.safetensors"));
    assert!(
        last.contains(&format!("step {step};")),
        "message names step {step}: {last}"
    );
    assert!(step > 0 && step < 100_000, "interrupted at step {step}");
    step
}

#[test]
fn sigterm_writes_a_checkpoint_too() {
    let tmp = tempfile::tempdir().unwrap();
    stop_with("-TERM", tmp.path());
}

#[test]
fn sigint_writes_a_checkpoint_and_says_how_to_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let step = stop_with("-INT", cwd);
    let run = cwd.join("runs/r");
    let ckpt = run.join("checkpoints/last.safetensors");

    // What a second signal can leave: temp files cut off before their rename, here by a writer
    // that no longer runs (4294967295 is above any pid_max). The resumed run's writes of those
    // files remove them (docs/reliability.md).
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| {
            h.trim()
                .chars()
                .map(
                    |c| match c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                        true => c,
                        false => '_',
                    },
                )
                .collect::<String>()
        });
    let cut_off: Vec<_> = match &host {
        Some(h) => vec![
            run.join(format!(".config.yaml.tmp4294967295-3@{h}")),
            run.join(format!("checkpoints/.last.safetensors.tmp4294967295-4@{h}")),
        ],
        None => vec![],
    };
    for f in &cut_off {
        std::fs::write(f, b"torn").unwrap();
    }

    // It continues (a short budget so the test stays quick): only --steps may change.
    let target = (step + 300).to_string();
    let o = smode(
        &[
            "--out", "runs", "--quiet", "train", "--resume", "runs/r", "--steps", &target,
        ],
        cwd,
    );
    ok(&o, "resume after SIGINT");
    assert_eq!(step_of(&ckpt).to_string(), target);
    for f in &cut_off {
        assert!(!f.exists(), "{} is left after the resume", f.display());
    }
    let config = std::fs::read_to_string(run.join("config.yaml")).unwrap();
    assert!(config.contains(&format!("steps: {target}")), "{config}");
}

#[test]
fn resume_refuses_changes_and_finished_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let args = with_name(
        &[
            "--env",
            "lqr",
            "--net",
            "mlp",
            "--steps",
            "400",
            "--set",
            "eval.interval=200",
            "--set",
            "eval.episodes=1",
        ],
        "r",
    );
    ok(&smode(&args, cwd), "short run");
    let before = std::fs::read(cwd.join("runs/r/progress.csv")).unwrap();
    let one_line_error = |extra: &[&str], needle: &str| {
        let mut a = vec!["--out", "runs", "train", "--resume", "runs/r"];
        a.extend_from_slice(extra);
        let o = smode(&a, cwd);
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{extra:?}: {err}");
        assert!(err.contains(needle), "{extra:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    };
    one_line_error(&["--net", "smode"], "net would change from mlp to smode");
    one_line_error(&["--set", "infadp.actor_lr=1e-2"], "infadp.actor_lr");
    one_line_error(&["--noise", "0.3"], "noise.level");
    one_line_error(&["--seed", "7"], "seed would change");
    one_line_error(&[], "already reached step 400");
    let o = smode(&["--out", "runs", "train", "--resume", "runs/nope"], cwd);
    assert_eq!(o.status.code(), Some(2));
    // --out names the folder that holds runs: another one would be ignored, so it is refused.
    let o = smode(
        &[
            "--out",
            "elsewhere",
            "train",
            "--resume",
            "runs/r",
            "--steps",
            "800",
        ],
        cwd,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--out elsewhere does not hold runs/r"),
        "{err}"
    );
    assert!(!cwd.join("elsewhere").exists());
    assert_eq!(
        std::fs::read(cwd.join("runs/r/progress.csv")).unwrap(),
        before,
        "a refused resume must not touch the run"
    );
    // A damaged progress.csv (emptied, a row cut short, another header, gone though the run
    // evaluated) is refused before the raised budget reaches config.yaml: the run's files stay
    // as they were.
    let config = std::fs::read(cwd.join("runs/r/config.yaml")).unwrap();
    let text = String::from_utf8(before.clone()).unwrap();
    let header = text.lines().next().unwrap();
    for (damaged, needle) in [
        (String::new(), "progress.csv is empty"),
        (
            format!("{header}\n200\n"),
            "has a row of 1 fields under a header of",
        ),
        (text.replacen("step,", "stp,", 1), "has another header"),
        (
            format!("{header}\n"),
            "has no row for the evaluation at step 200",
        ),
        (
            format!("{header}\n{}\n", text.lines().nth(2).unwrap()),
            "has no row for the evaluation at step 200",
        ),
    ] {
        std::fs::write(cwd.join("runs/r/progress.csv"), &damaged).unwrap();
        // Not quiet: what a resume announces comes only once its checks have passed.
        one_line_error(&["--steps", "800"], needle);
        assert_eq!(
            std::fs::read(cwd.join("runs/r/config.yaml")).unwrap(),
            config,
            "{needle}: the refused resume rewrote config.yaml"
        );
        assert_eq!(
            std::fs::read_to_string(cwd.join("runs/r/progress.csv")).unwrap(),
            damaged
        );
    }
    std::fs::remove_file(cwd.join("runs/r/progress.csv")).unwrap();
    one_line_error(&["--steps", "800", "--quiet"], "progress.csv is missing");
    assert_eq!(
        std::fs::read(cwd.join("runs/r/config.yaml")).unwrap(),
        config
    );
    assert!(!cwd.join("runs/r/progress.csv").exists());
    std::fs::write(cwd.join("runs/r/progress.csv"), &before).unwrap();
    // While another process holds the run (here this test, through the same advisory lock on
    // the directory that smode takes), a resume is refused and writes nothing.
    {
        let held = std::fs::File::open(cwd.join("runs/r")).unwrap();
        held.try_lock().unwrap();
        one_line_error(
            &["--steps", "800", "--quiet"],
            "runs/r is in use by another smode process (training)",
        );
        assert_eq!(
            std::fs::read(cwd.join("runs/r/progress.csv")).unwrap(),
            before
        );
        assert_eq!(
            std::fs::read(cwd.join("runs/r/config.yaml")).unwrap(),
            config
        );
    }
    // Without a saved buffer the run still continues (refilling the buffer first).
    let o = smode(
        &[
            "--out", "runs", "--quiet", "train", "--resume", "runs/r", "--steps", "800",
        ],
        cwd,
    );
    ok(&o, "resume without buffer");
    assert_eq!(steps_column(&cwd.join("runs/r")), vec![200, 400, 600, 800]);
}

/// A run whose saved replay buffer is gone or damaged cannot continue as its checkpoint says: one
/// line names the buffer and the fix, and the run's files stay as they were.
#[test]
fn a_missing_or_damaged_replay_buffer_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let mut args = with_name(
        &[
            "--env",
            "lqr",
            "--net",
            "mlp",
            "--steps",
            "400",
            "--set",
            "eval.interval=200",
        ],
        "r",
    );
    args.extend(["--set", "eval.episodes=1", "--save-buffer"]);
    ok(&smode(&args, cwd), "short run");
    let run = cwd.join("runs/r");
    let buffer = run.join("checkpoints/replay-400.safetensors");
    let saved = std::fs::read(&buffer).unwrap();
    let files = || {
        let mut v: Vec<(String, Vec<u8>)> = [
            "config.yaml",
            "progress.csv",
            "checkpoints/last.safetensors",
        ]
        .iter()
        .map(|f| (f.to_string(), std::fs::read(run.join(f)).unwrap()))
        .collect();
        v.push(("buffer".into(), std::fs::read(&buffer).unwrap_or_default()));
        v
    };
    let refused = |needle: &str| {
        let before = files();
        let o = smode(
            &[
                "--out", "runs", "train", "--resume", "runs/r", "--steps", "800",
            ],
            cwd,
        );
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains(needle) && err.contains("restore the file from a copy"),
            "{err}"
        );
        assert!(files() == before, "a refused resume changed the run");
    };
    std::fs::remove_file(&buffer).unwrap();
    refused("replay-400.safetensors: the replay buffer saved with last.safetensors is missing");
    std::fs::write(&buffer, &saved[..saved.len() / 2]).unwrap();
    refused("the replay buffer saved with last.safetensors is truncated or corrupted");
    std::fs::write(&buffer, &saved).unwrap();
    let o = smode(
        &[
            "--out", "runs", "--quiet", "train", "--resume", "runs/r", "--steps", "600",
        ],
        cwd,
    );
    ok(&o, "resume with the buffer restored");
}

/// A run that saved its buffer keeps saving it when resumed without `--save-buffer`: the resumed
/// run writes its own step's buffer, drops the older one, and stays bit-identical to an
/// uninterrupted run.
#[test]
fn resume_without_the_flag_keeps_saving_the_buffer() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let base = [
        "--env",
        "lqr",
        "--net",
        "mlp",
        "--set",
        "eval.interval=200",
        "--set",
        "eval.episodes=1",
        "--save-buffer",
    ];
    let run = |name: &str, steps: &str| {
        let mut a = base.to_vec();
        a.extend_from_slice(&["--steps", steps]);
        ok(&smode(&with_name(&a, name), cwd), name);
    };
    run("full", "800");
    run("r", "400");
    let ckpts = cwd.join("runs/r/checkpoints");
    assert!(ckpts.join("replay-400.safetensors").is_file());
    let o = smode(
        &[
            "--out", "runs", "--quiet", "train", "--resume", "runs/r", "--steps", "800",
        ],
        cwd,
    );
    ok(&o, "resume without --save-buffer");
    assert!(
        ckpts.join("replay-800.safetensors").is_file(),
        "the resumed run stopped saving its buffer"
    );
    assert!(!ckpts.join("replay-400.safetensors").exists());
    let full = cwd.join("runs/full");
    assert_eq!(progress(&cwd.join("runs/r")), progress(&full));
    assert_eq!(
        tensors(&ckpts.join("last.safetensors")),
        tensors(&full.join("checkpoints/last.safetensors"))
    );
}

/// SmODE runs log a stateless evaluation beside the carried one; a run whose progress.csv was
/// written before those columns existed resumes in its own layout instead of being refused.
/// `runs/r`: SmODE on LQR for 400 steps, evaluated (2 episodes) at 200 and 400.
fn short_smode_run(cwd: &Path) {
    let args = with_name(
        &[
            "--env",
            "lqr",
            "--net",
            "smode",
            "--steps",
            "400",
            "--set",
            "eval.interval=200",
            "--set",
            "eval.episodes=2",
        ],
        "r",
    );
    ok(&smode(&args, cwd), "short smode run");
}

#[test]
fn resume_keeps_a_progress_csv_without_the_stateless_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    short_smode_run(cwd);
    let csv = cwd.join("runs/r/progress.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let n = header.len();
    assert_eq!(
        &header[n - 4..],
        &[
            "eval_tar_stateless",
            "eval_tar_stateless_std",
            "eval_fluctuation_stateless",
            "eval_fluctuation_stateless_std"
        ]
    );
    // What an older smode wrote: the same rows without the last four columns.
    let old: String = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), n, "{l}");
            f[..n - 4].join(",") + "\n"
        })
        .collect();
    std::fs::write(&csv, &old).unwrap();
    let o = smode(
        &[
            "--out", "runs", "--quiet", "train", "--resume", "runs/r", "--steps", "600",
        ],
        cwd,
    );
    ok(&o, "resume of an old-layout run");
    let after = std::fs::read_to_string(&csv).unwrap();
    assert!(after.starts_with(&old), "the old rows changed:\n{after}");
    let lines: Vec<&str> = after.lines().collect();
    assert_eq!(lines.len(), 4, "{after}");
    assert_eq!(lines[3].split(',').count(), n - 4, "{after}");
    assert!(lines[3].starts_with("600,"), "{after}");
}

/// The same seed reproduces the first 10k steps of progress.csv (one thread)
/// on Walker2d with DSAC-T: updates start at step 1000 so most of the 10k steps train.
#[test]
#[ignore = "slow tier: two 10k-step Walker2d DSAC-T trainings, ~1.5 min"]
fn same_seed_same_first_10k_steps_walker2d_dsac() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let base = [
        "--env",
        "walker2d",
        "--net",
        "mlp",
        "--algo",
        "dsac",
        "--steps",
        "10000",
        "--seed",
        "3",
        "--set",
        "eval.interval=2500",
        "--set",
        "eval.episodes=2",
        "--set",
        "dsac.warmup_steps=1000",
        "--set",
        "dsac.critic_hidden=[64,64]",
        "--set",
        "dsac.env_steps_per_update=4",
    ];
    for name in ["a", "b"] {
        let mut a = vec!["--threads", "1"];
        a.extend(with_name(&base, name));
        ok(&smode(&a, cwd), "walker2d run");
    }
    let (a, b) = (progress(&cwd.join("runs/a")), progress(&cwd.join("runs/b")));
    assert_eq!(a.len(), 5, "{a:?}");
    assert_eq!(a, b, "same seed, different progress.csv");
    let updates: u64 = a[4].split(',').nth(1).unwrap().parse().unwrap();
    assert_eq!(updates, 2250, "updates in 10k steps");
}

/// `--num-envs 3`: several environments on worker threads are still reproducible, and the step
/// budget is exact even when it is not a multiple of the number of environments.
#[test]
fn num_envs_is_reproducible_and_counts_steps_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let base = [
        "--env",
        "hopper",
        "--net",
        "smode",
        "--algo",
        "sac",
        "--num-envs",
        "3",
        "--steps",
        "2000",
        "--set",
        "eval.interval=1000",
        "--set",
        "eval.episodes=1",
        "--set",
        "sac.critic_hidden=[32,32]",
        "--set",
        "sac.warmup_steps=500",
        "--set",
        "sac.batch_size=32",
    ];
    for name in ["a", "b"] {
        ok(&smode(&with_name(&base, name), cwd), "num-envs run");
    }
    let (a, b) = (progress(&cwd.join("runs/a")), progress(&cwd.join("runs/b")));
    assert_eq!(a, b);
    // Evaluations at the first iteration at or past each interval; the last at exactly 2000.
    assert_eq!(steps_column(&cwd.join("runs/a")), vec![1002, 2000]);
    let config = std::fs::read_to_string(cwd.join("runs/a/config.yaml")).unwrap();
    assert!(config.contains("num_envs: 3"), "{config}");
}

/// A physics fault (here: an absurd velocity put into the simulator through a restored
/// snapshot) ends the training episode, is counted, and the count survives save/restore.
#[test]
fn physics_faults_are_counted_by_the_training_envs() {
    use smode::algos::collect::Envs;
    // As the binary does: MuJoCo would otherwise append its warning to MUJOCO_LOG.TXT in the
    // working directory (the repository, under cargo test).
    // SAFETY: MuJoCo's logger is configured before this test's simulator steps.
    unsafe {
        use mujoco_rs::prelude::{log_config, set_log_config};
        set_log_config(log_config().with_logto_file(false));
    }
    let sc = smode::scenario::Scenario {
        env: "hopper".parse().unwrap(),
        ..Default::default()
    };
    let mut envs = Envs::new(sc.env, &sc.env_config, &sc.noise, sc.seed, sc.num_envs).unwrap();
    let mut tensors = HashMap::new();
    let mut state = envs.save(&mut tensors);
    // Hopper: nq 6, nv 6; qvel starts at index 6 of the snapshot.
    state["slots"][0]["snapshot"][6] = serde_json::json!(1e200);
    envs.restore(&state, &tensors).unwrap();
    let out = envs.step(&[vec![0.0; 3]], 1, false).unwrap();
    assert!(out[0].terminated, "a fault ends the episode");
    assert_eq!(envs.faults, 1);
    assert_eq!(envs.episodes, 1);
    let saved = envs.save(&mut tensors);
    let mut again = Envs::new(sc.env, &sc.env_config, &sc.noise, sc.seed, sc.num_envs).unwrap();
    again.restore(&saved, &tensors).unwrap();
    assert_eq!(again.faults, 1);
}

/// Every checkpoint names the matrix-kernel families and the thread counts that trained it, a run
/// resumed on another family or count says so and keeps both, and eval.csv records the
/// checkpoint's step and families.
#[test]
fn checkpoints_and_eval_csv_record_the_kernel_families() {
    use ::smode::checkpoint::{self, KERNELS_KEY};
    let here = ::smode::nets::kernels::matmul_kernels();
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    short_smode_run(cwd);
    let ckpt = cwd.join("runs/r/checkpoints");
    let entry = |file: &str| checkpoint::verify(&ckpt.join(file)).unwrap()[KERNELS_KEY].clone();
    assert_eq!(entry("last.safetensors"), here);
    assert_eq!(entry("best.safetensors"), here);

    // The same run as if trained elsewhere up to here: a family this machine does not have.
    common::set_checkpoint_entry(&ckpt.join("last.safetensors"), KERNELS_KEY, "other-family");
    let o = smode(
        &[
            "--out", "runs", "--quiet", "train", "--resume", "runs/r", "--steps", "600",
        ],
        cwd,
    );
    ok(&o, "resume on another family");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("up to step 400 on other-family matrix kernels")
            && err.contains(&format!("continues on {here}")),
        "{err}"
    );
    assert_eq!(entry("last.safetensors"), format!("other-family;{here}"));

    // The thread counts likewise: continued with two threads, the run says so and keeps both.
    let threads =
        |file: &str| checkpoint::verify(&ckpt.join(file)).unwrap()[checkpoint::THREADS_KEY].clone();
    assert_eq!(threads("last.safetensors"), "1");
    let o = smode(
        &[
            "--out",
            "runs",
            "--quiet",
            "--threads",
            "2",
            "train",
            "--resume",
            "runs/r",
            "--steps",
            "800",
        ],
        cwd,
    );
    ok(&o, "resume with another thread count");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("up to step 600 with 1 compute threads and continues with 2")
            && err.contains("pass --threads 1"),
        "{err}"
    );
    assert!(!err.contains("matrix kernels"), "{err}");
    assert_eq!(threads("last.safetensors"), "1;2");
    let o = smode(
        &[
            "--out",
            "runs",
            "--quiet",
            "--threads",
            "2",
            "train",
            "--resume",
            "runs/r",
            "--steps",
            "1000",
        ],
        cwd,
    );
    ok(&o, "resume at the same count");
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    let o = smode(
        &["--quiet", "eval", "--run", "runs/r", "--episodes", "2"],
        cwd,
    );
    ok(&o, "eval");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("(last checkpoint, step 1000)"), "{out}");
    let eval_dir = std::fs::read_dir(cwd.join("runs/r/eval"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let text = std::fs::read_to_string(eval_dir.join("eval.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let cols: Vec<&str> = lines[0].split(',').collect();
    let vals: Vec<&str> = lines[1].split(',').collect();
    let n = cols.len();
    assert_eq!(
        &cols[n - 3..],
        &[
            "checkpoint_step",
            "trained_on_kernels",
            "evaluated_on_kernels"
        ]
    );
    assert_eq!(
        &vals[n - 3..],
        &["1000", &format!("other-family;{here}"), here],
        "{text}"
    );
}
