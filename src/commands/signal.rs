//! Stopping a long command cleanly on SIGINT/SIGTERM.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};

/// A flag the first SIGINT/SIGTERM sets (printing `note` unless quiet), for a command to stop
/// cleanly; a second signal exits at once with 130 (every file is written atomically).
pub fn stop_on_signal(quiet: bool, note: &'static str) -> Result<Arc<AtomicBool>> {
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
