use std::path::Path;

use anyhow::{Context, Result, bail};

use smode::rundir::{CONFIG_FILE, create_run_dir, is_run_dir, now_secs, utc_stamp, write_atomic};
use smode::scenario::Scenario;
use smode::trainer::{self, TrainOptions};

use crate::cli::{Cli, TrainArgs};

pub fn run(cli: &Cli, a: &TrainArgs) -> Result<()> {
    let overrides = overrides(cli, a)?;
    if let Some(dir) = &a.resume {
        return resume(cli, a, dir, &overrides);
    }
    let sc = Scenario::load(a.scenario.as_deref(), &overrides)?;
    let algo = sc.algo();

    let base = match &a.name {
        Some(n) => {
            if n.is_empty() || n.contains('/') || n.starts_with('.') || n.contains(char::is_control)
            {
                bail!(
                    "--name {n:?}: use a plain directory name, without '/', a leading '.' or control characters"
                );
            }
            n.clone()
        }
        None => format!(
            "{}-{}-s{}-{}",
            sc.env,
            sc.net,
            sc.seed,
            utc_stamp(now_secs())
        ),
    };
    if is_run_dir(&cli.runs_dir()) {
        bail!(
            "--out {} is a run's directory; --out takes the directory that holds runs (e.g. its parent), and --resume continues a run",
            cli.runs_dir().display()
        );
    }
    let dir = create_run_dir(&cli.runs_dir(), &base).with_context(|| {
        format!(
            "cannot create a run directory under {}; pass a writable --out",
            cli.runs_dir().display()
        )
    })?;
    write_atomic(&dir.join(CONFIG_FILE), sc.to_yaml().as_bytes())?;
    let announce = || {
        if !cli.quiet {
            eprintln!(
                "smode: training {} on {} with {algo} for {} steps -> {} (matrix kernels: {})",
                sc.net,
                sc.env,
                sc.steps,
                dir.display(),
                smode::nets::kernels::matmul_kernels()
            );
        }
    };
    run_training(cli, a, &sc, &dir, false, announce)
}

/// The scenario overrides the flags make: each `--set KEY=VALUE`, then the named flags.
fn overrides(cli: &Cli, a: &TrainArgs) -> Result<Vec<(String, String)>> {
    let mut overrides = Vec::new();
    for kv in &a.set {
        let Some((k, v)) = kv.split_once('=') else {
            bail!("--set {kv}: expected KEY=VALUE, e.g. --set infadp.actor_lr=3e-4");
        };
        overrides.push((k.trim().to_string(), v.to_string()));
    }
    let mut flag = |k: &str, v: Option<String>| {
        if let Some(v) = v {
            overrides.push((k.to_string(), v));
        }
    };
    flag("env", a.env.map(|k| k.to_string()));
    flag("net", a.net.map(|k| k.to_string()));
    flag("algo", a.algo.map(|k| k.to_string()));
    flag("steps", a.steps.map(|s| s.to_string()));
    // Quoted: the scenario resolves a level name against the final task and checks numbers there.
    flag(
        "noise.level",
        a.noise
            .as_ref()
            .map(|v| format!("'{}'", v.replace('\'', "''"))),
    );
    flag("noise.kind", a.noise_kind.map(|k| k.to_string()));
    flag("seed", cli.seed.map(|s| s.to_string()));
    flag("num_envs", a.num_envs.map(|n| n.to_string()));
    if a.steps == Some(0) {
        bail!("--steps must be at least 1");
    }
    Ok(overrides)
}

/// `--resume DIR`: the run's own config.yaml, with only the step budget allowed to change.
fn resume(cli: &Cli, a: &TrainArgs, dir: &Path, overrides: &[(String, String)]) -> Result<()> {
    if a.scenario.is_some() {
        bail!("--resume continues with the run's own config.yaml; drop --scenario");
    }
    if a.name.is_some() {
        bail!("--resume continues the run in its own directory; drop --name");
    }
    // A missing run is named as such below.
    if let Some(out) = cli.out.as_ref().filter(|_| dir.is_dir()) {
        // --out may name the folder that holds the run (as it did when the run started); any
        // other folder would be ignored.
        // The run's own path made absolute first: `--resume .` has "" as its parent.
        let parent = std::fs::canonicalize(dir)
            .ok()
            .and_then(|d| d.parent().map(Path::to_path_buf));
        let holds = match (std::fs::canonicalize(out), parent) {
            (Ok(o), Some(p)) => o == p,
            _ => false,
        };
        if !holds {
            bail!(
                "--out {} does not hold {}; --resume continues the run in its own directory, drop --out",
                out.display(),
                dir.display()
            );
        }
    }
    let cfg = dir.join(CONFIG_FILE);
    if cfg.exists() && !cfg.is_file() {
        bail!(
            "--resume {}: its {CONFIG_FILE} is not a file (a directory?); restore the run's config.yaml or retrain",
            dir.display()
        );
    }
    if !cfg.is_file() {
        bail!(
            "--resume {}: no {CONFIG_FILE} there; pass the directory of a run made by smode train",
            dir.display()
        );
    }
    let original = Scenario::load_saved(&cfg, &[])?;
    let wanted = Scenario::load_saved(&cfg, overrides)?;
    if let Some((key, was, now)) = original.first_difference(&wanted) {
        bail!(
            "--resume: {key} would change from {was} to {now}; only --steps may change when resuming"
        );
    }
    let at = smode::trainer::resume::continuable(dir, wanted.steps).map_err(|e| match e {
        // A damaged checkpoint names itself; the two plain refusals say which flag they answer.
        smode::Error::Config(msg) => anyhow::anyhow!("--resume: {msg}"),
        other => other.into(),
    })?;
    let announce = || {
        // A warning, not a refusal: the run goes on correctly, only not as it would have there.
        let (kernels, threads) = (at.kernels.as_deref(), at.threads.as_deref());
        for note in super::kernel_note::on_resume(dir, at.step, kernels, threads) {
            eprintln!("{note}");
        }
        if !cli.quiet {
            eprintln!(
                "smode: resuming {} on {} from step {} up to step {} in {}",
                wanted.net,
                wanted.env,
                at.step,
                wanted.steps,
                dir.display()
            );
        }
    };
    run_training(cli, a, &wanted, dir, true, announce)
}

/// Train the run in `dir`; `announce` says what starts once every check of the run has passed,
/// so a refused run prints only its error.
fn run_training(
    cli: &Cli,
    a: &TrainArgs,
    sc: &Scenario,
    dir: &Path,
    resume: bool,
    announce: impl FnOnce(),
) -> Result<()> {
    // First Ctrl-C / SIGTERM: finish the step, checkpoint, exit 130. A second one quits at once
    // (every file is written atomically, so that loses only the steps since the checkpoint).
    let stop =
        super::signal::stop_on_signal(cli.quiet, "stopping after this step to write a checkpoint")?;
    let opts = TrainOptions {
        quiet: cli.quiet,
        resume,
        save_buffer: a.save_buffer,
        stop: Some(stop),
    };
    // Two processes training one run would each overwrite the other's files.
    let _claim = smode::rundir::DirLock::acquire(dir, "training")?;
    let context = || format!("training run {}", dir.display());
    let trainer = trainer::prepare(sc, dir, &opts).with_context(context)?;
    announce();
    let outcome = trainer.run().with_context(context)?;
    println!(
        "run {}  steps {}  eval TAR {:.3}  fluctuation {:.5}  best TAR {:.3}  wall {:.1}s",
        dir.display(),
        outcome.steps,
        outcome.final_tar,
        outcome.final_fluct,
        outcome.best_tar,
        outcome.wall_s
    );
    Ok(())
}
