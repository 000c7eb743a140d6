use std::time::Instant;

use anyhow::{Context, Result, bail};

use smode::ablation::{self, Grid, GridRequest};
use smode::rundir::write_atomic;

use crate::cli::{AblateArgs, Cli};

pub fn run(cli: &Cli, a: &AblateArgs) -> Result<()> {
    let req = GridRequest {
        env: a.env,
        what: a.what,
        config: a.config.clone(),
        seeds: a.seeds,
        levels: a.levels.clone(),
        variants: a.variants.clone(),
        steps: a.steps,
        eval_episodes: a.eval_episodes,
    };
    let jobs_n = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs_n == 0 || jobs_n > 1024 {
        bail!("--jobs must be between 1 and 1024 (got {jobs_n})");
    }
    let grid = Grid::resolve(&req, &cli.runs_dir())?;
    let (cfg, what, jobs, out) = (&grid.cfg, grid.what, &grid.jobs, &grid.out);
    let env = cfg.env;
    std::fs::create_dir_all(&out)
        .with_context(|| format!("cannot create {}; pass a writable --out", out.display()))?;
    write_atomic(
        &out.join("grid.yaml"),
        serde_yaml_ng::to_string(&cfg)?.as_bytes(),
    )?;

    let start = Instant::now();
    let mpc = mpc_baseline(cli, &grid, jobs_n)?;
    let progress = std::sync::Mutex::new(smode::progress::Progress::new(
        jobs.len() as u64,
        "ablate runs",
        cli.quiet,
    ));
    // First Ctrl-C / SIGTERM: no new run starts, the runs in progress stop after their step,
    // exit 130; finished runs are kept and the same command continues. A second one quits at once.
    let stop = super::signal::stop_on_signal(cli.quiet, "stopping the runs in progress")?;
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
    let summary = ablation::write_outputs(out, &results, cfg, mpc.as_ref())?;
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

/// The MPC baseline first, where the grid asks for it: it is minutes, the grid hours, and a
/// failure should show before the grid trains.
fn mpc_baseline(cli: &Cli, grid: &Grid, jobs_n: usize) -> Result<Option<ablation::Cell>> {
    let cfg = &grid.cfg;
    if !cfg.mpc_baseline {
        return Ok(None);
    }
    if !cli.quiet {
        eprintln!(
            "MPC baseline: {} seeds x {} episodes, noise-free",
            cfg.seeds, cfg.eval_episodes
        );
    }
    let r = ablation::mpc_baseline(cfg, &grid.env_config(), &grid.out, jobs_n)?;
    write_atomic(&grid.out.join("mpc.csv"), ablation::results_csv(&r).as_bytes())?;
    Ok(ablation::summarise(&r).into_iter().next())
}
