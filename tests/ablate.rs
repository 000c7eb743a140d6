//! `smode ablate` end to end on a reduced LQR grid: CSV, summary and PNG are well formed, and a
//! second invocation resumes without redoing finished runs.

use std::path::Path;
use std::process::Command;

fn smode(args: &[&str], cwd: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_smode"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run smode")
}

#[test]
fn reduced_lqr_grid_end_to_end_and_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let args = [
        "ablate",
        "--env",
        "lqr",
        "--seeds",
        "2",
        "--levels",
        "0,0.3,0.6",
        "--steps",
        "1100",
        "--eval-episodes",
        "2",
        "--jobs",
        "2",
        "--quiet",
        "--out",
        "out",
    ];
    let o = smode(&args, tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let dir = tmp.path().join("out/ablation-lqr-regularisers");

    let mut r = csv::Reader::from_path(dir.join("ablation.csv")).unwrap();
    assert_eq!(
        r.headers().unwrap().iter().collect::<Vec<_>>(),
        ["variant", "noise", "seed", "tar", "fluctuation"]
    );
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert_eq!(rows.len(), 4 * 3 * 2);
    for v in ["smode", "no-time-constant", "no-state-bound", "baseline"] {
        for level in ["0", "0.3", "0.6"] {
            let n = rows.iter().filter(|r| &r[0] == v && &r[1] == level).count();
            assert_eq!(n, 2, "{v} at {level}");
        }
    }
    for row in &rows {
        let tar: f64 = row[3].parse().unwrap();
        let fl: f64 = row[4].parse().unwrap();
        assert!(
            tar.is_finite() && tar < 0.0,
            "LQR returns are negative: {tar}"
        );
        assert!(fl.is_finite() && fl >= 0.0);
    }
    let summary = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert_eq!(
        summary
            .lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| variant"))
            .count(),
        12
    );

    let png = std::fs::read(dir.join("ablation.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    assert_eq!(&png[12..16], b"IHDR");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!((w, h), (1280, 480), "two 640x480 panels");
    assert!(
        png.len() > 10_000,
        "suspiciously small figure ({} bytes)",
        png.len()
    );

    // Resume: a second run finds every result and trains nothing.
    let stamp = |p: &Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let one = dir.join("runs/baseline-noise0.6-s1/result.csv");
    let before = stamp(&one);
    let o = smode(&args, tmp.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(stamp(&one), before, "a finished run was redone");

    // An interrupted run (no result.csv) is redone from scratch.
    std::fs::remove_file(&one).unwrap();
    let o = smode(&args, tmp.path());
    assert!(o.status.success());
    assert!(one.is_file());
}

#[test]
fn bad_ablation_requests_fail_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, expect) in [
        (
            vec!["ablate", "--what", "dropout"],
            "unknown ablation 'dropout'",
        ),
        (
            vec!["ablate", "--env", "walker2d"],
            "no built-in ablation grid for walker2d",
        ),
        (
            vec!["ablate", "--seeds", "0"],
            "seeds must be between 1 and 1000",
        ),
        (vec!["ablate", "--levels=-0.1"], "levels"),
        (vec!["ablate", "--jobs", "0"], "--jobs"),
        (vec!["ablate", "--config", "nope.yaml"], "nope.yaml"),
    ] {
        let o = smode(&args, tmp.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: {err}");
        assert!(!err.contains("panicked"));
    }
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "files were written"
    );
}
