use anyhow::{Result, bail};

use crate::cli::{Cli, RolloutArgs};

pub fn run(cli: &Cli, a: &RolloutArgs) -> Result<()> {
    let Some(out) = &cli.out else {
        bail!("rollout needs --out <trace.csv>: the file to write the per-step trace to");
    };
    let n = smode::envs::mujoco::rollout::rollout(a.env, &a.init_state, &a.actions, out)?;
    println!("rollout {}: {n} steps -> {}", a.env, out.display());
    Ok(())
}
