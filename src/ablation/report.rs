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
