use anyhow::{Result, bail};

use smode::envs::EnvKind;

use crate::cli::{Cli, RolloutArgs};

pub fn run(cli: &Cli, a: &RolloutArgs) -> Result<()> {
    let Some(out) = &cli.out else {
        bail!("rollout needs --out <trace.csv>: the file to write the per-step trace to");
    };
    let EnvKind::Mujoco(task) = a.env else {
        bail!(
            "rollout replays actions on a MuJoCo task and {} is not one; use e.g. --env walker2d",
            a.env
        );
    };
    let n = smode::envs::mujoco::rollout::rollout(task, &a.init_state, &a.actions, out)?;
    println!("rollout {}: {n} steps -> {}", a.env, out.display());
    Ok(())
}
