//! `smode plot` and the `progress.png` training writes.

mod common;
use common::smode;

use std::path::Path;

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[1..4], b"PNG", "{} is not a PNG", path.display());
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn training_draws_progress_png_and_plot_overlays_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    for (name, net) in [("a", "mlp"), ("b", "smode")] {
        let o = smode(
            &[
                "--out",
                "runs",
                "--quiet",
                "train",
                "--env",
                "lqr",
                "--net",
                net,
                "--steps",
                "600",
                "--set",
                "eval.interval=200",
                "--set",
                "eval.episodes=2",
                "--name",
                name,
            ],
            cwd,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            png_size(&cwd.join(format!("runs/{name}/progress.png"))),
            (1280, 420)
        );
    }
    // One run: `smode plot` redraws exactly the figure training wrote, the SmODE run's
    // state-zeroed curve included; --carried-only leaves that curve out.
    for name in ["a", "b"] {
        let png = cwd.join(format!("runs/{name}/progress.png"));
        let trained = std::fs::read(&png).unwrap();
        std::fs::remove_file(&png).unwrap();
        let dir = format!("runs/{name}");
        let o = smode(&["plot", "--run", &dir], cwd);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            std::fs::read(&png).unwrap() == trained,
            "{name}: plot differs"
        );
        let o = smode(
            &["plot", "--run", &dir, "--carried-only", "--out", "c.png"],
            cwd,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let carried = std::fs::read(cwd.join("c.png")).unwrap();
        // Only the SmODE run has a second curve to leave out.
        assert_eq!(carried == trained, name == "a", "{name}: --carried-only");
    }
    let o = smode(
        &[
            "plot", "--run", "runs/a", "--run", "runs/b", "--out", "both.png",
        ],
        cwd,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(png_size(&cwd.join("both.png")), (1280, 420));

    // Several runs need --out; a missing run is one line and writes nothing.
    for args in [
        vec!["plot", "--run", "runs/a", "--run", "runs/b"],
        vec![
            "plot",
            "--run",
            "runs/a",
            "--run",
            "runs/nope",
            "--out",
            "x.png",
        ],
    ] {
        let o = smode(&args, cwd);
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(!err.contains("panicked"));
    }
    assert!(!cwd.join("x.png").exists());

    // A figure path that is not a .png, or a file there that is not an image, is refused before
    // anything is drawn: a mistyped --out never overwrites a run's files.
    let config = std::fs::read(cwd.join("runs/a/config.yaml")).unwrap();
    std::fs::write(cwd.join("notes.png"), "not an image").unwrap();
    for (out, needle) in [
        ("runs/a/config.yaml", "give a path ending in .png"),
        ("fig.svg", "give a path ending in .png"),
        ("notes.png", "exists and is not a PNG image"),
        ("nodir/x.png", "nodir does not exist; create the directory"),
        ("notes.png/x.png", "notes.png is a file, not a directory"),
    ] {
        let o = smode(&["plot", "--run", "runs/a", "--out", out], cwd);
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        assert_eq!(o.status.code(), Some(2), "{out}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{out}: {err}");
    }
    assert_eq!(
        std::fs::read(cwd.join("runs/a/config.yaml")).unwrap(),
        config
    );
    assert_eq!(
        std::fs::read(cwd.join("notes.png")).unwrap(),
        b"not an image"
    );
    assert!(!cwd.join("fig.svg").exists());
    // An existing figure is redrawn in place.
    let o = smode(&["plot", "--run", "runs/a", "--out", "both.png"], cwd);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // A damaged progress.csv is named, not drawn around.
    std::fs::copy(cwd.join("runs/a/progress.csv"), cwd.join("keep.csv")).unwrap();
    let mut text = std::fs::read_to_string(cwd.join("runs/a/progress.csv")).unwrap();
    text.push_str("10\n");
    std::fs::write(cwd.join("runs/a/progress.csv"), text).unwrap();
    let o = smode(&["plot", "--run", "runs/a", "--out", "both.png"], cwd);
    let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("has 1 fields under a header of"), "{err}");
}
