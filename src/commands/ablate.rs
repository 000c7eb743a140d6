use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde_yaml_ng::Value;

use smode::ablation::{self, AblationConfig, What};
use smode::rundir::write_atomic;

use crate::cli::{AblateArgs, Cli};

pub fn run(cli: &Cli, a: &AblateArgs) -> Result<()> {
    let flag_what = a.what.as_deref().map(What::parse).transpose()?;
    let flag_env = a
        .env
        .as_deref()
        .map(smode::envs::canonical_env)
        .transpose()?;
    let (origin, text) = match &a.config {
        Some(p) => (
            p.display().to_string(),
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
        ),
        None => {
            let env = flag_env.unwrap_or("lqr");
            let what = flag_what.unwrap_or(What::Regularisers);
            match smode::scenario::builtin_ablation(env, what) {
                Some((name, text)) => (name.to_string(), text.to_string()),
                None => {
                    let other: Vec<&str> = What::ALL
                        .iter()
                        .filter(|w| smode::scenario::builtin_ablation(env, **w).is_some())
                        .map(What::as_str)
                        .collect();
                    if other.is_empty() {
                        bail!("no built-in ablation grid for {env}; pass --config <grid.yaml>");
                    }
                    bail!(
                        "no built-in ablation grid for {env} --what {}; {env} has --what {}, \
                         or pass --config <grid.yaml>",
                        what.as_str(),
                        other.join(", ")
                    );
                }
            }
        }
    };
    let mut cfg: AblationConfig =
        serde_yaml_ng::from_str(&text).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
    // A grid that names its task or its ablation is for that one only: a flag saying otherwise
    // is a mistake, not an override (table1-vehicle.yaml trains networks, not regularisers).
    let declared_env = serde_yaml_ng::from_str::<Value>(&text)
        .ok()
        .and_then(|v| v.get("env").and_then(Value::as_str).map(str::to_string));
    let env = match (flag_env, declared_env) {
        (f, Some(d)) => {
            let d = smode::envs::canonical_env(&d).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
            if let Some(f) = f.filter(|f| *f != d) {
                bail!("{origin} is a grid for --env {d}, not {f}");
            }
            d
        }
        (Some(f), None) => f,
        (None, None) => "lqr",
    };
    let what = match (flag_what, cfg.what) {
        (Some(f), Some(g)) if f != g => bail!(
            "{origin} is a grid for --what {}, not {}",
            g.as_str(),
            f.as_str()
        ),
        (f, g) => f.or(g).unwrap_or(What::Regularisers),
    };
    cfg.env = env.to_string();
    cfg.what = Some(what);
    let from_file = cfg.clone();
    if let Some(s) = a.seeds {
        cfg.seeds = s;
    }
    if let Some(l) = &a.levels {
        cfg.levels = l.clone();
    }
    if let Some(v) = &a.variants {
        cfg.variants = v.clone();
    }
    if let Some(s) = a.steps {
        cfg.steps = s;
    }
    if let Some(e) = a.eval_episodes {
        cfg.eval_episodes = e;
    }
    let check = |c: &AblationConfig| -> std::result::Result<(), String> {
        c.validate()?;
        what.select(&c.variants)?;
        // Evaluation results are preallocated per episode: an absurd count would abort on OOM
        // after every run of the grid had trained.
        if c.eval_episodes > 1_000_000 {
            return Err(format!(
                "eval_episodes must be between 1 and 1000000 (got {})",
                c.eval_episodes
            ));
        }
        Ok(())
    };
    if let Err(e) = check(&cfg) {
        // Blame the grid file only where it alone is wrong in this way; otherwise a flag is.
        let blame = if check(&from_file).err().as_ref() == Some(&e) {
            origin.as_str()
        } else {
            "command line"
        };
        bail!("{blame}: {e}");
    }
    let jobs_n = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs_n == 0 || jobs_n > 1024 {
        bail!("--jobs must be between 1 and 1024 (got {jobs_n})");
    }
    let out = cli
        .runs_dir()
        .join(format!("ablation-{env}-{}", what.as_str()));
    // Every run's scenario is the task's built-in one with the grid's `set:` values applied,
    // resolved as overrides (whose origin reads "command line"): name the grid file instead.
    let jobs = ablation::plan(&cfg, what, &out).map_err(|e| {
        let e = e.to_string();
        let e = e.strip_prefix("command line: ").unwrap_or(&e).to_string();
        anyhow::anyhow!("{origin}: set: {e}")
    })?;
    // Every run shares the task settings (`set:` applies to all), so the first run's are the
    // ones MPC is evaluated on.
    let env_cfg = jobs
        .first()
        .map(|j| j.scenario.env_config.clone())
        .unwrap_or_default();
    if cfg.mpc_baseline && smode::envs::make_model(env, &env_cfg)?.is_none() {
        bail!("{origin}: mpc_baseline needs a task with a model, and {env} has none");
    }
    std::fs::create_dir_all(&out)
        .with_context(|| format!("cannot create {}; pass a writable --out", out.display()))?;
    write_atomic(
        &out.join("grid.yaml"),
        serde_yaml_ng::to_string(&cfg)?.as_bytes(),
    )?;

    let start = Instant::now();
    // The baseline first: it is minutes, the grid hours, and a failure should show before the
    // grid trains.
    let mpc = if cfg.mpc_baseline {
        if !cli.quiet {
            eprintln!(
                "MPC baseline: {} seeds x {} episodes, noise-free",
                cfg.seeds, cfg.eval_episodes
            );
        }
        let r = ablation::mpc_baseline(&cfg, &env_cfg, &out, jobs_n)?;
        write_atomic(&out.join("mpc.csv"), ablation::results_csv(&r).as_bytes())?;
        ablation::summarise(&r).into_iter().next()
    } else {
        None
    };
    let progress = std::sync::Mutex::new(smode::progress::Progress::new(
        jobs.len() as u64,
        "ablate runs",
        cli.quiet,
    ));
    // First Ctrl-C / SIGTERM: no new run starts, the runs in progress stop after their step,
    // exit 130; finished runs are kept and the same command continues. A second one quits at once.
    let stop = super::stop_on_signal(cli.quiet, "stopping the runs in progress")?;
    let tick = |done: usize, total: usize| {
        progress
            .lock()
            .expect("lock")
            .set(done as u64, None, &format!("{done}/{total} runs"));
    };
    let results = match ablation::run_all(&jobs, cfg.eval_episodes, jobs_n, Some(stop), &out, &tick)
    {
        Ok(r) => r,
        Err(e) => {
            progress.lock().expect("lock").finish("");
            return Err(e.into());
        }
    };
    let cells = ablation::summarise(&results);
    write_atomic(
        &out.join("ablation.csv"),
        ablation::results_csv(&results).as_bytes(),
    )?;
    let summary = ablation::report_md(&cells, cfg.noise_kind, mpc.as_ref());
    write_atomic(&out.join("summary.md"), summary.as_bytes())?;
    ablation::figure(
        &out.join("ablation.png"),
        &cells,
        mpc.as_ref(),
        env,
        cfg.noise_kind,
    )?;
    let wall = start.elapsed().as_secs_f64();
    progress.lock().expect("lock").finish("");
    print!("{summary}");
    // Runs finished by earlier invocations of the same command are not in `wall`; their own
    // times are (when recorded).
    let (run_s, timed) = ablation::run_seconds(&jobs);
    let runs_line = if timed == jobs.len() {
        format!("; the runs took {run_s:.1}s of run time in all")
    } else {
        format!(
            "; {timed} of {} runs recorded their time: {run_s:.1}s",
            jobs.len()
        )
    };
    println!(
        "ablation {} on {env} ({} runs, {jobs_n} jobs) finished in {wall:.1}s -> {}{runs_line}",
        what.as_str(),
        jobs.len(),
        out.display()
    );
    Ok(())
}
