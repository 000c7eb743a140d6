//! `ablate`: each rejected before any run trains.

use crate::harness::*;

corpus! {
    // `level1` is LQR's 0.1: one level spelled twice would plan one run twice.
    ablate_one_level_spelled_twice: case(
        &["ablate", "--env", "lqr", "--levels", "level1,0.1", "--steps", "1100"],
        &["levels: two entries are the same level 0.1 of lqr", "give it once"],
    ),
    ablate_one_variant_given_twice: case(
        &["ablate", "--env", "lqr", "--variants", "smode,smode", "--steps", "1100"],
        &["variants: 'smode' is given twice; give it once"],
    ),
    ablate_unknown_what: case(
        &["ablate", "--what", "everything"],
        &["unknown ablation 'everything'"],
    ),
    ablate_no_grid_for_env: case(
        &["ablate", "--env", "walker2d"],
        &["no built-in ablation grid for walker2d"],
    ),
    ablate_unknown_env: case(
        &["ablate", "--env", "cartpole"],
        &["unknown env 'cartpole'"],
    ),
    ablate_config_missing: case(
        &["ablate", "--config", "missing.yaml"],
        &["cannot read missing.yaml"],
    ),
    ablate_config_is_a_directory: case(
        &["ablate", "--config", "runs"],
        &["cannot read runs"],
    ),
    ablate_config_unknown_key: with(
        case(
            &["ablate", "--config", "grid.yaml"],
            &["grid.yaml", "unknown field `seed`"],
        ),
        |w| write(w, "grid.yaml", "seed: 3\n"),
    ),
    ablate_config_truncated: with(
        case(
            &["ablate", "--config", "grid.yaml"],
            &["grid.yaml"],
        ),
        |w| write(w, "grid.yaml", "noise_kind: uniform\nlevels: [0.0, 0."),
    ),
    ablate_config_bad_set: with(
        case(
            &["ablate", "--config", "grid.yaml", "--jobs", "1"],
            &["grid.yaml: set: infadp.gamma"],
        ),
        |w| {
            write(
                w,
                "grid.yaml",
                "levels: [0.0]\nseeds: 1\nsteps: 100\nset:\n  infadp.gamma: 2\n",
            )
        },
    ),
    ablate_negative_level: case(
        &["ablate", "--levels=-0.1"],
        &["levels must be a non-empty list of numbers >= 0"],
    ),
    ablate_nan_level: case(
        &["ablate", "--levels", "0,nan"],
        &["command line: levels"],
    ),
    ablate_zero_seeds: case(
        &["ablate", "--seeds", "0"],
        &["seeds must be between 1 and 1000"],
    ),
    ablate_zero_jobs: case(
        &["ablate", "--jobs", "0"],
        &["--jobs must be between 1 and 1024"],
    ),
    ablate_zero_steps: case(
        &["ablate", "--steps", "0"],
        &["steps must be at least 1"],
    ),
    ablate_absurd_eval_episodes: case(
        &["ablate", "--eval-episodes", "1000000000000"],
        &["eval_episodes", "1000000000000"],
    ),
    ablate_out_is_a_file: with(
        case(
            &[
                "ablate", "--out", "afile", "--seeds", "1", "--levels", "0", "--steps", "10",
            ],
            &["afile"],
        ),
        |w| write(w, "afile", "x"),
    ),
}
