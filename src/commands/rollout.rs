use anyhow::{Result, bail};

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
    let n = smode::envs::mujoco::rollout::rollout(a.env, &a.init_state, &a.actions, out)?;
    println!("rollout {}: {n} steps -> {}", a.env, out.display());
    Ok(())
}
