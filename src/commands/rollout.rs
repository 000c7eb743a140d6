use std::io::Read;
use std::path::Path;

use anyhow::{Result, bail};
use smode::envs::mujoco::rollout::TRACE_HEADER;

use crate::cli::{Cli, RolloutArgs};

pub fn run(cli: &Cli, a: &RolloutArgs) -> Result<()> {
    if cli.seed.is_some() {
        bail!(
            "--seed does not apply to rollout: it replays the given actions from the given state, with no noise; drop --seed"
        );
    }
    let Some(out) = &cli.out else {
        bail!("rollout needs --out <trace.csv>: the file to write the per-step trace to");
    };
    // The trace replaces --out: it must not be one of the inputs.
    for (flag, input) in [("--init-state", &a.init_state), ("--actions", &a.actions)] {
        let same = match (std::fs::canonicalize(input), std::fs::canonicalize(out)) {
            (Ok(i), Ok(o)) => i == o,
            _ => false,
        };
        if same {
            bail!(
                "--out {} is the {flag} file; the trace would overwrite it, give another --out",
                out.display()
            );
        }
    }
    check_out(out)?;
    let n = smode::envs::mujoco::rollout::rollout(a.env, &a.init_state, &a.actions, out)?;
    println!("rollout {}: {n} steps -> {}", a.env, out.display());
    Ok(())
}

/// --out must name a file in an existing folder, and may replace only an earlier trace: any
/// other file there (a run's config.yaml, a figure) would be lost.
fn check_out(out: &Path) -> Result<()> {
    if out.is_dir() {
        bail!(
            "--out {} is a directory; give the trace file's path, e.g. {}",
            out.display(),
            out.join("trace.csv").display()
        );
    }
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(p) = parent.filter(|p| !p.is_dir()) {
        bail!(
            "--out {}: folder {} does not exist; create it or give another --out",
            out.display(),
            p.display()
        );
    }
    // An empty file (a `mktemp`) holds nothing to lose.
    let empty = std::fs::metadata(out).is_ok_and(|m| m.len() == 0);
    if out.exists() && !empty {
        let mut head = [0u8; TRACE_HEADER.len()];
        let is_trace = std::fs::File::open(out)
            .and_then(|mut f| f.read_exact(&mut head))
            .is_ok_and(|_| head == TRACE_HEADER.as_bytes());
        if !is_trace {
            bail!(
                "--out {} exists and is not a rollout trace; the trace would overwrite it: give a new path or remove the file",
                out.display()
            );
        }
    }
    Ok(())
}
