//! The paper's ablations as one grid of runs (variant × noise level × seed), trained in
//! parallel, each evaluated at its own noise level, aggregated into a CSV, a summary table and a
//! figure. Each finished run leaves `result.csv` in its directory, so an interrupted ablation
//! resumes without redoing finished runs.
//!
//! [`grid`] defines grids and plans their runs (their arms in `arms`), [`run`] runs them here and [`slurm`] on a
//! cluster, [`report`] summarises them.

mod arms;
pub mod grid;
pub mod report;
pub mod run;
pub mod slurm;

pub use grid::{AblationConfig, Applies, Arm, Grid, GridRequest, Job, What, plan};
pub use report::{
    Cell, figure, kernels_md, missing_md, report_md, results_csv, summarise, summary_md,
    write_outputs,
};
pub use run::{
    MPC, RunResult, mpc_baseline, record_earlier_counts, run_all, run_job, run_seconds,
    trained_kernels,
};
pub use slurm::Launcher;
