use std::process::ExitCode;

use clap::Parser;
use clap::error::{ContextKind, ContextValue, ErrorKind};

mod cli;
mod commands;

fn main() -> ExitCode {
    let cli = match cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return clap_exit(e),
    };
    if cli.threads == 0 || cli.threads > 1024 {
        eprintln!(
            "smode: error: --threads must be between 1 and 1024 (got {})",
            cli.threads
        );
        return ExitCode::from(2);
    }
    // `--threads` goes to smode's fused kernels (the twin critics side by side, the actors'
    // dense layers, the ODE kernel's row blocks) through rayon's global pool. candle itself stays
    // on one thread: it reads RAYON_NUM_THREADS on every call, and with more than one its
    // element-wise ops spin at barriers (docs/performance.md). Both are set before any tensor op
    // and before any thread exists (set_var is unsafe in edition 2024 for that reason).
    unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    if let Err(e) = rayon::ThreadPoolBuilder::new()
        .num_threads(cli.threads)
        .build_global()
    {
        eprintln!(
            "smode: error: cannot start {} compute threads: {e}",
            cli.threads
        );
        return ExitCode::from(2);
    }
    smode::nets::kernels::set_compute_threads(cli.threads);
    // MuJoCo's default logger appends every warning to MUJOCO_LOG.TXT in the working directory;
    // smode counts physics faults itself, so keep the user's directory clean.
    unsafe {
        use mujoco_rs::prelude::{log_config, set_log_config, set_log_handler};
        set_log_config(log_config().with_logto_file(false));
        set_log_handler(mujoco_message);
    }
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // SIGINT/SIGTERM: not a failure of the run, but not a finished run either (130, as a
        // shell reports a program stopped by Ctrl-C).
        Err(e)
            if matches!(
                e.downcast_ref(),
                Some(smode::Error::Interrupted { .. } | smode::Error::GridInterrupted { .. })
            ) =>
        {
            let inner = e.downcast_ref::<smode::Error>().expect("matched above");
            eprintln!("smode: {inner}");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("smode: error: {}", one_line(&e));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes joined by ": " on one line. A typed error that already shows its
/// source in its own message (`cannot write X: <io error>; <the fix>`) also reports it as its
/// cause; that repeat is dropped.
fn one_line(e: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in e.chain() {
        let s = cause.to_string();
        if parts.last().is_some_and(|p| p.contains(&s)) {
            continue;
        }
        parts.push(s);
    }
    parts.join(": ").replace('\n', "; ")
}

/// MuJoCo's default handler prints warnings ("Nan, Inf or huge value in QVEL") to stderr, beside
/// smode's own line; smode detects the same faults through MuJoCo's warning counters and reports
/// them itself, so warnings and info are dropped here. After an error MuJoCo cannot go on and
/// the process exits (status 1) once this returns: say why, in the same one-line form.
fn mujoco_message(m: &mujoco_rs::prelude::MjLogMessage) {
    use mujoco_rs::prelude::MjtLogLevel;
    if m.level() == MjtLogLevel::mjLOG_ERROR {
        eprintln!("smode: error: MuJoCo: {}", m.subject().replace('\n', "; "));
    }
}

/// `--help` and `--version` print as clap renders them; a usage error becomes the same one line
/// as every other error (clap's own rendering spans several lines: the error, a list of missing
/// arguments, a tip, the usage, a help hint).
fn clap_exit(e: clap::Error) -> ExitCode {
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        // `smode` alone: clap would print the whole help to stderr as an error.
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            eprintln!(
                "smode: error: a command is required: train, eval, ablate, fluctuation, rollout or plot; see smode --help"
            );
            return ExitCode::from(2);
        }
        _ => {}
    }
    let text = e.render().to_string();
    let mut lines = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more"));
    let mut msg = lines
        .next()
        .unwrap_or("invalid command line")
        .trim_start_matches("error: ")
        .to_string();
    let mut items = Vec::new();
    let mut tips = Vec::new();
    for l in lines {
        match l.strip_prefix("tip: ") {
            Some(t) => tips.push(t),
            None => items.push(l),
        }
    }
    if !items.is_empty() {
        msg = format!("{} {}", msg, items.join(", "));
    }
    // `--steps -5` reaches clap as a flag named -5; say what was probably meant.
    if e.kind() == ErrorKind::UnknownArgument
        && let Some(ContextValue::String(arg)) = e.get(ContextKind::InvalidArg)
        && arg.parse::<f64>().is_ok()
    {
        tips.push(
            "a negative value must be written --flag=VALUE; counts and seeds cannot be negative",
        );
    }
    // clap's tip ("to pass '-5' as a value, use '-- -5'") is often the fix; keep it on the line.
    if !tips.is_empty() {
        msg = format!("{msg} ({})", tips.join("; "));
    }
    eprintln!("smode: error: {msg}; see smode --help");
    ExitCode::from(2)
}
