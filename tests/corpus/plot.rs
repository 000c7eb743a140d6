//! `plot`: a missing or damaged progress file, a figure path that would overwrite another file,
//! a read-only run directory.

use crate::harness::*;

corpus! {
    plot_run_missing: case(
        &["plot", "--run", "runs/nope"],
        &["directory runs/nope does not exist"],
    ),
    plot_progress_is_a_directory: with(
        case(
            &["plot", "--run", "runs/lqr"],
            &["runs/lqr/progress.csv is not a file (a directory?)"],
        ),
        |w| {
            std::fs::remove_file(w.join("runs/lqr/progress.csv")).unwrap();
            std::fs::create_dir(w.join("runs/lqr/progress.csv")).unwrap();
        },
    ),
    plot_out_not_png: case(
        &["plot", "--run", "runs/lqr", "--out", "curves.svg"],
        &["--out", ".png"],
    ),
    plot_out_over_config: case(
        &["plot", "--run", "runs/lqr", "--out", CONFIG],
        &["--out"],
    ),
    plot_several_runs_without_out: case(
        &["plot", "--run", "runs/lqr", "--run", "runs/lqr"],
        &["--out FILE.png is required"],
    ),
    plot_run_dir_read_only: Case {
        access: read_only_access,
        ..with(
            case(
                &["plot", "--run", "ro"],
                &["cannot write ro/progress.png", "pass --out FILE.png"],
            ),
            |w| {
                read_only_run(w);
                // The fixture's own figure would be overwritten in place (the file, not the
                // directory, is then what blocks); remove it so the directory is what does.
                set_mode(&w.join("ro"), 0o755);
                let _ = std::fs::remove_file(w.join("ro/progress.png"));
                set_mode(&w.join("ro"), 0o555);
            },
        )
    },
}
