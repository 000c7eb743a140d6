//! Subcommands: each wires library parts together; the maths lives in nets/, algos/, envs/.

mod ablate;
mod eval;
mod fluctuation;
mod plot;
mod rollout;
mod train;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};

use crate::cli::{Cli, Command};

pub fn run(cli: Cli) -> Result<()> {
    match &cli.command {
        Command::Train(a) => train::run(&cli, a),
        Command::Eval(a) => eval::run(&cli, a),
        Command::Ablate(a) => ablate::run(&cli, a),
        Command::Fluctuation(a) => fluctuation::run(&cli, a),
        Command::Rollout(a) => rollout::run(&cli, a),
        Command::Plot(a) => plot::run(&cli, a),
    }
}

/// A flag the first SIGINT/SIGTERM sets (printing `note` unless quiet), for a command to stop
/// cleanly; a second signal exits at once with 130 (every file is written atomically).
fn stop_on_signal(quiet: bool, note: &'static str) -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        if !quiet {
            eprintln!("\nsmode: {note} (again to quit at once)");
        }
    })
    .context("cannot install the SIGINT/SIGTERM handler")?;
    Ok(stop)
}
