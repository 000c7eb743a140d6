use anyhow::{Context, Result, bail};

use smode::algos::trainer;
use smode::rundir::{CONFIG_FILE, create_run_dir, now_secs, utc_stamp, write_atomic};
use smode::scenario::Scenario;

use crate::cli::{Cli, TrainArgs};

pub fn run(cli: &Cli, a: &TrainArgs) -> Result<()> {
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
    flag("env", a.env.clone());
    flag("net", a.net.clone());
    flag("algo", a.algo.clone());
    flag("steps", a.steps.map(|s| s.to_string()));
    flag("noise.level", a.noise.map(yaml_f64));
    flag("noise.kind", a.noise_kind.clone());
    flag("seed", cli.seed.map(|s| s.to_string()));
    // Flag values are strings for the YAML parser; quote names so `--env 1` stays a string.
    for (k, v) in overrides.iter_mut() {
        if matches!(k.as_str(), "env" | "net" | "algo" | "noise.kind") {
            *v = format!("'{}'", v.replace('\'', "''"));
        }
    }
    let sc = Scenario::load(a.scenario.as_deref(), &overrides)?;
    let algo = smode::algos::canonical_algo(sc.algo_name())?;

    let base = match &a.name {
        Some(n) => {
            if n.is_empty() || n.contains('/') || n.starts_with('.') {
                bail!("--name '{n}': use a plain directory name without '/'");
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
    let dir = create_run_dir(&cli.runs_dir(), &base).with_context(|| {
        format!(
            "cannot create a run directory under {}; pass a writable --out",
            cli.runs_dir().display()
        )
    })?;
    write_atomic(&dir.join(CONFIG_FILE), sc.to_yaml().as_bytes())?;
    if !cli.quiet {
        eprintln!(
            "smode: training {} on {} with {algo} for {} steps -> {}",
            sc.net,
            sc.env,
            sc.steps,
            dir.display()
        );
    }
    let outcome = trainer::train(&sc, &dir, cli.quiet)
        .with_context(|| format!("training run {}", dir.display()))?;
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

/// A float as YAML reads it (`NaN` would be a string; YAML spells it `.nan`).
fn yaml_f64(x: f64) -> String {
    if x.is_nan() {
        ".nan".into()
    } else if x.is_infinite() {
        if x > 0.0 {
            ".inf".into()
        } else {
            "-.inf".into()
        }
    } else {
        x.to_string()
    }
}
