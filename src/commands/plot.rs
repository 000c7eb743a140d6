use anyhow::{Context, Result, bail};

use smode::rundir::PROGRESS_FILE;

use crate::cli::{Cli, PlotArgs};

pub fn run(cli: &Cli, a: &PlotArgs) -> Result<()> {
    // Flags that would do nothing here are mistakes, not defaults.
    if cli.seed.is_some() {
        bail!("--seed does not apply to plot: a figure draws what the runs recorded; drop --seed");
    }
    refuse_repeated_runs(&a.run)?;
    let out = match (&a.out, a.run.as_slice()) {
        (Some(p), _) => p.clone(),
        (None, [one]) => one.join("progress.png"),
        (None, _) => bail!("--out FILE.png is required when overlaying several runs"),
    };
    // Every input is read and parsed before the figure is written.
    let mut curves = Vec::new();
    for dir in &a.run {
        let csv = dir.join(PROGRESS_FILE);
        if csv.exists() && !csv.is_file() {
            bail!(
                "{} is not a file (a directory?); move it out of the way",
                csv.display()
            );
        }
        if !csv.is_file() {
            bail!(
                "{} not found; pass --run <dir> of a training run",
                csv.display()
            );
        }
        let text = std::fs::read_to_string(&csv)
            .with_context(|| format!("cannot read {}", csv.display()))?;
        // One run is labelled as training labels its own progress.png, so that the default
        // --out redraws the same figure; overlays name each run by its directory.
        let label = match a.run.len() {
            1 => "eval".to_string(),
            _ => dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| dir.display().to_string()),
        };
        curves.extend(smode::curves::run_curves(
            &label,
            &text,
            &csv.display().to_string(),
            a.carried_only,
        )?);
    }
    // After the inputs, so a missing run is named as such rather than as its default figure.
    smode::plot::check_png_target(&out).map_err(|e| anyhow::anyhow!("--out {e}"))?;
    // The default figure goes into the run's directory; where that cannot be written, say
    // how to put it elsewhere.
    let drawn = smode::curves::draw(&curves, &out);
    match drawn {
        Err(e @ smode::Error::Write { .. }) if a.out.is_none() => {
            bail!("{e}; pass --out FILE.png to write the figure elsewhere")
        }
        other => other?,
    }
    if !cli.quiet {
        eprintln!("smode: wrote {}", out.display());
    }
    Ok(())
}

/// One run given twice (`--run X --run X`, or two spellings of one directory) would be traced
/// or drawn twice under one name: a slip, not an overlay.
pub(super) fn refuse_repeated_runs(runs: &[std::path::PathBuf]) -> Result<()> {
    let key = |p: &std::path::PathBuf| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
    for (i, r) in runs.iter().enumerate() {
        if let Some(first) = runs[..i].iter().find(|q| key(q) == key(r)) {
            bail!(
                "--run {} is given twice (as {} too); name each run once",
                r.display(),
                first.display()
            );
        }
    }
    Ok(())
}
