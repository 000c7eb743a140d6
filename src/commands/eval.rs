use std::path::Path;

use anyhow::{Context, Result};

use smode::envs::{LevelArg, NoiseSpec};
use smode::kind::Kind;
use smode::lowpass::DeployFilters;
use smode::metrics::{Evaluation, FilterReport, evaluate_filter, evaluate_policy};
use smode::nets::NetKind;
use smode::rundir::{newest_run, write_atomic};
use smode::trained::{TrainedRun, load_run_with};

use crate::cli::{Cli, EvalArgs};

pub fn run(cli: &Cli, a: &EvalArgs) -> Result<()> {
    if a.episodes == 0 || a.episodes > 1_000_000 {
        anyhow::bail!(
            "--episodes must be between 1 and 1000000 (got {})",
            a.episodes
        );
    }
    let filters = DeployFilters {
        action: a.action_filter,
        obs: a.obs_filter,
    };
    filters.validate().map_err(anyhow::Error::msg)?;
    if let Some(c) = &a.controller {
        if !filters.is_empty() {
            anyhow::bail!(
                "--action-filter and --obs-filter filter a trained policy; drop them with --controller"
            );
        }
        return controller(cli, a, c);
    }
    refuse_controller_flags(cli, a)?;
    let (dir, newest) = match &a.run {
        Some(d) => (d.clone(), false),
        None => (newest_run(&cli.runs_dir())?, true),
    };
    let run = load(cli, a, &dir, newest)?;
    let noise = run
        .scenario
        .noise
        .with_overrides(a.noise_kind, a.noise.as_deref(), run.scenario.env)
        .map_err(anyhow::Error::msg)?;
    let seed = cli.seed.unwrap_or(run.scenario.seed);
    let leaf = leaf(&noise, &a.checkpoint, a.stateless)
        + &seed_suffix(seed, run.scenario.seed)
        + &filters.suffix();
    let out_dir = dir.join("eval").join(leaf);
    if let Some(file) = out_dir.ancestors().find(|p| p.is_file()) {
        anyhow::bail!(
            "cannot write {}: {} is a file, not a directory; move it out of the way",
            out_dir.display(),
            file.display()
        );
    }
    // After every check that can fail, so a failure stays one line.
    if newest {
        eprintln!(
            "smode: evaluating the newest run under {}: {}",
            cli.runs_dir().display(),
            dir.display()
        );
    }
    let (ev, filter) = evaluate_run(&run, a, noise.clone(), seed, &filters)?;
    write_results(&run, &out_dir, &noise, &ev, filter.as_ref(), &filters)?;
    summary(&run, a, &dir, &noise, &ev, filter.as_ref(), &out_dir);
    Ok(())
}

/// The two summary lines on stdout.
fn summary(
    run: &TrainedRun,
    a: &EvalArgs,
    dir: &Path,
    noise: &NoiseSpec,
    ev: &Evaluation,
    filter: Option<&FilterReport>,
    out_dir: &Path,
) {
    // Which checkpoint: during a live training `last` moves on between evaluations.
    let at = run
        .header
        .get("step")
        .map(|s| format!(" ({} checkpoint, step {s})", a.checkpoint))
        .unwrap_or_default();
    println!(
        "eval {}{at}  noise {} {}  episodes {}  TAR {:.3} ± {:.3}  fluctuation {:.5} ± {:.5}  -> {}",
        dir.display(),
        noise.kind,
        noise.level,
        a.episodes,
        ev.tar,
        ev.tar_std,
        ev.fluct,
        ev.fluct_std,
        out_dir.display()
    );
    if let Some(f) = filter {
        println!(
            "filter: stateless TAR {:.3}  fluctuation {:.5} (carried/stateless {:.3})  retention per step: {}",
            f.stateless.tar,
            f.stateless.fluct,
            ev.fluct / f.stateless.fluct,
            smode::nets::retention::describe(&f.layers)
        );
    }
}

/// The evaluation episodes; recurrent actors evaluated with their state carried also get the
/// filter diagnostics.
fn evaluate_run(
    run: &TrainedRun,
    a: &EvalArgs,
    noise: NoiseSpec,
    seed: u64,
    filters: &DeployFilters,
) -> Result<(Evaluation, Option<FilterReport>)> {
    let (mut env, mut rng, noise_seed) = run.eval_env(noise, seed)?;
    let actor = run.actor.as_ref();
    Ok(if a.stateless {
        let ev = evaluate_policy(actor, &mut env, a.episodes, &mut rng, true, filters)?;
        (ev, None)
    } else {
        evaluate_filter(actor, &mut env, a.episodes, &mut rng, noise_seed, filters)?
    })
}

/// The run, with the ODE state zeroed at every step under `--stateless`.
fn load(cli: &Cli, a: &EvalArgs, dir: &Path, newest: bool) -> Result<TrainedRun> {
    // The actors with an ODE state read this flag; the others have nothing to zero.
    let overrides: Vec<(String, String)> = if a.stateless {
        NetKind::all()
            .iter()
            .filter(|n| n.has_ode_state())
            .map(|n| (format!("nets.{n}.reset_state_every_step"), "true".into()))
            .collect()
    } else {
        Vec::new()
    };
    // A failed load of the newest run says which run it was.
    let run = match load_run_with(dir, &a.checkpoint, &overrides) {
        Ok(r) => r,
        Err(e) if newest => {
            return Err(anyhow::Error::new(e)
                .context(format!("the newest run under {}", cli.runs_dir().display())));
        }
        Err(e) => return Err(e.into()),
    };
    if a.stateless && !run.scenario.net.has_ode_state() {
        anyhow::bail!(
            "--stateless zeroes the ODE state of smode and ltc actors; {} is a {} run, drop --stateless",
            dir.display(),
            run.scenario.net
        );
    }
    Ok(run)
}

/// One folder per (noise, checkpoint, state protocol), so no evaluation overwrites another;
/// the default (last, carried) keeps the plain `<kind>-<level>` name.
/// Flags of `--controller` or of the newest-run lookup that would do nothing for a trained run.
fn refuse_controller_flags(cli: &Cli, a: &EvalArgs) -> Result<()> {
    if let Some(env) = a.env {
        anyhow::bail!(
            "--env {env} names the task of --controller; a trained run is evaluated on its own task, drop --env"
        );
    }
    if let (Some(run), Some(out)) = (&a.run, &cli.out) {
        anyhow::bail!(
            "--out {} names where to look for the newest run, and --run {} names the run; drop one",
            out.display(),
            run.display()
        );
    }
    Ok(())
}

/// `-seed<S>` for an evaluation at another seed than the run's own (`--seed`), so evaluations
/// at several seeds sit side by side instead of replacing each other.
pub(super) fn seed_suffix(seed: u64, run_seed: u64) -> String {
    match seed == run_seed {
        true => String::new(),
        false => format!("-seed{seed}"),
    }
}

fn leaf(noise: &NoiseSpec, checkpoint: &str, stateless: bool) -> String {
    let mut leaf = format!("{}-{}", noise.kind, noise.level);
    if checkpoint == "best" {
        leaf.push_str("-best");
    }
    if stateless {
        leaf.push_str("-stateless");
    }
    leaf
}

fn write_results(
    run: &TrainedRun,
    out_dir: &Path,
    noise: &NoiseSpec,
    ev: &smode::metrics::Evaluation,
    filter: Option<&FilterReport>,
    filters: &DeployFilters,
) -> Result<()> {
    std::fs::create_dir_all(out_dir).with_context(|| {
        format!(
            "cannot create {}; is the run directory writable?",
            out_dir.display()
        )
    })?;
    let provenance = smode::metrics::Provenance {
        checkpoint_step: run.header.get("step").and_then(|s| s.parse().ok()),
        trained_on: run.header.get(smode::checkpoint::KERNELS_KEY).cloned(),
        evaluated_on: smode::nets::kernels::matmul_kernels().to_string(),
    };
    let text = smode::metrics::eval_csv_with(noise, ev, filter, filters, Some(&provenance))?;
    write_atomic(&out_dir.join("eval.csv"), text.as_bytes())?;
    let optimal = run.optimal_return()?;
    let text = smode::metrics::episodes_csv(ev, |x0| optimal.as_ref().map(|f| f(x0)))?;
    write_atomic(&out_dir.join("episodes.csv"), text.as_bytes())?;
    Ok(())
}

/// `smode eval --controller mpc --env <task>`: the model-based baseline, no trained run.
fn controller(cli: &Cli, a: &EvalArgs, name: &str) -> Result<()> {
    if name != "mpc" {
        anyhow::bail!("unknown controller '{name}'; valid: mpc");
    }
    // Each of these is about a trained run: with a controller it would do nothing.
    let run_flag = [
        (a.run.is_some(), "--run"),
        (a.checkpoint != "last", "--checkpoint"),
        (a.stateless, "--stateless"),
        (a.noise_kind.is_some(), "--noise-kind"),
    ]
    .into_iter()
    .find(|(set, _)| *set);
    if let Some((_, flag)) = run_flag {
        anyhow::bail!(
            "{flag} is about a trained run; --controller evaluates a controller instead, drop one of them"
        );
    }
    let Some(env) = a.env else {
        anyhow::bail!("--controller mpc needs --env <task>, e.g. --env vehicle-dlc");
    };
    if a.noise
        .as_deref()
        .is_some_and(|n| LevelArg::parse(n) != Ok(LevelArg::Value(0.0)))
    {
        anyhow::bail!("the MPC baseline observes the true state (as in the paper); drop --noise");
    }
    let sc = smode::scenario::Scenario::load(None, &[("env".into(), env.to_string())])?;
    let seed = cli.seed.unwrap_or(sc.seed);
    let cfg = smode::control::mpc::MpcConfig::default();
    let ev = smode::control::mpc::evaluate_mpc(env, &sc.env_config, a.episodes, seed, &cfg)?;
    let out_dir = cli.runs_dir().join(format!("mpc-{env}"));
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create {}; pass a writable --out", out_dir.display()))?;
    let noise = NoiseSpec::default();
    write_atomic(
        &out_dir.join("eval.csv"),
        smode::metrics::eval_csv(&noise, &ev)?.as_bytes(),
    )?;
    write_atomic(
        &out_dir.join("episodes.csv"),
        smode::metrics::episodes_csv(&ev, |_| None)?.as_bytes(),
    )?;
    write_atomic(
        &out_dir.join("mpc.yaml"),
        serde_yaml_ng::to_string(&cfg)?.as_bytes(),
    )?;
    println!(
        "mpc {env}  episodes {}  TAR {:.3} ± {:.3}  fluctuation {:.5} ± {:.5}  -> {}",
        a.episodes,
        ev.tar,
        ev.tar_std,
        ev.fluct,
        ev.fluct_std,
        out_dir.display()
    );
    Ok(())
}
