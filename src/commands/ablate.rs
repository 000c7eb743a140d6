use std::time::Instant;

use anyhow::{Context, Result, bail};

use smode::ablation::{self, AblationConfig, What};
use smode::rundir::write_atomic;

use crate::cli::{AblateArgs, Cli};

pub fn run(cli: &Cli, a: &AblateArgs) -> Result<()> {
    let what = What::parse(&a.what)?;
    let env = smode::envs::canonical_env(&a.env)?;
    let (origin, text) = match &a.config {
        Some(p) => (
            p.display().to_string(),
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
        ),
        None => match smode::scenario::builtin_ablation(env) {
            Some((name, text)) => (name.to_string(), text.to_string()),
            None => bail!("no built-in ablation grid for {env}; pass --config <grid.yaml>"),
        },
    };
    let mut cfg: AblationConfig =
        serde_yaml_ng::from_str(&text).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
    cfg.env = env.to_string();
    let from_file = cfg.clone();
    if let Some(s) = a.seeds {
        cfg.seeds = s;
    }
    if let Some(l) = &a.levels {
        cfg.levels = l.clone();
    }
    if let Some(s) = a.steps {
        cfg.steps = s;
    }
    if let Some(e) = a.eval_episodes {
        cfg.eval_episodes = e;
    }
    let check = |c: &AblationConfig| -> std::result::Result<(), String> {
        c.validate()?;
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
    let out = cli.runs_dir().join(format!("ablation-{env}-{}", a.what));
    // Every run's scenario is the LQR one with the grid's `set:` values applied, resolved as
    // overrides (whose origin reads "command line"): name the grid file instead.
    let jobs = ablation::plan(&cfg, what, &out).map_err(|e| {
        let e = e.to_string();
        let e = e.strip_prefix("command line: ").unwrap_or(&e).to_string();
        anyhow::anyhow!("{origin}: set: {e}")
    })?;
    std::fs::create_dir_all(&out)
        .with_context(|| format!("cannot create {}; pass a writable --out", out.display()))?;
    write_atomic(
        &out.join("grid.yaml"),
        serde_yaml_ng::to_string(&cfg)?.as_bytes(),
    )?;

    let start = Instant::now();
    let progress = std::sync::Mutex::new(smode::progress::Progress::new(
        jobs.len() as u64,
        "ablate runs",
        cli.quiet,
    ));
    let results = ablation::run_all(&jobs, cfg.eval_episodes, jobs_n, &|done, total| {
        progress
            .lock()
            .expect("lock")
            .set(done as u64, None, &format!("{done}/{total} runs"));
    })?;
    let cells = ablation::summarise(&results);
    write_atomic(
        &out.join("ablation.csv"),
        ablation::results_csv(&results).as_bytes(),
    )?;
    write_atomic(
        &out.join("summary.md"),
        ablation::summary_md(&cells, cfg.noise_kind).as_bytes(),
    )?;
    ablation::figure(&out.join("ablation.png"), &cells, env, cfg.noise_kind)?;
    let wall = start.elapsed().as_secs_f64();
    progress.lock().expect("lock").finish("");
    println!(
        "ablation {} ({} runs, {jobs_n} jobs) finished in {wall:.1}s -> {}",
        a.what,
        jobs.len(),
        out.display()
    );
    print!("{}", ablation::summary_md(&cells, cfg.noise_kind));
    Ok(())
}
