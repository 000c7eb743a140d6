//! Subcommands: each wires library parts together; the maths lives in nets/, algos/, envs/.

mod ablate;
mod eval;
mod fluctuation;
mod kernel_note;
mod plot;
mod rollout;
mod signal;
mod train;

use anyhow::Result;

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
