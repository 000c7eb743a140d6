//! `fluctuation`: bad flags, a missing or damaged run, a read-only run directory.

use crate::harness::*;

corpus! {
    fluctuation_run_twice: case(
        &["fluctuation", "--run", "runs/lqr", "--run", "runs/lqr/"],
        &["is given twice", "name each run once"],
    ),
    fluctuation_run_dir_read_only: Case {
        access: read_only_access,
        ..with(
            case(
                &["fluctuation", "--run", "ro"],
                &["cannot create ro/fluctuation"],
            ),
            read_only_run,
        )
    },
    fluctuation_run_missing: case(
        &["fluctuation", "--run", "runs/nope"],
        &["runs/nope does not exist"],
    ),
    fluctuation_second_run_missing: case(
        &["fluctuation", "--run", "runs/lqr", "--run", "runs/nope"],
        &["runs/nope does not exist"],
    ),
    fluctuation_cutoff_above_nyquist: case(
        &["fluctuation", "--run", "runs/lqr", "--cutoff", "0.7"],
        &["--cutoff"],
    ),
    fluctuation_nan_cutoff: case(
        &["fluctuation", "--run", "runs/lqr", "--cutoff", "NaN"],
        &["--cutoff"],
    ),
    fluctuation_zero_episodes: case(
        &["fluctuation", "--run", "runs/lqr", "--episodes", "0"],
        &["--episodes"],
    ),
    fluctuation_state_index: case(
        &["fluctuation", "--run", "runs/lqr", "--state-index", "99"],
        &["--state-index 99"],
    ),
    fluctuation_negative_noise: case(
        &["fluctuation", "--run", "runs/lqr", "--noise=-0.5"],
        &["noise level"],
    ),
    fluctuation_figure_dir_missing: case(
        &[
            "fluctuation",
            "--run",
            "runs/lqr",
            "--figure",
            "nowhere/f.png",
        ],
        &["nowhere"],
    ),
    fluctuation_figure_is_a_directory: case(
        &["fluctuation", "--run", "runs/lqr", "--figure", "runs"],
        &["--figure runs"],
    ),
    fluctuation_corrupted_checkpoint: with(
        case(
            &["fluctuation", "--run", "runs/lqr"],
            &["checksum mismatch"],
        ),
        |w| flip_bit(w, LAST),
    ),
}
