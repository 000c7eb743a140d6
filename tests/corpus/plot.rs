//! `plot`: a missing or damaged progress file, a figure path that would overwrite another file,
//! a read-only run directory.

use crate::harness::*;

corpus! {
    plot_run_twice: case(
        &["plot", "--run", "runs/lqr", "--run", "./runs/lqr", "--out", "x.png"],
        &["is given twice", "name each run once"],
    ),
    plot_run_missing: case(
        &["plot", "--run", "runs/nope"],
        &["runs/nope/progress.csv not found", "pass --run <dir> of a training run"],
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
    plot_out_over_a_file_that_is_not_png: with(
        case(
            &["plot", "--run", "runs/lqr", "--out", "notes.png"],
            &["notes.png exists and is not a PNG image", "give another path"],
        ),
        |w| write(w, "notes.png", "my notes"),
    ),
    plot_several_runs_without_out: case(
        &["plot", "--run", "runs/lqr", "--run", "runs/other"],
        &["--out FILE.png is required"],
    ),
    plot_run_dir_read_only: Case {
        access: read_only_access,
        ..with(
            case(
                &["plot", "--run", "ro"],
                &["cannot write ro/progress.png", "pass --out FILE.png"],
            ),
            read_only_run,
        )
    },
}
