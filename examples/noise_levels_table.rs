//! Prints the derivation of every task's two default noise levels (docs/envs.md): each task's
//! observation scale over 20k uniformly random steps (seed 0), its ratio to Walker2d's, and the
//! paper's Walker2d levels scaled by it, beside the quick 2k-step re-measurement (seed 1) that
//! tests/noise_levels.rs checks the stored constants against. A measurement, not a test:
//!
//! ```sh
//! bash tools/setup.sh   # the MuJoCo runtime and model files
//! cargo run --release --example noise_levels_table
//! ```

#[path = "../tests/common/noise_scale.rs"]
mod noise_scale;

use noise_scale::{derived, obs_scale, quiet_mujoco};
use smode::envs::mujoco::Task;

fn main() {
    quiet_mujoco();
    let walker = obs_scale("walker2d", 20_000, 0);
    println!("| task | scale | scale / walker2d | derived level1 | derived level2 |");
    println!("|---|---|---|---|---|");
    for task in Task::ALL {
        let scale = obs_scale(task.name(), 20_000, 0);
        let (r, l) = derived(task.name(), walker, 20_000, 0);
        let (_, l2k) = derived(task.name(), obs_scale("walker2d", 2_000, 1), 2_000, 1);
        println!(
            "| {} | {scale:.4} | {r:.3} | {} | {} |   (2k steps seed 1: {:?})",
            task.name(),
            l[0],
            l[1],
            l2k
        );
    }
}
