use anyhow::{Context, Result, bail};

use smode::trained::load_run;
use smode::fluctuation::{episodes_csv, trace, trace_controller, trace_csv};
use smode::metrics::mean_std;
use smode::plot::{Panel, Series, save_png};
use smode::rundir::write_atomic;

use crate::cli::{Cli, FluctuationArgs};

pub fn run(cli: &Cli, a: &FluctuationArgs) -> Result<()> {
    if a.episodes == 0 || a.episodes > 100_000 {
        bail!(
            "--episodes must be between 1 and 100000 (got {})",
            a.episodes
        );
    }
    if !(a.cutoff.is_finite() && a.cutoff > 0.0 && a.cutoff < 0.5) {
        bail!(
            "--cutoff must be in (0, 0.5) cycles per step (got {})",
            a.cutoff
        );
    }
    // The figure is written last, after every run's traces: a bad path must fail before those.
    if let Some(f) = &a.figure {
        if f.is_dir() {
            bail!(
                "--figure {} is a directory; give a .png file path",
                f.display()
            );
        }
        if let Some(parent) = f.parent().filter(|p| !p.as_os_str().is_empty()) {
            if !parent.is_dir() {
                bail!(
                    "--figure {}: directory {} does not exist",
                    f.display(),
                    parent.display()
                );
            }
        }
    }
    // Load everything first: a bad run directory fails before anything is written.
    let runs = a
        .run
        .iter()
        .map(|d| load_run(d, &a.checkpoint))
        .collect::<smode::Result<Vec<_>>>()?;
    let first = &runs[0].scenario;
    // The MPC needs the task's model: check before anything is written.
    let mpc_model = if a.mpc {
        let model = smode::envs::make_model(first.env, &first.env_config)?;
        let Some(model) = model else {
            bail!(
                "--mpc: {} has no differentiable model for the MPC baseline; drop --mpc (it applies to vehicle-dlc, vehicle-sine and lqr)",
                first.env
            );
        };
        if runs.iter().any(|r| r.scenario.env != first.env) {
            bail!("--mpc: the runs are of different tasks; overlay the MPC with runs of one task");
        }
        Some(model)
    } else {
        None
    };
    let probe = smode::envs::make_env(first.env, &first.env_config)?;
    let state_index = a.state_index.unwrap_or(probe.plot_state_index());
    let (state_label, action_label) = (probe.state_label(state_index), probe.action_label(0));
    let mut action_series = Vec::new();
    let mut state_series = Vec::new();
    let mut figure_default = None;
    for run in &runs {
        let sc = &run.scenario;
        let noise = sc
            .noise
            .with_overrides(a.noise_kind, a.noise.as_deref(), sc.env)
            .map_err(anyhow::Error::msg)?;
        let env = smode::envs::make_env(sc.env, &sc.env_config)?;
        let state_dim = env.state_dim();
        if state_index >= state_dim {
            bail!(
                "--state-index {state_index} is out of range: {} has {state_dim} state components",
                sc.env
            );
        }
        let seed = cli.seed.unwrap_or(sc.seed);
        let tr = trace(
            run.actor.as_ref(),
            env,
            noise.clone(),
            a.episodes,
            seed,
            a.cutoff,
        )?;
        let dir =
            run.dir
                .join("fluctuation")
                .join(format!("{}-{}", noise.kind.as_str(), noise.level));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        write_atomic(&dir.join("trace.csv"), trace_csv(&tr).as_bytes())?;
        write_atomic(&dir.join("episodes.csv"), episodes_csv(&tr).as_bytes())?;
        figure_default.get_or_insert_with(|| dir.join("fluctuation.png"));
        let (fl, fl_sd) = mean_std(&tr.fluctuations);
        let (hf, _) = mean_std(&tr.high_freq_share);
        let (ret, _) = mean_std(&tr.returns);
        println!(
            "{}  {} noise {}  return {ret:.3}  fluctuation {fl:.5} ± {fl_sd:.5}  high-frequency share {hf:.3} -> {}",
            run.dir.display(),
            noise.kind.as_str(),
            noise.level,
            dir.display()
        );
        let ep0: Vec<_> = tr.rows.iter().filter(|r| r.episode == 0).collect();
        let label = format!(
            "{} ({})",
            sc.net,
            run.dir
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        );
        // The filter diagnostics (how much state survives each step, per ODE layer) go in the
        // action panel's legend only, so the state panel's legend stays narrow.
        let mut action_label = label.clone();
        if !tr.retention.is_empty() {
            let d = smode::nets::retention::describe(&tr.retention);
            println!("  retention per step: {d}");
            action_label.push_str(&format!(" [{d}]"));
        }
        let x: Vec<f64> = ep0.iter().map(|r| r.t as f64).collect();
        action_series.push(Series {
            label: action_label,
            x: x.clone(),
            y: ep0.iter().map(|r| r.action[0]).collect(),
            band: None,
        });
        state_series.push(Series {
            label,
            x,
            y: ep0.iter().map(|r| r.state[state_index]).collect(),
            band: None,
        });
    }
    if let Some(model) = &mpc_model {
        let cfg = smode::control::mpc::MpcConfig::default();
        let mut mpc = smode::control::mpc::Mpc::new(model.as_ref(), cfg)?;
        let env = smode::envs::make_env(first.env, &first.env_config)?;
        let seed = cli.seed.unwrap_or(first.seed);
        let tr = trace_controller(&mut mpc, env, a.episodes, seed, a.cutoff)?;
        let dir = runs[0].dir.join("fluctuation").join("mpc");
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        write_atomic(&dir.join("trace.csv"), trace_csv(&tr).as_bytes())?;
        write_atomic(&dir.join("episodes.csv"), episodes_csv(&tr).as_bytes())?;
        let (fl, fl_sd) = mean_std(&tr.fluctuations);
        let (hf, _) = mean_std(&tr.high_freq_share);
        let (ret, _) = mean_std(&tr.returns);
        println!(
            "mpc (true state, noise-free)  return {ret:.3}  fluctuation {fl:.5} ± {fl_sd:.5}  high-frequency share {hf:.3} -> {}",
            dir.display()
        );
        let ep0: Vec<_> = tr.rows.iter().filter(|r| r.episode == 0).collect();
        let x: Vec<f64> = ep0.iter().map(|r| r.t as f64).collect();
        let label = "mpc (noise-free reference)".to_string();
        action_series.push(Series {
            label: label.clone(),
            x: x.clone(),
            y: ep0.iter().map(|r| r.action[0]).collect(),
            band: None,
        });
        state_series.push(Series {
            label,
            x,
            y: ep0.iter().map(|r| r.state[state_index]).collect(),
            band: None,
        });
    }
    let figure = a
        .figure
        .clone()
        .or(figure_default)
        .expect("at least one run");
    let env_name = &runs[0].scenario.env;
    save_png(
        &figure,
        &[
            Panel {
                title: format!("{action_label}, first episode ({env_name})"),
                x_label: "step".into(),
                y_label: action_label.clone(),
                series: action_series,
            },
            Panel {
                title: format!("{state_label}, first episode"),
                x_label: "step".into(),
                y_label: state_label.clone(),
                series: state_series,
            },
        ],
        640,
        480,
    )?;
    println!("figure -> {}", figure.display());
    Ok(())
}
