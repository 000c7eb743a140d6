//! A grid's results as a CSV, a markdown summary, a figure against noise, and the
//! return–smoothness frontier.

use std::path::Path;

use super::grid::AblationConfig;
use super::run::{MPC, RunResult};
use crate::Result;
use crate::envs::NoiseKind;
use crate::metrics::mean_std;
use crate::plot::{Panel, Point, ScatterPanel, Series, pareto_front, save_png, save_scatter_png};
use crate::rundir::write_atomic;

/// Mean ± std per (variant, level), in grid order.
pub struct Cell {
    pub variant: String,
    pub level: f64,
    pub tar: (f64, f64),
    pub fluctuation: (f64, f64),
    pub n: usize,
}

pub fn summarise(results: &[RunResult]) -> Vec<Cell> {
    let mut keys: Vec<(String, f64)> = Vec::new();
    for r in results {
        if !keys.iter().any(|(v, l)| *v == r.variant && *l == r.level) {
            keys.push((r.variant.clone(), r.level));
        }
    }
    keys.into_iter()
        .map(|(v, l)| {
            let sel: Vec<&RunResult> = results
                .iter()
                .filter(|r| r.variant == v && r.level == l)
                .collect();
            Cell {
                tar: mean_std(&sel.iter().map(|r| r.tar).collect::<Vec<_>>()),
                fluctuation: mean_std(&sel.iter().map(|r| r.fluctuation).collect::<Vec<_>>()),
                n: sel.len(),
                variant: v,
                level: l,
            }
        })
        .collect()
}

pub fn results_csv(results: &[RunResult]) -> String {
    let mut s = String::from("variant,noise,seed,tar,fluctuation\n");
    for r in results {
        s.push_str(&format!(
            "{},{},{},{},{}\n",
            r.variant, r.level, r.seed, r.tar, r.fluctuation
        ));
    }
    s
}

pub fn summary_md(cells: &[Cell], kind: NoiseKind) -> String {
    let mut s = format!(
        "| variant | {} noise | TAR (mean ± std) | fluctuation (mean ± std) | runs |\n|---|---|---|---|---|\n",
        kind.as_str()
    );
    for c in cells {
        s.push_str(&format!(
            "| {} | {} | {:.3} ± {:.3} | {:.5} ± {:.5} | {} |\n",
            c.variant, c.level, c.tar.0, c.tar.1, c.fluctuation.0, c.fluctuation.1, c.n
        ));
    }
    s
}

/// `summary.md`: the grid's table, then the MPC baseline as one more row (it observes the
/// true state, so one row stands for every level) and, where the grid has both `smode` and
/// `mlp` (`--what nets`), SmODE's change in fluctuation against MLP at each level: the paper's
/// headline figure is −81.7 % at Gaussian 0.2 (§4.2, Table 1).
pub fn report_md(cells: &[Cell], kind: NoiseKind, mpc: Option<&Cell>) -> String {
    let mut s = summary_md(cells, kind);
    if let Some(m) = mpc {
        s.push_str(&format!(
            "| {} | none (true state) | {:.3} ± {:.3} | {:.5} ± {:.5} | {} |\n",
            MPC, m.tar.0, m.tar.1, m.fluctuation.0, m.fluctuation.1, m.n
        ));
        s.push_str(&format!(
            "\nMPC baseline (noise-free): TAR {:.3} ± {:.3}, fluctuation {:.5} ± {:.5}; mean ± std \
             over {} seed(s), each on the initial states its runs are evaluated on.\n",
            m.tar.0, m.tar.1, m.fluctuation.0, m.fluctuation.1, m.n
        ));
    }
    if let Some(line) = fluctuation_change(cells, "smode", "mlp") {
        s.push_str(&format!(
            "\nSmODE vs MLP fluctuation: {line} (paper: −81.7% at 0.2)\n"
        ));
    }
    s
}

/// `−x% at <level>` for every level where both variants have a cell with a non-zero reference:
/// (mean fluctuation of `of` − that of `vs`) / that of `vs`.
fn fluctuation_change(cells: &[Cell], of: &str, vs: &str) -> Option<String> {
    let parts: Vec<String> = cells
        .iter()
        .filter(|c| c.variant == of)
        .filter_map(|c| {
            let r = cells
                .iter()
                .find(|r| r.variant == vs && r.level == c.level)?;
            (r.fluctuation.0 != 0.0).then(|| {
                let pct = 100.0 * (c.fluctuation.0 - r.fluctuation.0) / r.fluctuation.0;
                // The paper writes reductions with a minus sign; so does this, with U+2212.
                let sign = if pct < 0.0 { "−" } else { "+" };
                format!("{sign}{:.1}% at {}", pct.abs(), c.level)
            })
        })
        .collect();
    (!parts.is_empty()).then(|| parts.join(", "))
}

/// Two panels: TAR and fluctuation against noise, a band (± std) per variant.
/// The MPC baseline, when given, is a flat line over the levels (it sees no noise).
pub fn figure(
    path: &Path,
    cells: &[Cell],
    mpc: Option<&Cell>,
    env: &str,
    kind: NoiseKind,
) -> Result<()> {
    let mut variants: Vec<String> = Vec::new();
    for c in cells {
        if !variants.contains(&c.variant) {
            variants.push(c.variant.clone());
        }
    }
    let panel = |title: &str, y_label: &str, pick: &dyn Fn(&Cell) -> (f64, f64)| Panel {
        title: format!("{title} ({env})"),
        x_label: format!("{} observation noise level", kind.as_str()),
        y_label: y_label.into(),
        series: variants
            .iter()
            .map(|v| {
                let cs: Vec<&Cell> = cells.iter().filter(|c| &c.variant == v).collect();
                Series {
                    label: v.clone(),
                    x: cs.iter().map(|c| c.level).collect(),
                    y: cs.iter().map(|c| pick(c).0).collect(),
                    band: Some(
                        cs.iter()
                            .map(|c| (pick(c).0 - pick(c).1, pick(c).0 + pick(c).1))
                            .collect(),
                    ),
                }
            })
            .chain(mpc.map(|m| {
                let (lo, hi) = cells
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |a, c| {
                        (a.0.min(c.level), a.1.max(c.level))
                    });
                Series {
                    label: format!("{MPC} (noise-free)"),
                    x: vec![lo, hi],
                    y: vec![pick(m).0; 2],
                    band: None,
                }
            }))
            .collect(),
    };
    save_png(
        path,
        &[
            panel("TAR", "total average return", &|c| c.tar),
            panel("Action fluctuation", "fluctuation ratio", &|c| {
                c.fluctuation
            }),
        ],
        640,
        480,
    )
}

/// The variants on the return–smoothness Pareto front at each level (lowest mean fluctuation,
/// highest mean TAR: no other variant is at least as good on both and better on one), in the
/// grid's level order, each front ordered from smoothest to roughest.
pub fn fronts(cells: &[Cell]) -> Vec<(f64, Vec<&Cell>)> {
    let mut levels: Vec<f64> = Vec::new();
    for c in cells {
        if !levels.contains(&c.level) {
            levels.push(c.level);
        }
    }
    levels
        .into_iter()
        .map(|l| {
            let at: Vec<&Cell> = cells.iter().filter(|c| c.level == l).collect();
            let pts: Vec<(f64, f64)> = at.iter().map(|c| (c.fluctuation.0, c.tar.0)).collect();
            (l, pareto_front(&pts).into_iter().map(|i| at[i]).collect())
        })
        .collect()
}

/// `summary.md`'s front lines: the variants on the front at each level.
pub fn fronts_md(cells: &[Cell]) -> String {
    let mut s = String::from(
        "
Return–smoothness Pareto front (no other variant has both a lower mean fluctuation and a higher mean TAR), smoothest first:
",
    );
    for (level, front) in fronts(cells) {
        let names: Vec<&str> = front.iter().map(|c| c.variant.as_str()).collect();
        s.push_str(&format!(
            "- noise {level}: {}
",
            names.join(", ")
        ));
    }
    s
}

/// The axis ranges of a zoom on the front: the markers whose mean TAR is within
/// max(1, half the front's worst TAR) below the front's worst, means only (their bars are cut);
/// None when that leaves no marker out (the full panel already shows them all).
fn near_front(points: &[Point], front: &[(f64, f64)]) -> Option<((f64, f64), (f64, f64))> {
    let worst = front.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    if !worst.is_finite() {
        return None;
    }
    let floor = worst - (0.5 * worst.abs()).max(1.0);
    let near: Vec<&Point> = points.iter().filter(|p| p.y >= floor).collect();
    if near.len() == points.len() || near.len() < 2 {
        return None;
    }
    let span = |v: Vec<f64>| {
        let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &x| {
            (a.0.min(x), a.1.max(x))
        });
        let pad = ((hi - lo) * 0.15).max(1e-3);
        (lo - pad, hi + pad)
    };
    Some((
        span(near.iter().map(|p| p.x).collect()),
        span(near.iter().map(|p| p.y).collect()),
    ))
}

/// `frontier.png`: one panel per noise level (and beside it a zoom on the front when an
/// outlier squeezes the rest), fluctuation against TAR, one marker per variant
/// with its spread over seeds (± std on both axes), the Pareto front drawn through the
/// learned policies; MPC, when given, is one more marker (it sees the true state, so it is not
/// on the front).
pub fn frontier(
    path: &Path,
    cells: &[Cell],
    mpc: Option<&Cell>,
    env: &str,
    kind: NoiseKind,
) -> Result<()> {
    let point = |label: String, c: &Cell| Point {
        label,
        x: c.fluctuation.0,
        y: c.tar.0,
        x_err: c.fluctuation.1,
        y_err: c.tar.1,
    };
    let panels: Vec<ScatterPanel> = fronts(cells)
        .into_iter()
        .flat_map(|(level, front)| -> Vec<ScatterPanel> {
            let mut points: Vec<Point> = cells
                .iter()
                .filter(|c| c.level == level)
                .map(|c| point(c.variant.clone(), c))
                .collect();
            if let Some(m) = mpc {
                points.push(point(format!("{MPC} (noise-free)"), m));
            }
            let front: Vec<(f64, f64)> = front.iter().map(|c| (c.fluctuation.0, c.tar.0)).collect();
            let zoom = near_front(&points, &front);
            let panel = |title: String, range| ScatterPanel {
                title,
                x_label: "action fluctuation ratio (lower is smoother)".into(),
                y_label: "total average return".into(),
                points: points
                    .iter()
                    .map(|p| Point {
                        label: p.label.clone(),
                        ..*p
                    })
                    .collect(),
                front: front.clone(),
                front_label: "Pareto front".into(),
                range,
            };
            let title = format!("{env}, {} noise {level}", kind.as_str());
            let mut v = vec![panel(title.clone(), None)];
            if let Some(r) = zoom {
                v.push(panel(format!("{title}, near the front"), Some(r)));
            }
            v
        })
        .collect();
    save_scatter_png(path, &panels, 640, 480)
}

/// Everything a grid writes into `out` from its finished runs: `ablation.csv`, `summary.md`
/// (returned; `note` appended, e.g. the cells a partial grid is missing) and `ablation.png`.
pub fn write_outputs(
    out: &Path,
    results: &[RunResult],
    cfg: &AblationConfig,
    mpc: Option<&Cell>,
    note: &str,
) -> Result<String> {
    let cells = summarise(results);
    write_atomic(&out.join("ablation.csv"), results_csv(results).as_bytes())?;
    let mut summary = report_md(&cells, cfg.noise_kind, mpc);
    let several = cells.iter().any(|c| c.variant != cells[0].variant);
    if several {
        summary.push_str(&fronts_md(&cells));
    }
    summary.push_str(note);
    write_atomic(&out.join("summary.md"), summary.as_bytes())?;
    // A grid over several tasks is titled by its ablation, the others by their task.
    let what = cfg.what.filter(|w| w.spans_tasks());
    let title = what.map_or_else(|| cfg.env.to_string(), |w| w.to_string());
    figure(
        &out.join("ablation.png"),
        &cells,
        mpc,
        &title,
        cfg.noise_kind,
    )?;
    if several {
        frontier(
            &out.join("frontier.png"),
            &cells,
            mpc,
            &title,
            cfg.noise_kind,
        )?;
    }
    Ok(summary)
}

/// `summary.md`'s note when a grid's finished runs were not all trained on one family of matrix
/// kernels (`histories`: each run's [`super::run::trained_kernels`]). Families sum in different
/// orders, so the same seed trains another policy on another family (docs/reliability.md): on a
/// cluster of mixed nodes, or a grid resumed on another machine, the seeds of one cell are draws
/// of different paths. Empty when every run names the same single family.
pub fn kernels_md(histories: &[String]) -> String {
    let mut counts: Vec<(&str, usize)> = Vec::new();
    for h in histories {
        match counts.iter_mut().find(|(k, _)| *k == h.as_str()) {
            Some((_, n)) => *n += 1,
            None => counts.push((h.as_str(), 1)),
        }
    }
    let one_family = counts.len() == 1 && !counts[0].0.contains(';') && counts[0].0 != "unrecorded";
    if counts.is_empty() || one_family {
        return String::new();
    }
    counts.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(b.0)));
    let list: Vec<String> = counts
        .iter()
        .map(|(k, n)| {
            let runs = if *n == 1 { "run" } else { "runs" };
            format!("{} ({n} {runs})", k.replace(';', " then "))
        })
        .collect();
    format!(
        "\n**Matrix kernels:** these runs were not all trained on one kernel family: {}. Families sum in different orders, so a run reproduces bit for bit only on the family that trained it, and a seed trained on another family is another draw (docs/reliability.md).\n",
        list.join(", ")
    )
}

/// The cells a partial grid is missing, for `summary.md` and the terminal: each one's run
/// directory and, for a Slurm grid, the log of its latest attempt.
pub fn missing_md(missing: &[(usize, &Path, Option<std::path::PathBuf>)], total: usize) -> String {
    let mut s = format!(
        "\n**Partial: {} of {total} cells have no result yet** (the table above is over the others).\n\n| cell | run directory | Slurm log |\n|---|---|---|\n",
        missing.len()
    );
    for (i, dir, log) in missing {
        let log = match log {
            Some(l) if l.is_file() => l.display().to_string(),
            Some(l) => format!("{} (not started)", l.display()),
            None => "-".into(),
        };
        s.push_str(&format!("| {i} | {} | {log} |\n", dir.display()));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(variant: &str, level: f64, tar: f64, fluctuation: f64) -> Cell {
        Cell {
            variant: variant.into(),
            level,
            tar: (tar, 0.1),
            fluctuation: (fluctuation, 0.01),
            n: 5,
        }
    }

    /// The note lists each family with its count, most common first, and is silent when one
    /// family trained every run.
    #[test]
    fn the_kernels_note_names_each_family_only_when_runs_differ() {
        let h = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(kernels_md(&h(&["AVX-512", "AVX-512"])), "");
        assert_eq!(kernels_md(&[]), "");
        let mixed = kernels_md(&h(&["AVX2+FMA", "AVX-512", "AVX2+FMA"]));
        assert!(
            mixed.contains("AVX2+FMA (2 runs), AVX-512 (1 run)"),
            "{mixed}"
        );
        // One run continued on another family is enough, as is one that recorded none.
        let resumed = kernels_md(&h(&["AVX-512", "AVX2+FMA;AVX-512"]));
        assert!(
            resumed.contains("AVX2+FMA then AVX-512 (1 run)"),
            "{resumed}"
        );
        assert!(kernels_md(&h(&["unrecorded"])).contains("unrecorded (1 run)"));
    }

    /// Each level has its own front: a variant dominated at one level can be on the front at
    /// another, ties on one axis are broken by the other, and levels keep the grid's order.
    #[test]
    fn fronts_are_per_level_and_smoothest_first() {
        let cells = vec![
            cell("mlp", 0.2, -3.5, 0.095),
            cell("caps", 0.2, -3.1, 0.050),
            cell("filter", 0.2, -3.0, 0.069),
            cell("smode", 0.2, -4.1, 0.129), // beaten by all three
            cell("same-fluct", 0.2, -3.2, 0.050), // caps has its fluctuation and a better TAR
            cell("mlp", 0.0, -1.0, 0.030),
            cell("caps", 0.0, -1.5, 0.020),
            cell("filter", 0.0, -1.6, 0.025), // beaten by caps
            cell("smode", 0.0, -0.9, 0.060),
        ];
        let fronts = fronts(&cells);
        let names: Vec<(f64, Vec<&str>)> = fronts
            .iter()
            .map(|(l, f)| (*l, f.iter().map(|c| c.variant.as_str()).collect()))
            .collect();
        assert_eq!(
            names,
            vec![
                (0.2, vec!["caps", "filter"]),
                (0.0, vec!["caps", "mlp", "smode"]),
            ]
        );
        let md = fronts_md(&cells);
        assert!(md.contains("- noise 0.2: caps, filter\n"), "{md}");
        assert!(md.contains("- noise 0: caps, mlp, smode\n"), "{md}");
    }

    /// A variant without a finite mean (every seed diverged) is never on the front.
    #[test]
    fn non_finite_cells_stay_off_the_front() {
        let cells = vec![
            cell("mlp", 0.1, -2.0, 0.07),
            cell("nan", 0.1, f64::NAN, 0.01),
            cell("inf", 0.1, -1.0, f64::INFINITY),
        ];
        let f = fronts(&cells);
        assert_eq!(f.len(), 1);
        let names: Vec<&str> = f[0].1.iter().map(|c| c.variant.as_str()).collect();
        assert_eq!(names, ["mlp"]);
    }

    fn point(x: f64, y: f64) -> Point {
        Point {
            label: String::new(),
            x,
            y,
            x_err: 0.0,
            y_err: 0.0,
        }
    }

    /// The zoom keeps the markers within max(1, half the front's worst TAR) below it, and is
    /// skipped when nothing is left out or only one marker would remain.
    #[test]
    fn the_zoom_cuts_only_far_outliers() {
        let front = [(0.05, -3.0), (0.07, -2.5)];
        // Floor: -3 - max(1, 1.5) = -4.5; the -30 marker is cut, -4.2 stays.
        let pts = [
            point(0.05, -3.0),
            point(0.07, -2.5),
            point(0.10, -4.2),
            point(0.13, -30.0),
        ];
        let ((x0, x1), (y0, y1)) = near_front(&pts, &front).expect("an outlier is cut");
        assert!(x0 < 0.05 && x1 > 0.10 && x1 < 0.13, "{x0} {x1}");
        assert!(y0 < -4.2 && y0 > -30.0 && y1 > -2.5, "{y0} {y1}");
        // Nothing far below the front: no zoom.
        assert!(near_front(&pts[..3], &front).is_none());
        // Only one marker near the front: no zoom either.
        let lone = [point(0.05, -3.0), point(0.2, -50.0), point(0.3, -60.0)];
        assert!(near_front(&lone, &front[..1]).is_none());
    }
}
