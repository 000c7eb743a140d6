//! Training curves: evaluation TAR and fluctuation (mean ± std over the evaluation episodes)
//! against environment steps, read from `progress.csv`. Training redraws its run's
//! `progress.png` at every evaluation; `smode plot` overlays several runs.

use std::path::Path;

use crate::plot::{Panel, Series, save_png};
use crate::{Error, Result};

/// One run's evaluation rows.
pub struct Curve {
    pub label: String,
    /// [step, tar, tar_std, fluct, fluct_std] per evaluation row.
    pub points: Vec<[f64; 5]>,
}

/// Parse `progress.csv` text (any algorithm's columns; found by name). `origin` names the file
/// in errors.
pub fn parse(label: &str, text: &str, origin: &str) -> Result<Curve> {
    parse_columns(label, text, origin, "")
}

/// The stateless evaluation columns of a SmODE/LTC run (`eval_tar_stateless`, …), if it has them.
pub fn parse_stateless(label: &str, text: &str, origin: &str) -> Option<Curve> {
    let header = text.lines().next().unwrap_or_default();
    header
        .split(',')
        .any(|h| h == "eval_tar_stateless")
        .then(|| parse_columns(label, text, origin, "_stateless").ok())
        .flatten()
}

/// The curves a run's `progress.csv` gives: its evaluation, and for SmODE/LTC runs with the
/// `*_stateless` columns (unless `carried_only`) the same episodes with the state zeroed at
/// every step, labelled `<label>, state zeroed every step`. Training draws `progress.png` from
/// exactly these (label "eval"), so `smode plot` of one run redraws the same figure.
pub fn run_curves(label: &str, text: &str, origin: &str, carried_only: bool) -> Result<Vec<Curve>> {
    let mut curves = vec![parse(label, text, origin)?];
    if !carried_only {
        curves.extend(parse_stateless(
            &format!("{label}, state zeroed every step"),
            text,
            origin,
        ));
    }
    Ok(curves)
}

/// `suffix` "" reads eval_tar, eval_tar_std, …; "_stateless" reads eval_tar_stateless,
/// eval_tar_stateless_std, ….
fn parse_columns(label: &str, text: &str, origin: &str, suffix: &str) -> Result<Curve> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header.iter().position(|h| *h == name).ok_or_else(|| {
            Error::config(format!(
                "{origin} has no {name} column; it is not an smode progress.csv: pass --run <dir> of a training run"
            ))
        })
    };
    let idx = [
        col("step")?,
        col(&format!("eval_tar{suffix}"))?,
        col(&format!("eval_tar{suffix}_std"))?,
        col(&format!("eval_fluctuation{suffix}"))?,
        col(&format!("eval_fluctuation{suffix}_std"))?,
    ];
    // An empty field is a value the row does not have (no evaluation, or none finite), and
    // such a row is left out; anything else that does not read as smode wrote it is damage,
    // named rather than drawn around.
    let mut points = Vec::new();
    let mut last_step = 0u64;
    for (n, line) in lines.enumerate() {
        let row = n + 2;
        let bad = |what: &str| {
            Error::config(format!(
                "{origin} line {row} {what} ('{line}'); it is not as smode wrote it: restore the file or leave the run out"
            ))
        };
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != header.len() {
            return Err(bad(&format!(
                "has {} fields under a header of {}",
                f.len(),
                header.len()
            )));
        }
        let step: u64 = f[idx[0]].parse().map_err(|_| bad("has no step count"))?;
        if step < last_step {
            return Err(bad(&format!("goes back to step {step} after {last_step}")));
        }
        last_step = step;
        let mut p = [step as f64, f64::NAN, f64::NAN, f64::NAN, f64::NAN];
        for (k, &i) in idx.iter().enumerate().skip(1) {
            p[k] = match f[i] {
                "" => f64::NAN,
                v => v
                    .parse()
                    .map_err(|_| bad(&format!("has '{v}' for {}", header[i])))?,
            };
        }
        if p.iter().all(|v| v.is_finite()) {
            points.push(p);
        }
    }
    Ok(Curve {
        label: label.into(),
        points,
    })
}

/// Two panels (TAR, fluctuation), one line with a ±std band per curve.
pub fn draw(curves: &[Curve], path: &Path) -> Result<()> {
    let series = |m: usize| -> Vec<Series> {
        curves
            .iter()
            .map(|c| Series {
                label: c.label.clone(),
                x: c.points.iter().map(|p| p[0]).collect(),
                y: c.points.iter().map(|p| p[m]).collect(),
                band: Some(
                    c.points
                        .iter()
                        .map(|p| (p[m] - p[m + 1], p[m] + p[m + 1]))
                        .collect(),
                ),
            })
            .collect()
    };
    let panels = [
        Panel {
            title: "evaluation return (mean ± std)".into(),
            x_label: "environment steps".into(),
            y_label: "TAR".into(),
            series: series(1),
        },
        Panel {
            title: "action fluctuation (mean ± std)".into(),
            x_label: "environment steps".into(),
            y_label: "fluctuation ratio".into(),
            series: series(3),
        },
    ];
    save_png(path, &panels, 640, 420)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows without an evaluation (empty fields) are left out; a row smode would not write is
    /// an error naming its line, never a silently thinner curve.
    #[test]
    fn damaged_rows_are_named_and_rows_without_an_evaluation_skipped() {
        let h = "step,eval_tar,eval_tar_std,eval_fluctuation,eval_fluctuation_std\n";
        let ok = format!("{h}10,,,,\n20,1,0.5,0.2,0.1\n20,inf,0,0,0\n");
        assert_eq!(
            parse("c", &ok, "p").unwrap().points,
            vec![[20.0, 1.0, 0.5, 0.2, 0.1]]
        );
        for (rows, needle) in [
            ("10\n", "line 2 has 1 fields under a header of 5"),
            ("abc,1,0.5,0.2,0.1\n", "line 2 has no step count"),
            (
                "10,1,0.5,0.2,0.1\n20,hello,0.5,0.2,0.1\n",
                "line 3 has 'hello' for eval_tar",
            ),
            (
                "20,1,0.5,0.2,0.1\n10,1,0.5,0.2,0.1\n",
                "goes back to step 10 after 20",
            ),
        ] {
            let e = parse("c", &format!("{h}{rows}"), "p")
                .err()
                .unwrap()
                .to_string();
            assert!(e.contains(needle), "{rows:?}: {e}");
        }
    }

    #[test]
    fn stateless_columns_are_a_second_curve_only_where_present() {
        let old =
            "step,eval_tar,eval_tar_std,eval_fluctuation,eval_fluctuation_std\n10,1,0.5,0.2,0.1\n";
        assert!(parse_stateless("s", old, "p").is_none());
        let new = "step,eval_tar,eval_tar_std,eval_fluctuation,eval_fluctuation_std,\
                   eval_tar_stateless,eval_tar_stateless_std,eval_fluctuation_stateless,\
                   eval_fluctuation_stateless_std\n10,1,0.5,0.2,0.1,3,0.25,0.05,0.01\n";
        let c = parse(" c", new, "p").unwrap();
        assert_eq!(c.points, vec![[10.0, 1.0, 0.5, 0.2, 0.1]]);
        let s = parse_stateless("s", new, "p").unwrap();
        assert_eq!(s.points, vec![[10.0, 3.0, 0.25, 0.05, 0.01]]);
    }
}
