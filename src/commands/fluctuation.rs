use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

use smode::envs::{Env, Model, NoiseSpec, NoisyEnv};
use smode::fluctuation::{Trace, figure, trace, trace_controller};
use smode::lowpass::DeployFilters;
use smode::plot::Series;
use smode::response::{ClosedLoopMeter, NoiseResponse, RESPONSE_STRIDE, noise_response};
use smode::rundir::write_atomic;
use smode::trained::{TrainedRun, load_run};

use crate::cli::{Cli, FluctuationArgs};

pub fn run(cli: &Cli, a: &FluctuationArgs) -> Result<()> {
    if let Some(out) = &cli.out {
        bail!(
            "--out {} does not apply to fluctuation: traces go in <run>/fluctuation/; give the figure's path with --figure",
            out.display()
        );
    }
    check_args(a)?;
    super::plot::refuse_repeated_runs(&a.run)?;
    // Load everything first: a bad run directory fails before anything is written.
    let runs = a
        .run
        .iter()
        .map(|d| load_run(d, &a.checkpoint))
        .collect::<smode::Result<Vec<_>>>()?;
    let first = &runs[0].scenario;
    let mpc_model = if a.mpc { Some(mpc_model(&runs)?) } else { None };
    let probe = smode::envs::make_env(first.env, &first.env_config)?;
    let state_index = state_index(a.state_index, &runs)?;
    let (mut actions, mut states) = (Vec::new(), Vec::new());
    let mut figure_default = None;
    // With a filter, every run is traced twice, as trained and through the filter.
    let filters = DeployFilters {
        action: a.action_filter,
        obs: a.obs_filter,
    };
    let mut variants = vec![DeployFilters::default()];
    if !filters.is_empty() {
        variants.push(filters);
    }
    for run in &runs {
        for f in &variants {
            let (dir, action, state) = trace_run(cli, a, run, state_index, f)?;
            figure_default.get_or_insert_with(|| dir.join("fluctuation.png"));
            actions.push(action);
            states.push(state);
        }
    }
    if let Some(model) = &mpc_model {
        let (action, state) = trace_mpc(cli, a, &runs[0], model.as_ref(), state_index)?;
        actions.push(action);
        states.push(state);
    }
    let path = a
        .figure
        .clone()
        .or(figure_default)
        .expect("at least one run");
    figure(&path, probe.as_ref(), state_index, actions, states)?;
    println!("figure -> {}", path.display());
    Ok(())
}

fn check_args(a: &FluctuationArgs) -> Result<()> {
    let filters = DeployFilters {
        action: a.action_filter,
        obs: a.obs_filter,
    };
    filters.validate().map_err(anyhow::Error::msg)?;
    if a.episodes == 0 || a.episodes > 100_000 {
        bail!(
            "--episodes must be between 1 and 100000 (got {})",
            a.episodes
        );
    }
    if let Some(k) = a.response_lags.filter(|&k| k == 0 || k > 1000) {
        bail!("--response-lags must be between 1 and 1000 steps (got {k})");
    }
    if !(a.cutoff.is_finite() && a.cutoff > 0.0 && a.cutoff < 0.5) {
        bail!(
            "--cutoff must be in (0, 0.5) cycles per step (got {})",
            a.cutoff
        );
    }
    // The figure is written last, after every run's traces: a bad path must fail before those.
    if let Some(f) = &a.figure {
        smode::plot::check_png_target(f).map_err(|e| anyhow::anyhow!("--figure {e}"))?;
    }
    Ok(())
}

/// The true-state component the figure plots, the same for every run (one panel): `--state-index`
/// or the tasks' default, checked against every run's task before anything is written.
fn state_index(flag: Option<usize>, runs: &[TrainedRun]) -> Result<usize> {
    let mut tasks = Vec::new();
    for r in runs {
        let sc = &r.scenario;
        let env = smode::envs::make_env(sc.env, &sc.env_config)?;
        tasks.push((sc.env, env.plot_state_index(), env.state_dim()));
    }
    let (first_env, first_default, _) = tasks[0];
    let index = match flag {
        Some(i) => i,
        None => {
            if let Some((env, d, _)) = tasks.iter().find(|t| t.1 != first_default) {
                bail!(
                    "the runs are of tasks that plot different states by default ({first_env}: state {first_default}, {env}: state {d}); pass --state-index, or trace them apart"
                );
            }
            first_default
        }
    };
    if let Some((env, _, dim)) = tasks.iter().find(|t| index >= t.2) {
        bail!("--state-index {index} is out of range: {env} has {dim} state components");
    }
    Ok(index)
}

/// The task model for `--mpc`, checked before anything is written.
fn mpc_model(runs: &[TrainedRun]) -> Result<Box<dyn Model>> {
    let first = &runs[0].scenario;
    let Some(model) = smode::envs::make_model(first.env, &first.env_config)? else {
        bail!(
            "--mpc: {} has no differentiable model for the MPC baseline; drop --mpc (it applies to vehicle-dlc, vehicle-sine and lqr)",
            first.env
        );
    };
    if runs.iter().any(|r| r.scenario.env != first.env) {
        bail!("--mpc: the runs are of different tasks; overlay the MPC with runs of one task");
    }
    Ok(model)
}

/// Trace one run at its (or the flags') noise, write its CSVs, and return their folder and the
/// first episode's figure lines.
fn trace_run(
    cli: &Cli,
    a: &FluctuationArgs,
    run: &TrainedRun,
    state_index: usize,
    filters: &DeployFilters,
) -> Result<(PathBuf, Series, Series)> {
    let sc = &run.scenario;
    let noise = sc
        .noise
        .with_overrides(a.noise_kind, a.noise.as_deref(), sc.env)
        .map_err(anyhow::Error::msg)?;
    let env = smode::envs::make_env(sc.env, &sc.env_config)?;
    let seed = cli.seed.unwrap_or(sc.seed);
    let sensor_dims = env.obs_dim() - env.clean_obs_tail();
    let obs_filter = sc.env_config.obs_filter.map(|f| f.beta);
    let mut closed = closed_loop_meter(a, run, &noise, obs_filter, sensor_dims)?;
    let tr = trace(
        run.actor.as_ref(),
        env,
        noise.clone(),
        obs_filter,
        a.episodes,
        seed,
        a.cutoff,
        filters,
        closed.as_mut(),
    )?;
    let response = match a.response_lags {
        Some(lags) => Some(response(run, &tr, filters, obs_filter, sensor_dims, lags)?),
        None => None,
    };
    let closed = match closed {
        Some(m) => Some(closed_response(run, m)?),
        None => None,
    };
    let leaf = trace_leaf(&noise, &a.checkpoint, seed, sc.seed, filters);
    let dir = run.dir.join("fluctuation").join(leaf);
    tr.write(&dir)?;
    if let Some(r) = &response {
        write_response(&dir, "noise-response", r)?;
    }
    if let Some((r, _)) = &closed {
        write_response(&dir, "closed-loop-response", r)?;
    }
    print_summary(
        &format!(
            "{}  {} noise {}",
            run.dir.display(),
            noise.kind,
            noise.level
        ),
        &tr,
        &dir,
    );
    let name = run
        .dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let label = format!("{} ({name}{})", sc.net, filter_label(filters));
    // The filter diagnostics (how much state survives each step, per ODE layer) go in the
    // action panel's legend only, so the state panel's legend stays narrow.
    let mut action_label = label.clone();
    if !tr.retention.is_empty() {
        let d = smode::nets::retention::describe(&tr.retention);
        println!("  retention per step: {d}");
        action_label.push_str(&format!(" [{d}]"));
    }
    print_responses(response.as_ref(), closed.as_ref(), &noise);
    let (action, state) = tr.first_episode(action_label, label, state_index);
    Ok((dir, action, state))
}

/// `<kind>-<level>[-best][-seed<S>][-afilterβ][-ofilterβ]`, as eval names its folders: the
/// best checkpoint's traces, or another seed's, do not replace the last one's at the run's seed.
fn trace_leaf(
    noise: &NoiseSpec,
    checkpoint: &str,
    seed: u64,
    run_seed: u64,
    filters: &DeployFilters,
) -> String {
    let best = if checkpoint == "best" { "-best" } else { "" };
    let seeded = super::eval::seed_suffix(seed, run_seed);
    format!(
        "{}-{}{best}{seeded}{}",
        noise.kind,
        noise.level,
        filters.suffix()
    )
}

/// With `--closed-loop`, the meter and its 2 × `sensor_dims` copies of the run's task under
/// `noise` and the run's observation filter.
fn closed_loop_meter(
    a: &FluctuationArgs,
    run: &TrainedRun,
    noise: &NoiseSpec,
    obs_filter: Option<f64>,
    sensor_dims: usize,
) -> Result<Option<ClosedLoopMeter>> {
    let Some(lags) = a.response_lags.filter(|_| a.closed_loop) else {
        return Ok(None);
    };
    let sc = &run.scenario;
    let envs = (0..2 * sensor_dims)
        .map(|_| {
            let e = smode::envs::make_env(sc.env, &sc.env_config)?;
            Ok(NoisyEnv::new(e, noise.clone(), 0).with_obs_filter(obs_filter))
        })
        .collect::<smode::Result<Vec<_>>>()?;
    Ok(Some(ClosedLoopMeter::new(envs, sensor_dims, lags)?))
}

/// `<stem>.csv` (energy per lag) and `<stem>-summary.csv` in `dir`.
fn write_response(dir: &Path, stem: &str, r: &NoiseResponse) -> Result<()> {
    write_atomic(&dir.join(format!("{stem}.csv")), r.lags_csv().as_bytes())?;
    write_atomic(
        &dir.join(format!("{stem}-summary.csv")),
        r.summary_csv().as_bytes(),
    )?;
    Ok(())
}

fn print_responses(
    open: Option<&NoiseResponse>,
    closed: Option<&(NoiseResponse, usize)>,
    noise: &NoiseSpec,
) {
    if let Some(r) = open {
        println!("  noise response: {}", r.describe());
    }
    if let Some((r, skipped)) = closed {
        // The first-order prediction scales with the noise's std (level/√3 for uniform).
        println!(
            "  closed-loop response: {}; predicted noise jitter {:.4} at {} noise {} ({skipped} steps left out: a copy's episode ended)",
            r.describe(),
            noise.std() * r.jitter_per_noise,
            noise.kind,
            noise.level,
        );
    }
}

/// The noise response of `run`'s policy behind `filters` (and the task's observation filter of
/// β `obs_filter`, whose output the trace recorded) along the traced episodes.
fn response(
    run: &TrainedRun,
    tr: &Trace,
    filters: &DeployFilters,
    obs_filter: Option<f64>,
    sensor_dims: usize,
    lags: usize,
) -> Result<NoiseResponse> {
    let mut episodes: Vec<Vec<Vec<f64>>> = Vec::new();
    for row in &tr.rows {
        while row.episode >= episodes.len() {
            episodes.push(Vec::new());
        }
        episodes[row.episode].push(row.obs.clone());
    }
    let r = noise_response(
        run.actor.as_ref(),
        filters,
        obs_filter,
        &episodes,
        sensor_dims,
        lags,
    )?;
    if r.samples == 0 {
        let longest = episodes.iter().map(|e| e.len()).max().unwrap_or(0);
        bail!(
            "--response-lags {lags}: no episode of {} runs {} steps past step {RESPONSE_STRIDE} (the longest has {longest}); give a smaller K",
            run.dir.display(),
            lags + RESPONSE_STRIDE + 1
        );
    }
    Ok(r)
}

/// The closed-loop response and how many measured steps it left out, refused where no step
/// could be measured.
fn closed_response(run: &TrainedRun, m: ClosedLoopMeter) -> Result<(NoiseResponse, usize)> {
    let skipped = m.skipped();
    let r = m.finish();
    if r.samples == 0 {
        bail!(
            "--closed-loop: no step of {} kept its perturbed copies running for --response-lags {} steps ({skipped} tried); give a smaller K",
            run.dir.display(),
            r.lags
        );
    }
    Ok((r, skipped))
}

/// ", action filter β 0.5" and the like, for the legend.
fn filter_label(f: &DeployFilters) -> String {
    let mut s = String::new();
    if let Some(b) = f.action {
        s.push_str(&format!(", action filter β {b}"));
    }
    if let Some(b) = f.obs {
        s.push_str(&format!(", obs filter β {b}"));
    }
    s
}

/// The noise-free MPC from the first run's initial states: the reference line of Fig. 2.
fn trace_mpc(
    cli: &Cli,
    a: &FluctuationArgs,
    run: &TrainedRun,
    model: &dyn Model,
    state_index: usize,
) -> Result<(Series, Series)> {
    let sc = &run.scenario;
    let mut mpc = smode::control::mpc::Mpc::new(model, smode::control::mpc::MpcConfig::default())?;
    let env: Box<dyn Env> = smode::envs::make_env(sc.env, &sc.env_config)?;
    let seed = cli.seed.unwrap_or(sc.seed);
    let tr = trace_controller(&mut mpc, env, a.episodes, seed, a.cutoff)?;
    let dir = run
        .dir
        .join("fluctuation")
        .join(format!("mpc{}", super::eval::seed_suffix(seed, sc.seed)));
    tr.write(&dir)?;
    print_summary("mpc (true state, noise-free)", &tr, &dir);
    let label = "mpc (noise-free reference)".to_string();
    Ok(tr.first_episode(label.clone(), label, state_index))
}

fn print_summary(what: &str, tr: &Trace, dir: &Path) {
    let (ret, (fl, fl_sd), hf) = tr.summary();
    println!(
        "{what}  return {ret:.3}  fluctuation {fl:.5} ± {fl_sd:.5}  high-frequency share {hf:.3} -> {}",
        dir.display()
    );
}
