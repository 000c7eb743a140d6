//! The return–smoothness frontier of results gathered from several places: a grid's
//! `ablation.csv` plus rows for methods evaluated outside the grid (the deployment-only
//! filters, from `smode eval --action-filter` on the grid's own runs), drawn exactly as
//! `smode ablate` draws a grid's `frontier.png`, with its Pareto-front lines.
//!
//!   cargo run --release --example frontier -- OUT.png ENV ablation.csv [more.csv ...]
//!       [--suffix S grid.csv ...] [--mpc mpc.csv] [--noise-kind gaussian|uniform]
//!
//! Each CSV has the columns `variant, noise, seed, tar, fluctuation` (ablation.csv's; mpc.csv's
//! rows are the MPC baseline). `--suffix S` names the next file's variants `<variant>-S`, so a
//! grid whose `set:` changed its arms (the same `mlp` and `smode` names, other training) stays
//! apart from the grid it varies. `--noise-kind` names the grid's noise in the panel titles
//! (default gaussian; LQR's grids are uniform). Prints the front per level.

use std::path::PathBuf;

use smode::ablation::report::{frontier, fronts_md, summarise};
use smode::ablation::{MPC, RunResult};
use smode::envs::NoiseKind;

fn read(path: &str, label: impl Fn(String) -> String) -> Result<Vec<RunResult>, String> {
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{path}: {e}"))?;
    r.deserialize::<(String, f64, u64, f64, f64)>()
        .map(|row| {
            let (variant, level, seed, tar, fluctuation) =
                row.map_err(|e| format!("{path}: {e}"))?;
            Ok(RunResult {
                variant: label(variant),
                level,
                seed,
                tar,
                fluctuation,
            })
        })
        .collect()
}

fn run(args: &[String]) -> Result<String, String> {
    if args.len() < 3 {
        return Err(
            "usage: frontier OUT.png ENV results.csv [more.csv ...] [--suffix S more.csv] [--mpc mpc.csv] [--noise-kind K]"
                .into(),
        );
    }
    let (out, env) = (PathBuf::from(&args[0]), args[1].clone());
    let mut results = Vec::new();
    let mut mpc = None;
    let mut kind = NoiseKind::Gaussian;
    let mut rest = args[2..].iter();
    while let Some(a) = rest.next() {
        if a == "--mpc" {
            let file = rest.next().ok_or("--mpc needs a file")?;
            mpc = summarise(&read(file, |_| MPC.to_string())?)
                .into_iter()
                .next();
        } else if a == "--noise-kind" {
            let k = rest
                .next()
                .ok_or("--noise-kind needs gaussian or uniform")?;
            kind = k.parse().map_err(|e: smode::Error| e.to_string())?;
        } else if a == "--suffix" {
            let suffix = rest.next().ok_or("--suffix needs a suffix and a file")?;
            let file = rest
                .next()
                .ok_or("--suffix needs a file after the suffix")?;
            results.extend(read(file, |v| format!("{v}-{suffix}"))?);
        } else {
            results.extend(read(a, |v| v)?);
        }
    }
    let cells = summarise(&results);
    frontier(&out, &cells, mpc.as_ref(), &env, kind).map_err(|e| e.to_string())?;
    Ok(fronts_md(&cells))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(fronts) => print!("{fronts}"),
        Err(e) => {
            eprintln!("frontier: {e}");
            std::process::exit(2);
        }
    }
}
