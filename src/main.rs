use std::process::ExitCode;

use clap::Parser;

mod cli;
mod commands;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    if cli.threads == 0 || cli.threads > 1024 {
        eprintln!(
            "smode: error: --threads must be between 1 and 1024 (got {})",
            cli.threads
        );
        return ExitCode::from(2);
    }
    // candle's gemm reads RAYON_NUM_THREADS on every call; set it before any tensor op and before
    // any thread exists (set_var is unsafe in edition 2024 for that reason).
    unsafe { std::env::set_var("RAYON_NUM_THREADS", cli.threads.to_string()) };
    // MuJoCo's default logger appends every warning to MUJOCO_LOG.TXT in the working directory;
    // smode counts physics faults itself, so keep the user's directory clean.
    unsafe {
        use mujoco_rs::prelude::{log_config, set_log_config};
        set_log_config(log_config().with_logto_file(false));
    }
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', "; ");
            eprintln!("smode: error: {msg}");
            ExitCode::from(2)
        }
    }
}
